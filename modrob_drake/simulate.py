"""Run a built diagram, detect divergence, and write the run's outputs whole.

``simulate`` advances the simulator in short chunks (so a progress bar can
follow simulated time and a diverged state is caught close to where it
happened), then scores the motion with the report's Val (SPEC §5, eq. 21).
``write_outputs`` writes ``recording.html``, ``score.json`` and
``trajectory.csv`` only after a successful run, all together or none.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from ._io import atomic_write_json, atomic_write_text
from .builder import BuiltDiagram
from .metrics import MotionScore
from .route import route_length
from .summary_plot import plot_summary
from .validity import measure


class SimulationDiverged(RuntimeError):
    """The simulation produced a non-finite state or the solver failed."""


class LeftWorld(SimulationDiverged):
    """A body of the formation left the world: below the terrain or beyond its edge."""


#: A body this far below the lowest terrain surface has fallen through it [m].
WORLD_Z_MARGIN = 0.5
#: Half-width of the flat ground slab (``builder._add_flat_ground``: 200 m × 200 m) [m].
FLAT_GROUND_HALF_WIDTH = 100.0
#: How far beyond a course's bounds (its ground margin included) a body may be [m].
COURSE_XY_MARGIN = 5.0


def world_bounds(built: BuiltDiagram) -> tuple[float, np.ndarray, np.ndarray]:
    """(z_min, xy_lo, xy_hi) of the world a formation must stay in.

    z_min is :data:`WORLD_Z_MARGIN` below the lowest terrain surface (the flat
    ground's top z = 0, or a course's lowest bound); xy the flat ground's
    slab or the course's bounds grown by :data:`COURSE_XY_MARGIN`.
    """
    if built.course_sidecar is None:
        h = FLAT_GROUND_HALF_WIDTH
        return -WORLD_Z_MARGIN, np.array([-h, -h]), np.array([h, h])
    b = np.asarray(built.course_sidecar["bounds"], dtype=float)
    z0 = min(0.0, float(b[0, 2]))
    return (z0 - WORLD_Z_MARGIN, b[0, :2] - COURSE_XY_MARGIN, b[1, :2] + COURSE_XY_MARGIN)


def check_in_world(plant, plant_context, bodies, bounds: tuple[float, np.ndarray, np.ndarray],
                   t: float) -> None:
    """Raise :class:`LeftWorld` if a body's origin is outside ``bounds`` (:func:`world_bounds`).

    Cheap (one pose per body): call it after every simulated chunk. The
    message names the body, where it is and the simulated time ``t``.
    """
    z_min, lo, hi = bounds
    pose = plant.EvalBodyPoseInWorld
    p_all = np.array([pose(plant_context, body).translation() for body in bodies])
    if len(p_all) == 0 or ((p_all[:, 2] >= z_min).all() and (p_all[:, :2] >= lo).all()
                           and (p_all[:, :2] <= hi).all()):
        return
    for body, p in zip(bodies, p_all):
        if p[2] < z_min:
            raise LeftWorld(f"simulation failed at t = {t:.3f} s: body {body.name()} fell below "
                            f"the terrain (z = {p[2]:.3f} m < {z_min:.3f} m)")
        if np.any(p[:2] < lo) or np.any(p[:2] > hi):
            raise LeftWorld(f"simulation failed at t = {t:.3f} s: body {body.name()} left the "
                            f"terrain at (x, y) = ({p[0]:.2f}, {p[1]:.2f}) m (the world spans "
                            f"x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f} m)")


@dataclass
class RunResult:
    """What one simulation produced."""

    score: MotionScore
    sim_time: float
    wall_time: float
    realtime_factor: float
    cpu_time: float
    com_t: np.ndarray
    com_p: np.ndarray
    com_v: np.ndarray
    state_t: np.ndarray
    state: np.ndarray
    state_names: list[str]
    recording_html: str | None = None

    route_W: np.ndarray | None = None
    tracking_error: np.ndarray | None = None
    timeline: dict | None = None
    completion_time: float | None = None
    target_speed: float = 0.0
    #: Tilt, flight and torque-saturation figures and the rule ``valid``
    #: (:func:`modrob_drake.validity.measure`); None for a fixed base.
    validity: dict | None = None
    #: ``{"reason", "t", "rule", "replay", "drift"}`` when an early-stop rule ended the
    #: run at ``t`` (:mod:`modrob_drake.early_stop`): then the CoM log, the
    #: score and ``validity`` are of the run extended to ``sim_time``.
    stopped_early: dict | None = None

    @property
    def route_completed(self) -> bool:
        """Whether the robot reached the route's end (then ``score`` stops there)."""
        return self.completion_time is not None

    def val_to_route_end(self) -> float:
        """Val with T = the time to the route's end (SPEC §5: "T the total time of
        motion along the route").

        If the run reached the end, this is ``score.val`` (scored up to that
        moment). If not, T is extrapolated: the remaining route length at the
        target speed V is added (``inf`` when V = 0), so a slower robot always
        scores worse than a faster one on the same route.
        """
        if self.route_completed:
            return self.score.val
        if self.route_W is None or self.target_speed <= 0:
            return float("inf")
        from .metrics import distance_to_route

        length = route_length(self.route_W)
        _, s = distance_to_route(self.com_p[[-1]], self.route_W)
        return self.score.val + max(0.0, length - float(s[0])) / self.target_speed

    def progress(self) -> float:
        """Arc-length progress along the route from the first to the last sample [m]."""
        from .metrics import distance_to_route

        if self.route_W is None:
            return float("nan")
        _, s = distance_to_route(self.com_p[[0, -1]], self.route_W)
        return float(s[1] - s[0])

    def displacement(self) -> float:
        """Net horizontal displacement of the centre of mass [m]."""
        return float(np.linalg.norm(self.com_p[-1, :2] - self.com_p[0, :2]))

    def retry_summary(self) -> dict:
        """With the stuck-retry reflex (``reflex.retry``): ``retry_backs_off`` (how many
        times the gait ran reversed) and ``retry_back_time`` (the seconds it did);
        empty without it."""
        if not self.timeline or "retry" not in self.timeline:
            return {}
        t, x = self.timeline["retry"]
        if len(t) == 0:
            return {"retry_backs_off": 0, "retry_back_time": 0.0}
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        return {"retry_backs_off": int(x[-1, 1]), "retry_back_time": float(np.sum(x[:, 0]) * dt)}

    def summary(self) -> dict:
        """The figures of ``score.json``."""
        s = self.score
        return {
            "tr": s.tr, "v_tr": s.v_tr, "a_tr": s.a_tr, "total_time": s.total_time,
            "val": s.val, "distance": s.distance, "mean_speed": s.mean_speed,
            "num_excursions": s.num_excursions,
            "progress": self.progress(), "displacement": self.displacement(),
            "route_completed": self.route_completed, "completion_time": self.completion_time,
            "val_to_route_end": self.val_to_route_end(),
            **({} if math.isfinite(self.val_to_route_end()) else {
                "val_to_route_end_note": "not finite (route.target_speed is 0 or no route); "
                                         "written as null"}),
            "sim_time": self.sim_time, "wall_time": self.wall_time,
            "realtime_factor": self.realtime_factor,
            "cpu_time": self.cpu_time,
            **(self.validity or {}),
            **self.retry_summary(),
            **({} if self.tracking_error is None else {
                "tracking_error_mean_m": float(np.mean(self.tracking_error)),
                "tracking_error_max_m": float(np.max(self.tracking_error)),
                "tracking_error_final_half_mean_m": float(np.mean(
                    self.tracking_error[len(self.tracking_error) // 2:])),
            }),
        }


def _state_names(built: BuiltDiagram) -> list[str]:
    plant, mi = built.plant, built.model_instance
    return (list(plant.GetPositionNames(mi, add_model_instance_prefix=False))
            + list(plant.GetVelocityNames(mi, add_model_instance_prefix=False)))


def _describe_nonfinite(built: BuiltDiagram, x: np.ndarray) -> str:
    names = list(built.plant.GetStateNames(add_model_instance_prefix=True))
    bad = [names[i] for i in np.flatnonzero(~np.isfinite(x))]
    return ", ".join(bad[:6]) + (" …" if len(bad) > 6 else "")


def simulate(built: BuiltDiagram, duration: float | None = None, *, progress: bool = True,
             chunk: float | None = None, record: bool = False,
             simulator: Simulator | None = None,
             initial_state: Callable[[Any, Any], None] | None = None,
             stop_at_route_end: bool = False, early_stop=None) -> RunResult:
    """Simulate ``built`` for ``duration`` seconds (default: the scenario's) and score it.

    Args:
        built: from :func:`modrob_drake.builder.build`.
        duration: simulated time [s].
        progress: show a progress bar in simulated time (on a terminal).
        chunk: simulated seconds between divergence checks / bar updates;
            None = :func:`default_chunk` (0.5 s; 0.25 s where the route-end stop or
            the early-stop checks need that grid).
        record: record a Meshcat animation (needs ``built.meshcat``).
        simulator: reuse a simulator (its context is reset to the defaults).
        initial_state: ``f(plant, plant_context)`` called after the reset and
            before ``Initialize`` (e.g. to set initial joint angles).
        stop_at_route_end: end the run at the first chunk boundary after the
            robot reached the route's end (the score stops there anyway);
            optimisation rollouts use it to save time.
        early_stop: an :class:`modrob_drake.early_stop.EarlyStop`: end a run
            that is stuck, fallen or flipped (issue 14 §4), checked every
            ``early_stop.check_period`` s; the result is then scored as the
            run extended to ``duration`` (``RunResult.stopped_early``;
            ``sim_time`` is ``duration``, or the route's end).

    Raises:
        SimulationDiverged: a non-finite state or a solver failure, with the
            simulated time and what diverged; :class:`LeftWorld` (a subclass)
            when a body fell below the terrain or left it.
    """
    duration = built.scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds; got {duration!r}")
    if chunk is None:
        chunk = default_chunk(stop_at_route_end, early_stop)
    elif not (isinstance(chunk, (int, float)) and math.isfinite(chunk) and chunk > 0):
        raise ValueError(f"chunk must be a positive number of seconds; got {chunk!r}")
    if record and built.visualizer is None:
        raise ValueError("record=True needs a diagram built with a Meshcat instance")
    sim = simulator or Simulator(built.diagram)
    context = sim.get_mutable_context()
    if simulator is not None:
        built.diagram.SetDefaultContext(context)
        # Logs live in the context's cache: a reused simulator keeps them growing.
        loggers = [built.state_logger] + list(built.timeline_loggers.values())
        for extra in (built.metric_logger, built.desired_logger):
            if extra is not None and extra is not built.state_logger:
                loggers.append(extra)
        for logger in loggers:
            logger.FindMutableLog(context).Clear()
    context.SetTime(0.0)
    plant_context = built.plant.GetMyContextFromRoot(context)
    if initial_state is not None:
        initial_state(built.plant, plant_context)
    if record:
        built.visualizer.DeleteRecording()
        # Watched live (a realtime rate set): show the frames while recording them too.
        built.visualizer.StartRecording(
            set_transforms_while_recording=sim.get_target_realtime_rate() > 0)
    playback = built.playback
    cpu_start = time.process_time()
    wall_start = time.perf_counter()
    # One plant context for the open loop's centre-of-mass computations.
    scratch = built.plant.CreateDefaultContext() if playback is not None else None
    if playback is not None:
        playback.start(context)
    prepare_cpu = time.process_time() - cpu_start
    prepare_wall = time.perf_counter() - wall_start
    sim.Initialize()
    # No bar object without progress: tqdm's constructor takes its lock and
    # starts its monitor thread even when disabled (measured 7.8 ms CPU for
    # a process's first bar).
    bar = tqdm(total=round(duration, 6), unit="s", desc=built.formation.name,
               disable=None, leave=False,
               bar_format="{desc}: {n:.2f}/{total:.2f} s sim |{bar}| {elapsed} [{rate_fmt}]"
               ) if progress else None
    wall = prepare_wall
    cpu = prepare_cpu
    t = 0.0
    bounds = world_bounds(built)
    next_world_check = WORLD_CHECK_PERIOD
    bodies = [built.plant.get_body(i) for i in built.plant.GetBodyIndices(built.model_instance)]
    monitor = None if early_stop is None else early_stop.monitor(built, chunk)
    if monitor is not None:
        monitor.start(plant_context)
    try:
        while t < duration - 1e-12:
            t_next = min(duration, t + chunk)
            start = time.perf_counter()
            start_cpu = time.process_time()
            if playback is not None:  # set-points for PLAYBACK_WINDOW seconds at a time
                playback.ensure(t_next, now=t, prepare_until=min(duration, t + PLAYBACK_WINDOW))
            try:
                sim.AdvanceTo(t_next)
            except RuntimeError as e:
                x = built.plant.GetPositionsAndVelocities(plant_context)
                what = ("" if np.all(np.isfinite(x))
                        else f" (non-finite {_describe_nonfinite(built, x)})")
                raise SimulationDiverged(
                    f"simulation failed between t = {t:.3f} s and t = {t_next:.3f} s"
                    f"{what}: {e}") from None
            wall += time.perf_counter() - start
            cpu += time.process_time() - start_cpu
            x = built.plant.GetPositionsAndVelocities(plant_context)
            if not np.isfinite(x).all():
                raise SimulationDiverged(
                    f"simulation diverged between t = {t:.3f} s and t = {t_next:.3f} s: "
                    f"non-finite {_describe_nonfinite(built, x)}")
            if t_next >= next_world_check - 1e-12 or t_next >= duration - 1e-12:
                check_in_world(built.plant, plant_context, bodies, bounds, t_next)
                next_world_check += WORLD_CHECK_PERIOD
            if bar is not None:
                bar.update(t_next - t)
            t = t_next
            p_last = None    # the open loop's CoM at the log's last sample, once per chunk
            if stop_at_route_end:
                if playback is not None:
                    # The last sample of the state log: the one the closed
                    # loop's sink would hold (same stop, same figures).
                    p_last = last_logged_com(built, built.metric_logger.FindLog(context),
                                             scratch)
                    if p_last is not None and at_route_end(p_last, built.sink.route):
                        break
                else:
                    _, p_log, _ = built.sink.log()
                    if len(p_log) > 1 and at_route_end(np.asarray(p_log[-1]), built.sink.route):
                        break
            if monitor is not None and monitor.due(t):
                if playback is not None and p_last is None:
                    # the state of the log's last sample, into scratch
                    p_last = last_logged_com(built, built.metric_logger.FindLog(context), scratch)
                if monitor.check(t, scratch if playback is not None else plant_context,
                                 com=p_last):
                    break
    finally:
        if bar is not None:
            bar.close()
    if playback is not None:
        start = time.perf_counter()
        start_cpu = time.process_time()
        built.sink.set_log(*com_from_state_log(built, built.metric_logger.FindLog(context),
                                               scratch=scratch))
        wall += time.perf_counter() - start
        cpu += time.process_time() - start_cpu
    html = None
    if record:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
        html = built.meshcat.StaticHtml()
    com_t, com_p, com_v = built.sink.log()
    log = built.state_logger.FindLog(context)
    state_t, state = log.sample_times().copy(), log.data().T.copy()
    desired = None
    if built.desired_logger is not None:
        desired = built.desired_logger.FindLog(context).data().T.copy()
    horizon = t
    stopped = None if monitor is None else monitor.stopped
    scored_state_t, scored_state = state_t, state
    if stopped is not None:  # score the run as extended to the horizon (early_stop docstring)
        from .early_stop import extend_run

        com_t, com_p, com_v, scored_state_t, rows, horizon = extend_run(
            built, stopped, duration, chunk, stop_at_route_end, (com_t, com_p, com_v),
            state_t, {"state": state, "desired": desired}, route_completion_index)
        built.sink.set_log(com_t, com_p, com_v)
        scored_state, desired = rows["state"], rows.get("desired")
    completed_at = route_completion_index(np.asarray(com_p), built.sink.route)
    score = built.sink.score(until_index=completed_at)
    tracking = None
    if built.ik_target is not None:
        tracking = _tracking_error(built, state_t, state)
    timeline = None
    if built.timeline_loggers:
        timeline = {}
        for name, logger in built.timeline_loggers.items():
            lg = logger.FindLog(context)
            timeline[name] = (lg.sample_times().copy(), lg.data().T.copy())
    validity = measure(built, scored_state_t, scored_state, np.asarray(com_t),
                       np.asarray(com_v), desired)
    return RunResult(score=score, sim_time=horizon, wall_time=wall, cpu_time=cpu,
                     stopped_early=None if stopped is None else dict(stopped),
                     tracking_error=tracking, timeline=timeline, validity=validity,
                     completion_time=None if completed_at is None else float(com_t[completed_at]),
                     target_speed=built.sink.target_speed,
                     realtime_factor=t / wall if wall > 0 else float("inf"),
                     com_t=np.asarray(com_t), com_p=np.asarray(com_p), com_v=np.asarray(com_v),
                     state_t=state_t, state=state,
                     state_names=_state_names(built), recording_html=html,
                     route_W=built.route_W)


#: Simulated seconds between two checks that the formation is still in the world [s].
WORLD_CHECK_PERIOD = 1.0

#: Simulated seconds per ``AdvanceTo`` of a run (:func:`default_chunk`) [s].
CHUNK = 0.5
#: ... of a run that stops at the route's end, or with early-stop checks off the 0.5 s grid [s].
FINE_CHUNK = 0.25


def default_chunk(stop_at_route_end: bool = False, early_stop=None) -> float:
    """Simulated seconds per ``AdvanceTo`` of :func:`simulate` when ``chunk`` is not given.

    :data:`CHUNK` (0.5 s): Python runs between chunks (the checks, the bar,
    the open loop's next set-points), and each return from the C++ loop costs
    (measured on the caterpillar's 30 s rollout, ``bench/rollout.py``: 0.5 s
    chunks took about 10 ms less CPU than 0.25 s, 1 s not measurably less than 0.5 s).
    The chunk grid does not change the simulation (discrete plant and
    controllers; the same states bit for bit, ``tests/test_simulate_chunks.py``).
    :data:`FINE_CHUNK` (0.25 s) where the grid is part of the result: a run
    that stops at the first chunk boundary after reaching the route's end
    (``stop_at_route_end``: its stop time and logs), and early-stop checks
    whose period 0.5 s does not divide.
    """
    if stop_at_route_end:
        return FINE_CHUNK
    if early_stop is not None:
        k = early_stop.check_period / CHUNK
        if abs(k - round(k)) > 1e-9:
            return FINE_CHUNK
    return CHUNK


#: Simulated seconds of set-points an open-loop run prepares at a time [s].
PLAYBACK_WINDOW = 2.0


def last_logged_com(built: BuiltDiagram, log, scratch=None) -> np.ndarray | None:
    """The formation's centre of mass at the last sample of a state log (None before the 2nd).

    ``scratch``: a plant context to compute in (overwritten), so a caller
    checking every chunk does not make a new one each time.
    """
    if log.num_samples() < 2:
        return None
    plant, mi = built.plant, built.model_instance
    ctx = plant.CreateDefaultContext() if scratch is None else scratch
    plant.SetPositionsAndVelocities(ctx, mi, log.data()[:, -1])
    return np.asarray(plant.CalcCenterOfMassPositionInWorld(ctx, [mi]))


def com_from_state_log(built: BuiltDiagram, log, scratch=None) -> tuple:
    """``(t, p_WScm, v_WScm)`` of the formation at the samples of a state log (SPEC §5).

    The robot's position is its centre of mass (SPEC §5), computed by the
    plant's ``CalcCenterOfMassPositionInWorld`` / ``…TranslationalVelocityInWorld``
    on each logged state of the formation's model instance: the same
    functions and the same states the closed-loop probe and sink use, so the
    same numbers. A sample with a non-finite state gives NaN. (The tilts of
    :mod:`modrob_drake.validity` come from the logged positions in one
    vectorised pass, :func:`~modrob_drake.validity.up_vectors`.)
    ``scratch``: a plant context to compute in (overwritten), else a new one.
    """
    plant, mi = built.plant, built.model_instance
    ctx = plant.CreateDefaultContext() if scratch is None else scratch
    t = log.sample_times().copy()
    x = log.data().T
    p = np.full((len(t), 3), np.nan)
    v = np.full((len(t), 3), np.nan)
    instances = [mi]
    set_state = plant.SetPositionsAndVelocities
    com_p = plant.CalcCenterOfMassPositionInWorld
    com_v = plant.CalcCenterOfMassTranslationalVelocityInWorld
    ok = np.flatnonzero(np.isfinite(x).all(axis=1))
    # Lists filled per sample and stacked once (fewer Python calls per
    # sample than writing rows; the same values).
    ps, vs = [], []
    for xk in np.ascontiguousarray(x[ok]):
        set_state(ctx, mi, xk)
        ps.append(com_p(ctx, instances))
        vs.append(com_v(ctx, instances))
    if len(ok):
        p[ok] = ps
        v[ok] = vs
    return t, p, v


#: The route counts as completed when the CoM is this close (along it) to its end [m].
ROUTE_END_TOLERANCE = 0.02


def _route_length_and_s(p: np.ndarray, route: np.ndarray) -> tuple[float, np.ndarray]:
    from .metrics import distance_to_route

    route = np.asarray(route, dtype=float)
    length = route_length(route)
    _, s = distance_to_route(np.atleast_2d(p), route)
    return length, s


def at_route_end(p: np.ndarray, route: np.ndarray) -> bool:
    """Whether position ``p`` is within ROUTE_END_TOLERANCE (along the route) of its end."""
    length, s = _route_length_and_s(p, route)
    return bool(s[0] >= length - ROUTE_END_TOLERANCE)


def route_completion_index(p: np.ndarray, route: np.ndarray) -> int | None:
    """First sample whose nearest route point is within ROUTE_END_TOLERANCE of the route's end.

    Used to stop the score there: the report's T is "the total time of
    motion along the route" (SPEC §5).
    """
    length, s = _route_length_and_s(p, route)
    hit = np.flatnonzero(s >= length - ROUTE_END_TOLERANCE)
    return int(hit[0]) if hit.size and hit[0] >= 1 else None


def _tracking_error(built: BuiltDiagram, t: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Distance between the working point (FK of the logged joints) and the IK target [m]."""
    from .kinematics import chain_fk

    n = built.formation.num_joints
    p_tip = chain_fk(built.formation, "drake").end_point(state[:, :n])
    target = built.ik_target
    p_ref = np.array([target.value(ti).ravel() for ti in t])
    return np.linalg.norm(p_tip - p_ref, axis=1)


def trajectory_csv(result: RunResult) -> str:
    """CSV text: time, CoM position and velocity, and the formation's state at each sample.

    Rows are the metric sink's samples; the formation state comes from the
    logger at the nearest sample time (both run at the score's sample period).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", "com_x", "com_y", "com_z", "com_vx", "com_vy", "com_vz"] + result.state_names)
    idx = np.searchsorted(result.state_t, result.com_t - 1e-9)
    idx = np.clip(idx, 0, max(len(result.state_t) - 1, 0))
    for k, t in enumerate(result.com_t):
        row = [f"{t:.6g}"] + [f"{v:.6g}" for v in result.com_p[k]] \
            + [f"{v:.6g}" for v in result.com_v[k]]
        if len(result.state_t):
            row += [f"{v:.6g}" for v in result.state[idx[k]]]
        w.writerow(row)
    return buf.getvalue()


def timeline_csv(result: RunResult) -> str:
    """CSV of the perception/supervisor timeline: time, class seen, active gait, CoM speed.

    With a supervisor that switches where the surface is reached, also the
    group remembered at the robot's position (0 for none); last, when logged,
    the world xy box of the estimate's edge points (``x_min_seen`` ..
    ``y_max_seen``: where the classified surface lies).
    """
    from .systems.surface_classifier import SLOPE_DEG, U, V

    tl = result.timeline or {}
    t, surf = tl["surface"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = ["t", "slope_deg", "U_seen", "V_seen"]
    if "active_group" in tl:
        cols += ["U_active", "V_active", "frequency"]
    if "reached_group" in tl:
        cols += ["U_reached", "V_reached"]
    extent = tl.get("extent")
    w.writerow(cols + ["speed"] + (["x_min_seen", "y_min_seen", "x_max_seen", "y_max_seen"]
                                   if extent is not None else []))
    speed = np.linalg.norm(result.com_v[:, :2], axis=1)
    for k, tk in enumerate(t):
        row = [f"{tk:.4g}", f"{surf[k, SLOPE_DEG]:.4g}", f"{surf[k, U]:.0f}",
               f"{surf[k, V]:.0f}"]
        if "active_group" in tl:
            g = tl["active_group"][1][k]
            row += [f"{g[0]:.0f}", f"{g[1]:.0f}", f"{tl['parameters'][1][k, 0]:.4g}"]
        if "reached_group" in tl:
            h = tl["reached_group"][1][k]
            row += [f"{h[0]:.0f}", f"{h[1]:.0f}"]
        j = min(int(np.searchsorted(result.com_t, tk)), len(speed) - 1)
        w.writerow(row + [f"{speed[j]:.4g}"]
                   + ([f"{v:.4g}" for v in extent[1][k]] if extent is not None else []))
    return buf.getvalue()


def plot_timeline(result: RunResult, path: Path) -> Path:
    """Timeline plot: the surface group seen, the gait used, and the speed over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._io import atomic_path

    tl = result.timeline or {}
    t, surf = tl["surface"]
    rows = 3 if "active_group" in tl else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2 * rows), sharex=True)
    from .systems.surface_classifier import U, V
    seen = np.where(np.isfinite(surf[:, U]), 10 * surf[:, U] + surf[:, V], np.nan)
    axes[0].step(t, seen, where="post", label="seen (10·U + V)")
    if "active_group" in tl:
        g = tl["active_group"][1]
        axes[0].step(t, np.where(g[:, 0] > 0, 10 * g[:, 0] + g[:, 1], np.nan), where="post",
                     label="active gait's group", lw=2.5, alpha=0.6)
        if "reached_group" in tl:
            h = tl["reached_group"][1]
            axes[0].step(t, np.where(h[:, 0] > 0, 10 * h[:, 0] + h[:, 1], np.nan), where="post",
                         label="remembered where the robot is", ls="--", lw=1.2)
        axes[1].step(t, tl["parameters"][1][:, 0], where="post")
        axes[1].set_ylabel("CPG frequency [Hz]")
    axes[0].set_ylabel("group U;V")
    axes[0].set_yticks([11, 12, 13, 21, 22, 23], ["1;1", "1;2", "1;3", "2;1", "2;2", "2;3"])
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].plot(result.com_t, np.linalg.norm(result.com_v[:, :2], axis=1), lw=0.6)
    axes[-1].set_ylabel("CoM speed [m/s]")
    axes[-1].set_xlabel("t [s]")
    if result.completion_time is not None:
        for ax in axes:
            ax.axvline(result.completion_time, color="k", lw=0.8, ls=":")
        axes[0].text(result.completion_time, 23, " route's end", fontsize=8, va="top")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


#: Names a run's output folder holds (its own outputs; see :func:`write_outputs`).
RUN_OUTPUTS = ("score.json", "trajectory.csv", "recording.html", "timeline.csv", "timeline.png",
               "summary.png")


def write_outputs(result: RunResult, out_dir: str | Path, *, extra: dict | None = None,
                  force: bool = False) -> list[Path]:
    """Write ``score.json``, ``trajectory.csv`` and (if recorded) ``recording.html``.

    Also ``summary.png`` (:func:`~modrob_drake.summary_plot.plot_summary`); with
    a camera ``timeline.csv`` and ``timeline.png`` (class seen, gait used,
    speed). All or nothing (:func:`modrob_drake.outdir.staged_dir`): the files
    appear together, and a previous run's outputs this run does not write
    (e.g. ``recording.html`` after a run without recording) are removed. A
    folder holding files modrob did not write is refused unless ``force``.
    """
    from .outdir import staged_dir

    out = Path(out_dir)
    names = []
    with staged_dir(out, own=RUN_OUTPUTS, force=force, command="run") as tmp:
        if result.timeline and "surface" in result.timeline:
            atomic_write_text(tmp / "timeline.csv", timeline_csv(result))
            plot_timeline(result, tmp / "timeline.png")
            names += ["timeline.csv", "timeline.png"]
        summary = result.summary()
        if extra:
            summary.update(extra)
        atomic_write_text(tmp / "trajectory.csv", trajectory_csv(result))
        names.append("trajectory.csv")
        plot_summary(result, tmp / "summary.png")
        names.append("summary.png")
        if result.recording_html is not None:
            atomic_write_text(tmp / "recording.html", result.recording_html)
            names.append("recording.html")
        atomic_write_json(tmp / "score.json", json_safe(summary))
        names.append("score.json")
    return [out / n for n in names]


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (strict JSON has no
    ``Infinity`` / ``NaN``)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
