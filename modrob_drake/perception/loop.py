"""In-the-loop stability of the class seen (issue 15 §5): flicker and delay.

:func:`flicker_report` reads a run's ``timeline.csv`` (with the estimate's
world xy box, ``x_min_seen`` .. ``y_max_seen``) and the course's
``course.json`` and compares the group seen with the ground truth of the
ground the classifier looked at:

- the *true* group of a row is that of the course patch under the centre of
  the estimate's box (the nearest patch along x when the centre lies in a
  gap between patches) — the SPEC §2 label of what the camera measured;
- flicker: changes of the seen group per metre of the robot's travel
  (``trajectory.csv``'s path length) against changes of the true group;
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
                   stable_s: float = 1.0) -> dict[str, Any]:
    """Flicker and delay of the seen group of a run (module docstring).

    ``run_dir``: a ``modrob run`` output folder with ``timeline.csv`` and
    ``trajectory.csv``; ``course_json``: the course's sidecar. Returns
    ``distance_m``, ``seen_changes``, ``true_changes``, their rates per metre
    and ratio, ``delays_s`` (one per true change; None = never stable) and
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
    t, seen, true = [], [], []
    for r in rows:
        if r["U_seen"] == "nan" or r["x_min_seen"] == "nan":
            continue
        xc = 0.5 * (float(r["x_min_seen"]) + float(r["x_max_seen"]))
        inside = np.flatnonzero((lo <= xc) & (xc <= hi))
        k = int(inside[0]) if inside.size else int(np.argmin(np.minimum(abs(lo - xc),
                                                                         abs(hi - xc))))
        t.append(float(r["t"]))
        seen.append((int(float(r["U_seen"])), int(float(r["V_seen"]))))
        true.append(groups[k])
    traj = np.loadtxt(run_dir / "trajectory.csv", delimiter=",", skiprows=1, usecols=(1, 2))
    distance = float(np.sum(np.linalg.norm(np.diff(traj, axis=0), axis=1)))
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
    return {"distance_m": distance, "seen_changes": sc, "true_changes": tc,
            "seen_changes_per_m": sc / distance if distance > 0 else math.nan,
            "true_changes_per_m": tc / distance if distance > 0 else math.nan,
            "ratio": sc / tc if tc else math.inf,
            "agreement": float(np.mean([a == b for a, b in zip(seen, true)])),
            "delays_s": delays, "delay_median_s": float(np.median(ok)) if ok else None,
            "never_stable": sum(d is None for d in delays), "stable_s": stable_s}
