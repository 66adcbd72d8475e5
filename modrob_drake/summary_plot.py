"""``summary.png`` of a run: the path over the route, the speed, the score's terms (SPEC §5).

Three panels, from a :class:`~modrob_drake.simulate.RunResult`:

1. the centre of mass's path over the route, seen from above (start, end,
   and where the route was completed);
2. the CoM's horizontal speed against the route's target speed V over time
   (the report's ``V_tr`` term, eq. 17, penalises the difference);
3. the terms of Val (eq. 21): ``Tr`` (route excursions, eq. 16), ``V_tr``,
   ``A_tr`` (accelerations, eq. 20) and ``T`` (time), with their sum.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_path

__all__ = ["plot_summary"]


def plot_summary(result: Any, path: str | Path, *, title: str | None = None) -> Path:
    """Write the run's summary figure (module docstring) to ``path`` (PNG, whole); return it.

    ``result``: a :class:`~modrob_drake.simulate.RunResult` (not imported: simulate
    imports this module).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    s = result.score
    fig = plt.figure(figsize=(11, 6.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.4, 1.0))
    ax_top = fig.add_subplot(grid[:, 0])
    ax_v = fig.add_subplot(grid[0, 1])
    ax_val = fig.add_subplot(grid[1, 1])

    p = np.asarray(result.com_p)
    if result.route_W is not None:
        r = np.asarray(result.route_W)
        ax_top.plot(r[:, 0], r[:, 1], color="tab:green", lw=6, alpha=0.35, label="route")
        ax_top.plot(r[-1, 0], r[-1, 1], marker="x", color="tab:green", ms=10, ls="none",
                    label="route's end")
    ax_top.plot(p[:, 0], p[:, 1], color="k", lw=1.2, label="CoM path")
    ax_top.plot(p[0, 0], p[0, 1], "o", color="tab:blue", label="start")
    ax_top.plot(p[-1, 0], p[-1, 1], "s", color="tab:red", label="end")
    if result.completion_time is not None:
        k = int(np.searchsorted(result.com_t, result.completion_time))
        ax_top.plot(p[k, 0], p[k, 1], "*", color="gold", ms=14, mec="k",
                    label=f"route completed ({result.completion_time:.1f} s)")
    ax_top.set_aspect("equal", adjustable="datalim")
    ax_top.set_xlabel("x [m]")
    ax_top.set_ylabel("y [m]")
    ax_top.set_title("path over the route (from above)")
    ax_top.legend(loc="best", fontsize=8)
    ax_top.grid(alpha=0.3)

    t = np.asarray(result.com_t)
    speed = np.linalg.norm(np.asarray(result.com_v)[:, :2], axis=1)
    ax_v.plot(t, speed, lw=0.6, color="0.5", label="CoM speed")
    if len(t) > 1:  # a 1 s moving average makes the trend readable under the gait's ripple
        dt = float(np.median(np.diff(t)))
        w = max(1, int(round(1.0 / dt))) if dt > 0 else 1
        if w > 1 and len(speed) >= w:
            ax_v.plot(t[w - 1:], np.convolve(speed, np.ones(w) / w, mode="valid"), lw=1.5,
                      color="tab:blue", label="1 s mean")
    ax_v.axhline(result.target_speed, color="tab:green", ls="--",
                 label=f"target V = {result.target_speed:.3g} m/s")
    if result.completion_time is not None:
        ax_v.axvline(result.completion_time, color="k", ls=":", lw=0.8)
    ax_v.set_xlabel("t [s]")
    ax_v.set_ylabel("horizontal speed [m/s]")
    ax_v.legend(loc="upper right", fontsize=8)
    ax_v.grid(alpha=0.3)

    names = ["Tr", "V_tr", "A_tr", "T"]
    values = [s.tr, s.v_tr, s.a_tr, s.total_time]
    bars = ax_val.bar(names, values, color=["tab:purple", "tab:green", "tab:orange", "tab:gray"])
    for b, v in zip(bars, values):
        ax_val.annotate(f"{v:.3g}", (b.get_x() + b.get_width() / 2, b.get_height()),
                        ha="center", va="bottom", fontsize=8)
    ax_val.set_title(f"Val = {s.val:.3f} (sum of the terms, eq. 21)", fontsize=10)
    ax_val.set_ylabel("term")
    ax_val.grid(axis="y", alpha=0.3)

    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return path
