"""In-the-loop stability of the class seen (issue 15 §5): flicker and delay.

:func:`flicker_report` reads a run's ``timeline.csv`` (with the estimate's
world xy box, ``x_min_seen`` .. ``y_max_seen``) and the course's
``course.json`` and compares the group seen with the ground truth of the
ground the classifier looked at:

- the *true* group of a row is that of the surface ahead: the course patch
  that holds the point ``lookahead_m`` ahead of the robot's centre of mass
  along x (default 0.8 m: 0.3 m to the camera on the lead module of the
  0.6 m caterpillar, 0.5 m to the nearest ground a level camera 0.15 m high
  sees), or the next patch when that point lies in a gap (from the robot's
  trajectory, interpolated at the row's time); the SPEC §2 label of that
  patch. Also reported: agreement with the patch under the centre of the
  latest estimate's box (what that frame measured, ``agreement_frame``);
- flicker: changes of the seen group per metre of the robot's travel
  (``trajectory.csv``'s path length) against changes of the true group;
  also against the *route's* changes: the group changes between
  consecutive patches along x, over the patches the estimates reached
  (the camera may alternate between two patches in view, which the
  per-row truth counts as changes and the route does not);
- delay: for each change of the true group, the time until the seen group
  equals the new true group and stays so for ``stable_s`` seconds (None
  when it never does before the truth changes again).
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["flicker_report"]


def _changes(groups: list) -> int:
    return sum(1 for a, b in zip(groups, groups[1:]) if a != b)


def flicker_report(run_dir: str | os.PathLike, course_json: str | os.PathLike, *,
                   stable_s: float = 1.0, lookahead_m: float = 0.8) -> dict[str, Any]:
    """Flicker and delay of the seen group of a run (module docstring).

    ``run_dir``: a ``modrob run`` output folder with ``timeline.csv`` and
    ``trajectory.csv``; ``course_json``: the course's sidecar. Returns
    ``distance_m``, ``seen_changes``, ``true_changes``, their rates per metre
    and ratio, ``route_changes`` and ``ratio_route``, ``agreement`` (share of
    rows where seen = true), ``delays_s`` (one per true change; None = never stable) and
    its median over the stable ones."""
    run_dir = Path(run_dir)
    rows = list(csv.DictReader((run_dir / "timeline.csv").open(encoding="utf-8")))
    if not rows or "x_min_seen" not in rows[0]:
        raise ValueError(f"run_dir: {str(run_dir)!r}: timeline.csv has no estimate boxes "
                         "(x_min_seen ...); re-run with this version")
    patches = json.loads(Path(course_json).read_text(encoding="utf-8"))["patches"]
    lo = np.array([p["bounds"][0][0] for p in patches])
    hi = np.array([p["bounds"][1][0] for p in patches])
    groups = [tuple(p["group"]) for p in patches]
    traj = np.loadtxt(run_dir / "trajectory.csv", delimiter=",", skiprows=1, usecols=(0, 1, 2))
    distance = float(np.sum(np.linalg.norm(np.diff(traj[:, 1:], axis=0), axis=1)))
    order = np.argsort(lo)

    def patch_at(x: float) -> int:
        inside = np.flatnonzero((lo <= x) & (x <= hi))
        if inside.size:
            return int(inside[0])
        ahead = [i for i in order if lo[i] > x]
        return int(ahead[0]) if ahead else int(order[-1])

    t, seen, true, frame = [], [], [], []
    for r in rows:
        if r["U_seen"] == "nan" or r["x_min_seen"] == "nan":
            continue
        tk = float(r["t"])
        x_ahead = float(np.interp(tk, traj[:, 0], traj[:, 1])) + lookahead_m
        xc = 0.5 * (float(r["x_min_seen"]) + float(r["x_max_seen"]))
        t.append(tk)
        seen.append((int(float(r["U_seen"])), int(float(r["V_seen"]))))
        true.append(groups[patch_at(x_ahead)])
        frame.append(groups[patch_at(xc)])
    delays: list[float | None] = []
    change_idx = [i for i in range(1, len(true)) if true[i] != true[i - 1]]
    for n, i in enumerate(change_idx):
        end = change_idx[n + 1] if n + 1 < len(change_idx) else len(true)
        found = None
        for j in range(i, end):
            if seen[j] != true[i]:
                continue
            k = j
            while k < end and seen[k] == true[i]:
                k += 1
            if t[k - 1] - t[j] >= stable_s or (k == len(true) and k > j):
                found = t[j] - t[i]
                break
        delays.append(found)
    sc, tc = _changes(seen), _changes(true)
    ok = [d for d in delays if d is not None]
    reached = max((float(r["x_max_seen"]) for r in rows if r["x_max_seen"] != "nan"),
                  default=-math.inf)
    route = [groups[i] for i in order if lo[i] <= reached]
    rc = _changes(route)
    return {"distance_m": distance, "seen_changes": sc, "true_changes": tc,
            "seen_changes_per_m": sc / distance if distance > 0 else math.nan,
            "true_changes_per_m": tc / distance if distance > 0 else math.nan,
            "ratio": sc / tc if tc else math.inf,
            "route_changes": rc, "ratio_route": sc / rc if rc else math.inf,
            "agreement": float(np.mean([a == b for a, b in zip(seen, true)])),
            "agreement_frame": float(np.mean([a == b for a, b in zip(seen, frame)])),
            "lookahead_m": lookahead_m,
            "delays_s": delays, "delay_median_s": float(np.median(ok)) if ok else None,
            "never_stable": sum(d is None for d in delays), "stable_s": stable_s}
