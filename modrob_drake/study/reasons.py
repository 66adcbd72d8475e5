"""Measured reasons why a held-out rollout did not cross (issue 14 §2).

A level that no formation crosses must say why, from what the rollouts
measured — never "budget". :func:`measure_stop` reads one finished run
(its logged state, centre-of-mass log and validity figures) and returns:

* ``front_x`` [m]: where the robot's front stopped — the foremost module
  centre plus half a module (the study's courses run along +x);
  ``stuck_since`` [s]: the time after which the centre of mass advanced less
  than :data:`STUCK_PROGRESS` along the route (None if it kept moving);
  ``progress``/``route_length`` [m] along the route;
* ``feature``: the next feature ahead of the front — for stairs the next
  riser (``riser k of n`` and its height), else the start of the course's
  feature patch — and ``to_feature`` [m] (negative: the front is past its
  start, on the feature);
* ``torque_limit_share``: share of (sample, joint) pairs at the effort limit
  over the run (:func:`modrob_drake.validity.torque_limit_share`);
* slip: ``low_module_speed`` [m/s], the mean horizontal speed of the lowest
  module's centre (the module nearest the ground, the one in contact as all
  modules are the same size; a module resting on the ground reads ~0, one
  sliding or rolling reads its speed) over the stuck stretch (the whole run
  if never stuck), against ``com_speed`` [m/s], the centre of mass's
  progress speed over the same stretch; their ratio is ``slip_ratio``;
* reach: ``feature_height`` [m] (the step height of stairs, the rise of a
  hump, the route's height gain otherwise) in module sizes, against
  ``max_lift`` [m], the highest any module's centre rose above its start
  height during the run.

:func:`reason_text` writes it in one line ("front stopped 0.05 m before
riser 1 of 4 (0.08 m) at x = 1.15 m since 6.2 s; ...").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["STUCK_PROGRESS", "features", "measure_stop", "reason_text"]

#: Progress along the route [m] below which the rest of a run counts as stuck.
STUCK_PROGRESS = 0.05
#: Every this many logged state samples enter the module kinematics.
_STRIDE = 5


def features(sidecar: dict | None) -> list[dict]:
    """The features along +x of a course sidecar: stairs risers and other patches' starts.

    Each is ``{"x": position [m], "what": text, "height": [m]}``, by x. A
    stairs patch (algorithm 3, turned onto +x at ``placement``) gives one
    entry per riser k (1..n) at ``x0 + k·D`` going up or down (report §4's
    algorithm 3 layout, :func:`~modrob_drake.terrain.stairs`: tread k spans
    [kD, (k+1)D]; going down the top landing lies before tread 0).
    Any other patch gives its start ``bounds[0][0]`` and its height span.
    """
    out: list[dict] = []
    for p in (sidecar or {}).get("patches", []):
        prm = p.get("params") or {}
        x0 = float(p["bounds"][0][0])
        if prm.get("algorithm") == 3:
            n, h, d = int(prm["steps"]), float(prm["step_height"]), float(prm["step_depth"])
            x0 = float(p["placement"][0])
            xs = [x0 + k * d for k in range(1, n + 1)]
            kind = "riser" if int(prm.get("direction", 1)) >= 0 else "step down"
            out += [{"x": x, "what": f"{kind} {k + 1} of {n}", "height": h}
                    for k, x in enumerate(xs)]
        else:
            span = float(p["bounds"][1][2]) - float(p["bounds"][0][2])
            out.append({"x": x0, "what": f"{p.get('surface_type', 'feature')} start",
                        "height": span})
    return sorted(out, key=lambda f: f["x"])


def measure_stop(built, result) -> dict[str, Any]:
    """The measured figures of the module docstring for one run of ``built``."""
    from ..metrics import distance_to_route
    from ..route import route_length

    plant, mi = built.plant, built.model_instance
    size = float(built.formation.module.size)
    nq = plant.num_positions(mi)
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(mi)]
    ctx = plant.CreateDefaultContext()
    t = np.asarray(result.state_t, dtype=float)
    x = np.asarray(result.state, dtype=float)
    idx = list(range(0, len(t), _STRIDE))
    if len(t) and idx[-1] != len(t) - 1:
        idx.append(len(t) - 1)
    pos = np.empty((len(idx), len(bodies), 3))
    for j, i in enumerate(idx):
        plant.SetPositions(ctx, mi, x[i, :nq])
        for b, body in enumerate(bodies):
            pos[j, b] = plant.EvalBodyPoseInWorld(ctx, body).translation()
    ts = t[idx]
    front_x = float(np.max(pos[-1, :, 0]) + size / 2) if len(idx) else math.nan
    max_lift = float(np.max(pos[:, :, 2] - pos[0, :, 2])) if len(idx) else 0.0

    com_t = np.asarray(result.com_t, dtype=float)
    _, s = distance_to_route(np.asarray(result.com_p, dtype=float), built.route_W)
    s = np.asarray(s, dtype=float)
    stuck_since = None
    if len(s) > 1:
        moved = np.abs(s - s[-1]) >= STUCK_PROGRESS
        last = int(np.nonzero(moved)[0][-1]) + 1 if moved.any() else 0
        if com_t[-1] - com_t[last] > 1.0:  # stuck for at least a second
            stuck_since = float(com_t[last])
    t0 = ts[0] if stuck_since is None else stuck_since
    w = ts >= t0
    low_speed = com_speed = math.nan
    if w.sum() >= 2:
        low = np.argmin(pos[w][:, :, 2], axis=1)  # the lowest module at each sample
        p_low = pos[w][np.arange(w.sum()), low, :2]
        dt = np.diff(ts[w])
        # Only while the same module stays lowest: a change of the lowest module is not motion.
        same = low[1:] == low[:-1]
        step = np.linalg.norm(np.diff(p_low, axis=0), axis=1)
        if np.any(same) and np.sum(dt[same]) > 0:
            low_speed = float(np.sum(step[same]) / np.sum(dt[same]))
        k = com_t >= t0
        if k.sum() >= 2 and com_t[k][-1] > com_t[k][0]:
            com_speed = float((s[k][-1] - s[k][0]) / (com_t[k][-1] - com_t[k][0]))
    feats = features(built.course_sidecar)
    ahead = [f for f in feats if f["x"] > front_x - size]  # the one being climbed, or next
    feat = ahead[0] if ahead else (feats[-1] if feats else None)
    route = np.asarray(built.route_W, dtype=float)
    height = feat["height"] if feat else float(np.ptp(route[:, 2])) if len(route) else 0.0
    validity = result.validity or {}
    return {
        "front_x": front_x, "stuck_since": stuck_since,
        "progress": float(s[-1] - s[0]) if len(s) else math.nan,
        "route_length": float(route_length(built.route_W)),
        "feature": None if feat is None else feat["what"],
        "feature_x": None if feat is None else float(feat["x"]),
        "to_feature": None if feat is None else float(feat["x"] - front_x),
        "feature_height": float(height), "module_size": size,
        "max_lift": max_lift,
        "torque_limit_share": validity.get("torque_limit_share"),
        "low_module_speed": low_speed, "com_speed": com_speed,
        "slip_ratio": (low_speed / abs(com_speed) if math.isfinite(low_speed)
                       and math.isfinite(com_speed) and abs(com_speed) > 1e-9 else None),
        "valid": validity.get("valid", True), "invalid_reason": validity.get("invalid_reason", ""),
    }


def reason_text(m: dict[str, Any]) -> str:
    """One line of :func:`measure_stop`'s figures: where, torque limit, slip, step vs reach."""
    parts = []
    where = f"front stopped at x = {m['front_x']:.2f} m"
    if m.get("feature") is not None:
        d = m["to_feature"]
        rel = (f"{d:.2f} m before {m['feature']}" if d >= 0
               else f"{-d:.2f} m past {m['feature']}")
        where = f"front stopped {rel} (x = {m['feature_x']:.2f} m)"
    where += (f", stuck from {m['stuck_since']:.1f} s" if m.get("stuck_since") is not None
              else ", still moving")
    parts.append(where + f" ({m['progress']:.2f} of {m['route_length']:.2f} m)")
    if m.get("torque_limit_share") is not None:
        parts.append(f"joints at the torque limit {m['torque_limit_share']:.0%} of the time")
    if m.get("low_module_speed") is not None and math.isfinite(m["low_module_speed"]):
        parts.append(f"lowest module's centre moving {m['low_module_speed']:.3f} m/s "
                     f"horizontally against CoM progress {m['com_speed']:.3f} m/s")
    parts.append(f"feature height {m['feature_height']:.3f} m = "
                 f"{m['feature_height'] / m['module_size']:.1f} module sizes, highest module "
                 f"lift {m['max_lift']:.3f} m")
    if not m.get("valid", True):
        parts.append(f"invalid: {m['invalid_reason']}")
    return "; ".join(parts)
