"""Measured reasons why a held-out rollout did not cross (issue 14 §2).

A level that no formation crosses must say why, from what the rollouts
measured — never "budget". :func:`measure_stop` reads one finished run
(its logged state, centre-of-mass log and validity figures) and returns:

* ``front_x`` [m]: where the robot's front stopped — the foremost module
  centre plus half a module (the study's courses run along +x);
  ``stuck_since`` [s]: the time after which the centre of mass advanced less
  than :data:`STUCK_PROGRESS` along the route, if that stretch lasted at least
  :data:`STUCK_MIN_S` to the run's end ``end_time`` [s] (None: it kept moving,
  perhaps slowly, until the run ended);
  ``progress``/``route_length`` [m] along the route;
* ``feature``: the feature the front is on (a ramp, hump or rough patch,
  :func:`features`) or else the next one ahead — for stairs the next riser
  (``riser k of n``; a front up to :data:`RISER_SLACK` past a riser is still
  at it) — and ``to_feature`` [m] from the front to its start (negative:
  the front is past its start);
* ``torque_limit_share``: share of (sample, joint) pairs at the effort limit
  over the run (:func:`modrob_drake.validity.torque_limit_share`);
* slip: ``low_module_speed`` [m/s], the mean horizontal speed of the lowest
  module's centre (the module nearest the ground, the one in contact as all
  modules are the same size; a module resting on the ground reads ~0, one
  sliding or rolling reads its speed) over the stuck stretch (the whole run
  if never stuck), against ``com_speed`` [m/s], the centre of mass's
  progress speed over the same stretch; their ratio is ``slip_ratio``;
* reach: ``feature_height`` [m] (the step height of stairs, the rise of a
  hump or ramp, a rough patch's peak) in module sizes, against ``max_lift``
  [m], the largest vertical swing (highest minus lowest height) of any one
  module's centre over the same stretch as the slip figures: while stuck,
  how high the formation lifts a module off the ground it stands on.

:func:`reason_text` writes it in one line ("front stopped 0.05 m before
riser 1 of 4 (x = 1.31 m), stuck from 8.4 s (0.54 of 2.44 m); joints at the torque
limit 0% of the time; ..."; a run still moving when it ended reads "front at ... when
the run ended, still moving").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["STUCK_PROGRESS", "STUCK_MIN_S", "RISER_SLACK", "features", "measure_stop",
           "reason_text", "is_stuck", "instance_reason"]

#: Progress along the route [m] below which the rest of a run counts as stuck...
STUCK_PROGRESS = 0.05
#: ... when that rest lasts at least this long [s] (a slower run that is still moving
#: when the run ends is not stuck: 5 cm in 5 s, half the early stop's 10 cm in 10 s).
STUCK_MIN_S = 5.0
#: Every this many logged state samples enter the module kinematics.
_STRIDE = 5


def features(sidecar: dict | None) -> list[dict]:
    """The features along +x of a course sidecar: stairs risers, ramps, humps, rough patches.

    Each is ``{"x": start [m], "x_end": end [m], "what": text, "height": [m],
    "kind": "riser" | "patch"}``, by x. A stairs patch (algorithm 3, turned
    onto +x at ``placement``) gives one entry per riser k (1..n) at
    ``x0 + k·D`` going up or down (report §4's algorithm 3 layout,
    :func:`~modrob_drake.terrain.stairs`: tread k spans [kD, (k+1)D]; going
    down the top landing lies before tread 0), its height the step height.
    A planar patch (algorithm 1) is a feature when it is tilted (a ramp: its
    tilt from the normal, its height the rise over its bounds) or has height
    variation (rough: its peak); an arc hump (algorithm 2) its rise. Level
    planes without height variation (run-ins, plateaus) are not features.
    """
    out: list[dict] = []
    for p in (sidecar or {}).get("patches", []):
        prm = p.get("params") or {}
        (x0, _, z0), (x1, _, z1) = p["bounds"]
        alg = prm.get("algorithm")
        if alg == 3:
            n, h, d = int(prm["steps"]), float(prm["step_height"]), float(prm["step_depth"])
            xp = float(p["placement"][0])
            kind = "riser" if int(prm.get("direction", 1)) >= 0 else "step down"
            out += [{"x": xp + k * d, "x_end": xp + k * d, "what": f"{kind} {k} of {n}",
                     "height": h, "kind": "riser"} for k in range(1, n + 1)]
            continue
        if alg == 1:
            tilt = math.degrees(math.acos(min(1.0, abs(float(prm["normal"][2])))))
            if tilt > 0.5:
                what, height = f"the {tilt:.0f}° ramp", float(z1) - float(z0)
            elif float(prm.get("height_amplitude") or 0.0) > 0:
                what, height = "the rough patch", float(prm["height_amplitude"])
            else:
                continue
        else:
            what, height = f"the {p.get('surface_type', 'feature')}", float(z1) - float(z0)
            if alg == 2 and "rise" in prm:
                what, height = "the arc hump", float(prm["rise"])
        out.append({"x": float(x0), "x_end": float(x1), "what": what, "height": height,
                    "kind": "patch"})
    return sorted(out, key=lambda f: f["x"])


#: A front this far past a riser still counts as stopped at it [m] (the lead module
#: tilts against the riser, so its centre plus half a module can pass the riser's x).
RISER_SLACK = 0.03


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

    com_t = np.asarray(result.com_t, dtype=float)
    _, s = distance_to_route(np.asarray(result.com_p, dtype=float), built.route_W)
    s = np.asarray(s, dtype=float)
    stuck_since = None
    if len(s) > 1:
        moved = np.abs(s - s[-1]) >= STUCK_PROGRESS
        last = int(np.nonzero(moved)[0][-1]) + 1 if moved.any() else 0
        if com_t[-1] - com_t[last] >= STUCK_MIN_S:
            stuck_since = float(com_t[last])
    t0 = ts[0] if stuck_since is None else stuck_since
    w = ts >= t0
    low_speed = com_speed = math.nan
    # The largest vertical swing of one module's centre over the stretch: how high a
    # module lifts off the ground it stands on (while stuck the ground under it is the
    # same).
    max_lift = float(np.max(np.ptp(pos[w][:, :, 2], axis=0))) if w.any() else 0.0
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
    on = [f for f in feats if f["kind"] == "patch" and f["x"] <= front_x <= f["x_end"]]
    ahead = [f for f in feats if f["x"] > front_x - (RISER_SLACK if f["kind"] == "riser"
                                                     else 0.0)]
    feat = on[0] if on else ahead[0] if ahead else (feats[-1] if feats else None)
    route = np.asarray(built.route_W, dtype=float)
    height = feat["height"] if feat else float(np.ptp(route[:, 2])) if len(route) else 0.0
    validity = result.validity or {}
    return {
        "front_x": front_x, "stuck_since": stuck_since,
        "end_time": float(com_t[-1]) if len(com_t) else math.nan,
        "progress": float(s[-1] - s[0]) if len(s) else math.nan,
        "route_length": float(route_length(built.route_W)),
        "feature": None if feat is None else feat["what"],
        "feature_x": None if feat is None else float(feat["x"]),
        "feature_kind": None if feat is None else feat["kind"],
        "to_feature": None if feat is None else float(feat["x"] - front_x),
        "feature_height": float(height), "module_size": size,
        "max_lift": max_lift,
        "torque_limit_share": validity.get("torque_limit_share"),
        "low_module_speed": low_speed, "com_speed": com_speed,
        "slip_ratio": (low_speed / abs(com_speed) if math.isfinite(low_speed)
                       and math.isfinite(com_speed) and abs(com_speed) > 1e-9 else None),
        "valid": validity.get("valid", True), "invalid_reason": validity.get("invalid_reason", ""),
    }


def is_stuck(m: dict[str, Any], end_time: float | None = None) -> bool:
    """Whether :func:`measure_stop`'s figures say the run was stuck: less than
    :data:`STUCK_PROGRESS` of progress over at least :data:`STUCK_MIN_S` before its end.
    ``end_time`` is for figures measured before ``end_time`` was recorded (a study
    cell's instance ``total_time``), when ``stuck_since`` counted a second as enough."""
    since = m.get("stuck_since")
    end = m.get("end_time", end_time)
    return since is not None and (end is None or not math.isfinite(end)
                                  or end - since >= STUCK_MIN_S - 1e-9)


def reason_text(m: dict[str, Any], end_time: float | None = None, *,
                validity: bool = True) -> str:
    """One line of :func:`measure_stop`'s figures: where, torque limit, slip, step vs reach,
    and (``validity``) the validity verdict of an invalid run at the end.

    A run that was not stuck (:func:`is_stuck`; ``end_time`` as there) ran out of
    time: "front at ... when the run ended, still moving"."""
    parts = []
    stuck = is_stuck(m, end_time)
    verb = "stopped" if stuck else "at"
    where = f"front {verb} x = {m['front_x']:.2f} m"
    if m.get("feature") is not None:
        d = m["to_feature"]
        rel = (f"{d:.2f} m before {m['feature']}" if d >= 0
               else f"{-d:.2f} m into {m['feature']}" if m.get("feature_kind") == "patch"
               else f"{-d:.2f} m past {m['feature']}")
        where = f"front {verb} {rel} (x = {m['feature_x']:.2f} m)"
    where += (f", stuck from {m['stuck_since']:.1f} s" if stuck
              else " when the run ended, still moving")
    parts.append(where + f" ({m['progress']:.2f} of {m['route_length']:.2f} m)")
    if m.get("torque_limit_share") is not None:
        parts.append(f"joints at the torque limit {m['torque_limit_share']:.0%} of the time")
    # The stretch the slip and lift figures cover (measure_stop: from stuck_since on).
    end = m.get("end_time", end_time)
    stretch = (" while stuck" if stuck else " over the run" if m.get("stuck_since") is None
               or end is None else f" over the run's last {end - m['stuck_since']:.1f} s")
    if m.get("low_module_speed") is not None and math.isfinite(m["low_module_speed"]):
        parts.append(f"lowest module's centre moving {m['low_module_speed']:.3f} m/s "
                     f"horizontally against CoM progress {m['com_speed']:.3f} m/s{stretch}")
    parts.append(f"feature height {m['feature_height']:.3f} m = "
                 f"{m['feature_height'] / m['module_size']:.1f} module sizes, largest module "
                 f"lift {m['max_lift']:.3f} m{stretch}")
    if validity and not m.get("valid", True):
        parts.append(f"invalid: {m['invalid_reason']}")
    return "; ".join(parts)


def instance_reason(inst: dict[str, Any]) -> str:
    """Why one held-out instance of a study cell did not cross: its validity verdict (once)
    and :func:`reason_text` of its ``measured`` figures, written with today's rule (a cell
    written before ``end_time`` was recorded reads its ``total_time``); its stored
    ``reason`` when it has no figures (it reached the end but broke the validity rule,
    or diverged)."""
    m = inst.get("measured")
    if not isinstance(m, dict):
        return str(inst.get("reason") or "no reason")
    parts = [] if inst.get("valid", True) else [f"invalid gait ({inst.get('invalid_reason', '')})"]
    parts.append(reason_text(m, inst.get("total_time"), validity=False))  # said first
    return "; ".join(parts)
