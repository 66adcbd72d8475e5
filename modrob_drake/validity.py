"""Only gaits a robot could use (issue 14 §5): tilt, flight and torque saturation of a run.

An optimiser that may exploit the simulator finds gaits that hop and tumble:
fast, and useless on a real modular robot (its camera looks at the sky, its
modules land on their connectors). This module measures, after a run and
from what the run logged (no system in the diagram), how far a rollout
strays from walking, and the rule :func:`check` that calls it invalid.

Measures (pure functions over logged arrays, and :func:`measure` that
evaluates them for a built diagram):

* **tilt** of a body: the angle between its z axis and the world's z axis,
  ``acos(R_WB[2, 2])`` (0 upright, 90° on its side, 180° upside down), of the
  formation's base (body ``m0_a``, the root module's connector half) and of
  the camera module (``scenario.camera.module``'s far half ``m<i>_b``, the
  body the camera is fixed to — also when the scenario has no camera, then
  it is the module that would carry one). From the logged positions by
  the orientation part of the forward kinematics, for all samples at once
  (:func:`up_vectors`).
* **flipped**: tilt of the base or of the camera module above
  :data:`FLIP_TILT_DEG` = 120°: the module's top faces more than 30° below
  the horizon, so it is on its back on any surface the ladders generate
  (SPEC §2: the steepest class is a 30° incline). Why not less: a chain's
  end modules pitch far in a working gait — measured with
  ``bench/validity.py``, the preset caterpillar's last module reaches 84° on
  flat ground and 92° on the 10° incline (perpendicular to the slope is 90°
  plus the slope); on a 30° incline the same posture reads up to 120°. The
  tumbling gaits of the optimiser go to 180°. (A 60° bound would call every
  shipped caterpillar gait flipped.) A camera on a module past the bound
  sees sky, not the ground ahead (SPEC §2 assumes its optical axis
  horizontal).
* **airborne**: no ground support, measured by Newton's second law on the
  centre of mass. The total external force on the formation besides gravity
  is the contact force, ``F = m (a_CoM − g)``. Over one sample interval of
  the CoM log (default 20 ms) the mean acceleration is the difference of
  the logged CoM velocities (which are exact samples, not estimates) divided
  by the interval, so the mean support force is
  ``|Δv/Δt − g| · m``. An interval is airborne when that is below
  :data:`AIRBORNE_SUPPORT` = 10 % of the weight. Why this and not contact
  results or the height above the terrain: it needs no terrain model (works
  on meshes, stairs and flat ground alike, where a lowest-point height would
  need the terrain's height under every corner), no extra logging port, and
  it is exact in the limit — a ballistic formation has ``a = g`` whatever
  its posture, while any contact that carries weight shows; 10 % allows
  for the solver's slop at impacts.
* **torque limit share**: the share of (sample, joint) pairs at which the
  joint's PD torque ``|K_p (q_d − q) + K_d (v_d − v)|`` (the plant's joint
  PD controller on the controller's held set-points ``[q_d; v_d]``, logged
  with the state) is within 0.1 % of the effort limit or above it (the plant
  clamps it there). From logged set-points and state, not from the plant's
  net-actuation port: evaluating that port runs the contact solver.

Rule (:func:`check`): a run is invalid when

* it is flipped for longer than :data:`MAX_FLIP_STRETCH` = 0.5 s in one
  stretch (a robot on its back stays there), or for more than
  :data:`MAX_FLIP_SHARE` = 1 % of the run in all (at least
  :data:`MIN_FLIP_TIME` = 0.25 s, so that one 20 ms sample of a short run
  does not count): a gait that tumbles over and over (the optimiser's fastest
  gaits were upside down 7 % of the time) flips in short stretches;
* it is airborne for longer than :data:`MAX_FLIGHT_STRETCH` = 0.2 s in one
  stretch, or for more than :data:`MAX_AIRBORNE_SHARE` = 2 % of the run in
  all (at least :data:`MIN_AIRBORNE_TIME` = 0.1 s). A walking gait keeps
  some module on the ground all the time (measured: every shipped preset gait
  on flat ground and on the small courses reads 0 s); a 0.2 s ballistic
  flight is a hop that raises the CoM by g·t²/8 ≈ 5 cm, half a module.

The optimiser penalises an invalid rollout like a fallen one
(:mod:`modrob_drake.optimize.evaluation`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["FLIP_TILT_DEG", "MAX_FLIP_STRETCH", "MAX_FLIP_SHARE", "MIN_FLIP_TIME",
           "AIRBORNE_SUPPORT", "MAX_FLIGHT_STRETCH", "MAX_AIRBORNE_SHARE", "MIN_AIRBORNE_TIME",
           "TORQUE_LIMIT_TOLERANCE", "tilt_deg", "longest_run", "airborne_intervals",
           "torque_limit_share", "pd_torques", "up_vectors", "measure", "figures",
           "check"]

#: Tilt beyond which a body counts as flipped [deg] (module docstring).
FLIP_TILT_DEG = 120.0
#: Longest admissible stretch of flipped time [s], and share of the run in all.
MAX_FLIP_STRETCH = 0.5
MAX_FLIP_SHARE = 0.01
MIN_FLIP_TIME = 0.25
#: Support force below this share of the weight counts as airborne.
AIRBORNE_SUPPORT = 0.1
#: Longest admissible stretch of airborne time [s], and share of the run in all.
MAX_FLIGHT_STRETCH = 0.2
MAX_AIRBORNE_SHARE = 0.02
MIN_AIRBORNE_TIME = 0.1
#: |u| >= (1 - this) · effort limit counts as at the limit.
TORQUE_LIMIT_TOLERANCE = 1e-3


def tilt_deg(R_WB: np.ndarray) -> np.ndarray:
    """Tilt [deg] of bodies with rotation matrices ``R_WB`` (…, 3, 3): angle of body z to world z."""
    return _tilt_of_up(np.asarray(R_WB, dtype=float)[..., 2, :])


def _tilt_of_up(up: np.ndarray) -> np.ndarray:
    """:func:`tilt_deg` of the third rows ``R_WB[2, :]`` (…, 3) (:func:`up_vectors`)."""
    zz = np.asarray(up, dtype=float)[..., 2]
    return np.degrees(np.arccos(np.clip(zz, -1.0, 1.0)))


def longest_run(mask: np.ndarray, dt: np.ndarray) -> float:
    """Longest contiguous stretch of True in ``mask`` [s]; ``dt`` each entry's duration."""
    best = cur = 0.0
    for m, d in zip(np.asarray(mask, dtype=bool), np.asarray(dt, dtype=float)):
        cur = cur + d if m else 0.0
        best = max(best, cur)
    return float(best)


def airborne_intervals(t: np.ndarray, v: np.ndarray, gravity: float = 9.81,
                       support: float = AIRBORNE_SUPPORT) -> tuple[np.ndarray, np.ndarray]:
    """Which CoM sample intervals are airborne, and their durations (module docstring).

    ``t`` (N,) sample times, ``v`` (N, 3) CoM velocities in world. Interval k
    (from sample k to k+1) is airborne when the mean support force over it,
    ``|Δv/Δt − g|``, is below ``support · |g|`` (force per unit mass).
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    dt = np.diff(t)
    if len(dt) == 0:
        return np.zeros(0, dtype=bool), dt
    ok = dt > 0
    a = np.diff(v, axis=0) / np.where(ok, dt, 1.0)[:, None]
    f = np.linalg.norm(a - np.array([0.0, 0.0, -gravity]), axis=1)
    return ok & (f < support * gravity), dt


def torque_limit_share(u: np.ndarray, effort_limit: np.ndarray | float,
                       tol: float = TORQUE_LIMIT_TOLERANCE) -> float:
    """Share of entries of ``u`` (samples × joints) with |u| >= (1 − tol) · effort limit."""
    u = np.abs(np.asarray(u, dtype=float))
    if u.size == 0:
        return 0.0
    lim = np.broadcast_to(np.asarray(effort_limit, dtype=float), u.shape[-1:])
    return float(np.mean(u >= (1.0 - tol) * lim))


def figures(*, tilt_t: np.ndarray, tilts: dict[str, np.ndarray], com_t: np.ndarray,
            com_v: np.ndarray, actuation: np.ndarray | None, effort_limit: Any,
            gravity: float = 9.81) -> dict[str, Any]:
    """The validity figures of logged arrays (what :func:`measure` returns).

    ``tilts``: ``{"base": deg (N,), "camera": deg (N,)}`` at ``tilt_t``.
    Returns ``run_time`` [s], ``max_tilt_deg`` (base or camera), ``max_tilt_base_deg``,
    ``max_tilt_camera_deg``, ``flipped_time`` (total [s] with a tilt above
    :data:`FLIP_TILT_DEG`), ``longest_flip``, ``airborne_time`` (total [s]),
    ``longest_flight``, ``torque_limit_share`` (None without ``actuation``).
    """
    tilt_t = np.asarray(tilt_t, dtype=float)
    stacked = np.vstack([np.asarray(x, dtype=float) for x in tilts.values()])
    flipped = np.any(stacked > FLIP_TILT_DEG, axis=0)
    # Sample k stands for the interval to the next sample (the last for one period).
    dts = np.diff(tilt_t)
    dts = np.append(dts, dts[-1] if len(dts) else 0.0)
    air, dta = airborne_intervals(com_t, com_v, gravity)
    out = {"run_time": float(np.sum(dts)),
           "max_tilt_deg": float(np.max(stacked)) if stacked.size else 0.0}
    out.update({f"max_tilt_{k}_deg": float(np.max(x)) if len(x) else 0.0
                for k, x in tilts.items()})
    out.update(flipped_time=float(np.sum(dts[flipped])), longest_flip=longest_run(flipped, dts),
               airborne_time=float(np.sum(dta[air])), longest_flight=longest_run(air, dta),
               torque_limit_share=None if actuation is None
               else torque_limit_share(actuation, effort_limit))
    return out


def check(fig: dict[str, Any]) -> tuple[bool, str]:
    """The rule of the module docstring: ``(valid, reason)`` ("" when valid).

    ``fig`` as :func:`figures` returns it (``run_time`` is the run's length).
    """
    run = float(fig.get("run_time", 0.0))
    flip_budget = max(MIN_FLIP_TIME, MAX_FLIP_SHARE * run)
    air_budget = max(MIN_AIRBORNE_TIME, MAX_AIRBORNE_SHARE * run)
    if fig["longest_flip"] > MAX_FLIP_STRETCH or fig["flipped_time"] > flip_budget:
        return False, (f"flipped: tilt above {FLIP_TILT_DEG:g} deg for {fig['flipped_time']:.2f} s"
                       f" of {run:.1f} s (longest {fig['longest_flip']:.2f} s; allowed "
                       f"{flip_budget:.2f} s, {MAX_FLIP_STRETCH:g} s at once; max tilt "
                       f"{fig['max_tilt_deg']:.0f} deg)")
    if fig["longest_flight"] > MAX_FLIGHT_STRETCH or fig["airborne_time"] > air_budget:
        return False, (f"airborne: no ground support for {fig['airborne_time']:.2f} s of "
                       f"{run:.1f} s (longest {fig['longest_flight']:.2f} s; allowed "
                       f"{air_budget:.2f} s, {MAX_FLIGHT_STRETCH:g} s at once)")
    return True, ""


def pd_torques(built, state: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PD torques (samples × actuators) of logged ``state`` and set-points, and the effort limits.

    ``state`` (N, nq + nv) the formation's state, ``desired`` (N, 2m) the
    controller's ``[q_d; v_d]`` in actuator order (the plant's desired-state
    input), at the same sample times; torque ``K_p (q_d − q) + K_d (v_d − v)``
    with each actuator's gains, unclamped.
    """
    plant, mi = built.plant, built.model_instance
    nq = plant.num_positions(mi)
    q_index = list(plant.GetPositionsFromArray(mi, np.arange(plant.num_positions())))
    v_index = list(plant.GetVelocitiesFromArray(mi, np.arange(plant.num_velocities())))
    acts = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices(mi)]
    iq = [q_index.index(a.joint().position_start()) for a in acts]
    iv = [nq + v_index.index(a.joint().velocity_start()) for a in acts]
    kp = np.array([a.get_controller_gains().p for a in acts])
    kd = np.array([a.get_controller_gains().d for a in acts])
    m = len(acts)
    x = np.asarray(state, dtype=float)
    d = np.asarray(desired, dtype=float)
    k = min(len(x), len(d))
    u = kp * (d[:k, :m] - x[:k, iq]) + kd * (d[:k, m:2 * m] - x[:k, iv])
    return u, np.array([a.effort_limit() for a in acts])


def _joint_rotation_path(plant, body) -> list | None:
    """The joints from the world to ``body``, root first (None: a joint type
    :func:`up_vectors` does not handle, or a path that does not reach the world)."""
    from pydrake.multibody.tree import ModelInstanceIndex

    by_child = {}
    for m in range(plant.num_model_instances()):
        for j in plant.GetJointIndices(ModelInstanceIndex(m)):
            joint = plant.get_joint(j)
            by_child[int(joint.child_body().index())] = joint
    world = int(plant.world_body().index())
    path, b = [], int(body.index())
    while b != world:
        joint = by_child.get(b)
        if joint is None or joint.type_name() not in _ROTATION_JOINTS:
            return None
        path.append(joint)
        b = int(joint.parent_body().index())
    return path[::-1]


#: Joint types whose orientation :func:`up_vectors` composes.
_ROTATION_JOINTS = ("quaternion_floating", "revolute", "weld", "prismatic")


def _plant_up_vectors(built, q: np.ndarray, bodies: list) -> list[np.ndarray]:
    """:func:`up_vectors` by the plant, one sample at a time (``EvalBodyPoseInWorld``)."""
    plant, mi = built.plant, built.model_instance
    ctx = plant.CreateDefaultContext()
    up = [np.empty((len(q), 3)) for _ in bodies]
    for i, x in enumerate(q):
        plant.SetPositions(ctx, mi, x)
        for u, body in zip(up, bodies):
            u[i] = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()[2]
    return up


def _rotate_about_axis_inverse(axis: np.ndarray, angle: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rows ``R(axis, angle)ᵀ u`` (Rodrigues): ``u cos θ + (u × a) sin θ + a (a · u)(1 − cos θ)``."""
    a = np.asarray(axis, dtype=float)
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return u * c + np.cross(u, a) * s + np.outer(u @ a, a) * (1.0 - c)


def _rotate_by_quaternion_inverse(w: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rows ``R(q)ᵀ u`` of unit quaternions ``q = (w, v)``: ``u − 2w (v × u) + 2 v × (v × u)``."""
    vxu = np.cross(v, u)
    return u - 2.0 * w[:, None] * vxu + 2.0 * np.cross(v, vxu)


def up_vectors(built, q: np.ndarray, bodies: list) -> list[np.ndarray]:
    """The world's z axis in each of ``bodies``' frames, (N, 3), at the formation's positions ``q``.

    ``q`` (N, nq): logged positions of the formation's model instance. The
    result is the third row of each body's ``R_WB`` (so ``[:, 2]`` is the
    ``R_WB[2, 2]`` of :func:`tilt_deg`), from the orientation part of the
    plant's forward kinematics for all samples at once: along the body's
    joint path from the world, ``R_WC = R_WP · R_PF · R_FM(q) · R_CM⁻¹``, so
    ``u_C = R_CM R_FMᵀ R_PFᵀ u_P`` from ``u_W = e_z``, where ``R_PF``,
    ``R_CM`` are the joint frames' fixed rotations and ``R_FM`` the joint's
    rotation: a quaternion-floating joint's quaternion (normalised, as
    Drake's ``RotationMatrix`` of a quaternion is), the angle about a
    revolute joint's axis, a weld's fixed ``X_FM``, none for a prismatic
    joint; applied to all samples at once (Rodrigues' formula and the
    quaternion rotation, in numpy: scipy's ``Rotation`` passes its inputs
    through its array-API layer, which fails where torch is blocked, the
    light install of ``tests/test_light_install.py``). The same values as
    ``EvalBodyPoseInWorld`` to rounding (``tests/test_validity.py``).
    Rows with a non-finite position give NaN. A path through another joint
    type is evaluated by the plant, sample by sample.
    """
    plant, mi = built.plant, built.model_instance
    q = np.asarray(q, dtype=float)
    out = [np.full((len(q), 3), np.nan) for _ in bodies]
    ok = np.flatnonzero(np.isfinite(q).all(axis=1))
    qs = q if len(ok) == len(q) else q[ok]    # no copy of a log with only finite rows
    paths = [_joint_rotation_path(plant, b) for b in bodies]
    if len(qs) == 0:
        return out
    if any(p is None for p in paths):
        for u, v in zip(out, _plant_up_vectors(built, qs, bodies)):
            u[ok] = v
        return out
    # Column of each plant position index in the instance's q.
    column = {int(i): k for k, i in enumerate(
        plant.GetPositionsFromArray(mi, np.arange(plant.num_positions())))}
    eye = np.eye(3)

    def fixed(R) -> np.ndarray | None:
        m = R.matrix()
        return None if np.array_equal(m, eye) else m

    def to_child(joint, u: np.ndarray) -> np.ndarray:
        """u_C from u_P across ``joint`` (the docstring's product)."""
        R_PF = fixed(joint.frame_on_parent().GetFixedPoseInBodyFrame().rotation())
        if R_PF is not None:
            u = u @ R_PF                                   # R_PFᵀ u, row-wise
        kind, start = joint.type_name(), joint.position_start()
        if kind == "quaternion_floating":
            q = qs[:, [column[start + i] for i in range(4)]]
            q = q / np.linalg.norm(q, axis=1, keepdims=True)
            u = _rotate_by_quaternion_inverse(q[:, 0], q[:, 1:], u)
        elif kind == "revolute":
            u = _rotate_about_axis_inverse(joint.revolute_axis(), qs[:, column[start]], u)
        elif kind == "weld":
            R_FM = fixed(joint.X_FM().rotation())
            u = u if R_FM is None else u @ R_FM
        R_CM = fixed(joint.frame_on_child().GetFixedPoseInBodyFrame().rotation())
        return u if R_CM is None else u @ R_CM.T

    done: dict[int, np.ndarray] = {}      # u_B by body index, shared by the paths' common joints
    for u_out, path in zip(out, paths):
        u = np.tile([0.0, 0.0, 1.0], (len(qs), 1))                  # u_W = e_z
        for joint in path:
            key = int(joint.child_body().index())
            if key not in done:
                done[key] = to_child(joint, u)
            u = done[key]
        u_out[ok] = u
    return out


def tilt_bodies(built) -> dict[str, Any]:
    """The bodies whose tilt is measured: ``base`` (m0_a) and ``camera`` (the camera's module)."""
    plant, mi = built.plant, built.model_instance
    module = built.scenario.camera.module % built.formation.num_modules
    return {"base": plant.GetBodyByName("m0_a", mi),
            "camera": plant.GetBodyByName(f"m{module}_b", mi)}


def measure(built, state_t: np.ndarray, state: np.ndarray, com_t: np.ndarray,
            com_v: np.ndarray, desired: np.ndarray | None = None) -> dict[str, Any] | None:
    """Validity figures of a run of ``built`` from its logs, plus ``valid`` and ``invalid_reason``.

    ``state`` (N, nq + nv) the formation's logged state at ``state_t``;
    ``com_t``, ``com_v`` the metric sink's CoM log; ``desired`` the
    controller's logged set-points (same sample times) or None (then no
    ``torque_limit_share``). The tilts come from the logged positions
    (:func:`up_vectors`). ``None`` for a
    fixed-base formation (welded to the world: it cannot flip or fly).
    """
    if built.formation.fixed_base or len(state_t) == 0:
        return None
    plant, mi = built.plant, built.model_instance
    bodies = tilt_bodies(built)
    up = up_vectors(built, np.asarray(state)[:, :plant.num_positions(mi)],
                    list(bodies.values()))
    u, limit = (None, None) if desired is None else pd_torques(built, state, desired)
    gravity = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
    fig = figures(tilt_t=state_t, tilts={k: _tilt_of_up(u) for k, u in zip(bodies, up)},
                  com_t=com_t, com_v=com_v, actuation=u, effort_limit=limit,
                  gravity=gravity)
    valid, reason = check(fig)
    return fig | {"valid": valid, "invalid_reason": reason}
