"""Run a built diagram, detect divergence, and write the run's outputs whole.

``simulate`` advances the simulator in short chunks (so a progress bar can
follow simulated time and a diverged state is caught close to where it
happened), then scores the motion with the report's Val (SPEC §5, eq. 21).
``write_outputs`` writes ``recording.html``, ``score.json`` and
``trajectory.csv`` only after a successful run, each file whole.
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


class SimulationDiverged(RuntimeError):
    """The simulation produced a non-finite state or the solver failed."""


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

    def summary(self) -> dict:
        """The figures of ``score.json``."""
        s = self.score
        return {
            "tr": s.tr, "v_tr": s.v_tr, "a_tr": s.a_tr, "total_time": s.total_time,
            "val": s.val, "distance": s.distance, "mean_speed": s.mean_speed,
            "num_excursions": s.num_excursions,
            "progress": self.progress(), "displacement": self.displacement(),
            "sim_time": self.sim_time, "wall_time": self.wall_time,
            "realtime_factor": self.realtime_factor,
            "cpu_time": self.cpu_time,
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
             chunk: float = 0.25, record: bool = False, simulator: Simulator | None = None,
             initial_state: Callable[[Any, Any], None] | None = None) -> RunResult:
    """Simulate ``built`` for ``duration`` seconds (default: the scenario's) and score it.

    Args:
        built: from :func:`modrob_drake.builder.build`.
        duration: simulated time [s].
        progress: show a progress bar in simulated time (on a terminal).
        chunk: simulated seconds between divergence checks / bar updates.
        record: record a Meshcat animation (needs ``built.meshcat``).
        simulator: reuse a simulator (its context is reset to the defaults).
        initial_state: ``f(plant, plant_context)`` called after the reset and
            before ``Initialize`` (e.g. to set initial joint angles).

    Raises:
        SimulationDiverged: a non-finite state or a solver failure, with the
            simulated time and what diverged.
    """
    duration = built.scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds; got {duration!r}")
    if record and built.visualizer is None:
        raise ValueError("record=True needs a diagram built with a Meshcat instance")
    sim = simulator or Simulator(built.diagram)
    context = sim.get_mutable_context()
    if simulator is not None:
        built.diagram.SetDefaultContext(context)
    context.SetTime(0.0)
    plant_context = built.plant.GetMyContextFromRoot(context)
    if initial_state is not None:
        initial_state(built.plant, plant_context)
    if record:
        built.visualizer.DeleteRecording()
        built.visualizer.StartRecording(set_transforms_while_recording=False)
    sim.Initialize()
    bar = tqdm(total=round(duration, 6), unit="s", desc=built.formation.name,
               disable=not progress or None, leave=False,
               bar_format="{desc}: {n:.2f}/{total:.2f} s sim |{bar}| {elapsed} [{rate_fmt}]")
    wall = 0.0
    cpu = 0.0
    t = 0.0
    try:
        while t < duration - 1e-12:
            t_next = min(duration, t + chunk)
            start = time.perf_counter()
            start_cpu = time.process_time()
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
            if not np.all(np.isfinite(x)):
                raise SimulationDiverged(
                    f"simulation diverged between t = {t:.3f} s and t = {t_next:.3f} s: "
                    f"non-finite {_describe_nonfinite(built, x)}")
            bar.update(t_next - t)
            t = t_next
    finally:
        bar.close()
    html = None
    if record:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
        html = built.meshcat.StaticHtml()
    com_t, com_p, com_v = built.sink.log()
    log = built.state_logger.FindLog(context)
    score = built.sink.score()
    state_t, state = log.sample_times().copy(), log.data().T.copy()
    tracking = None
    if "ik_target" in built.extras:
        tracking = _tracking_error(built, state_t, state)
    return RunResult(score=score, sim_time=duration, wall_time=wall, cpu_time=cpu,
                     tracking_error=tracking,
                     realtime_factor=duration / wall if wall > 0 else float("inf"),
                     com_t=np.asarray(com_t), com_p=np.asarray(com_p), com_v=np.asarray(com_v),
                     state_t=state_t, state=state,
                     state_names=_state_names(built), recording_html=html,
                     route_W=built.route_W)


def _tracking_error(built: BuiltDiagram, t: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Distance between the working point (FK of the logged joints) and the IK target [m]."""
    from .kinematics import chain_fk

    n = built.formation.num_joints
    p_tip = chain_fk(built.formation, "drake").end_point(state[:, :n])
    target = built.extras["ik_target"]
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


def write_outputs(result: RunResult, out_dir: str | Path, *, extra: dict | None = None
                  ) -> list[Path]:
    """Write ``score.json``, ``trajectory.csv`` and (if recorded) ``recording.html`` whole."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    summary = result.summary()
    if extra:
        summary.update(extra)
    written.append(atomic_write_text(out / "trajectory.csv", trajectory_csv(result)))
    if result.recording_html is not None:
        written.append(atomic_write_text(out / "recording.html", result.recording_html))
    written.append(atomic_write_json(out / "score.json", summary))
    return written
