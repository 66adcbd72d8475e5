"""Picture of a course: top view coloured by height, and the route's side profile."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_path

# ``course``: a :class:`~.course.Course`, typed Any: Course.write draws its preview
# with this module, so importing course here would be an import cycle.


def height_map(course: Any, spacing: float = 0.02) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Heights on a regular grid over the course bounds: (xs, ys, Z[len(ys), len(xs)])."""
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing = {spacing!r}: must be > 0")
    b = course.bounds
    xs = np.arange(b[0, 0], b[1, 0] + 0.5 * spacing, spacing)
    ys = np.arange(b[0, 1], b[1, 1] + 0.5 * spacing, spacing)
    if xs.size * ys.size > 4_000_000:
        raise ValueError(f"spacing = {spacing}: grid too large ({xs.size} x {ys.size})")
    X, Y = np.meshgrid(xs, ys)
    Z = course.height_at(X.ravel(), Y.ravel()).reshape(X.shape)
    return xs, ys, Z


def preview_png(course: Any, path: str | os.PathLike, *, spacing: float = 0.02,
                dpi: int = 110) -> Path:
    """Write a PNG: top view coloured by height (patch outlines, route) + profile.

    The height map samples :meth:`Course.height_at` every ``spacing`` metres;
    the profile plots the route's z over x. Written whole (temporary file +
    ``os.replace``). Returns the path.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    xs, ys, Z = height_map(course, spacing)
    route = course.route
    fig, (ax_top, ax_side) = plt.subplots(
        2, 1, figsize=(8, 6), gridspec_kw={"height_ratios": [2, 1]}, constrained_layout=True)
    im = ax_top.imshow(Z, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]),
                       cmap="terrain", aspect="equal")
    fig.colorbar(im, ax=ax_top, label="height z (m)")
    for i, p in enumerate(course.patches):
        lo, hi = p.bounds
        ax_top.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]],
                    "k-", lw=0.6)
        ax_top.text(lo[0], hi[1], f"{i}:{p.surface_type} {p.group}", fontsize=7,
                    va="bottom")
    ax_top.plot(route[:, 0], route[:, 1], "r--", lw=1, label="route")
    ax_top.set_xlabel("x (m)")
    ax_top.set_ylabel("y (m)")
    ax_top.legend(loc="lower right", fontsize=7)
    ax_side.plot(route[:, 0], route[:, 2], "k-")
    ax_side.set_xlabel("x (m)")
    ax_side.set_ylabel("z on route (m)")
    ax_side.grid(True, lw=0.3)
    path = Path(path)
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path
