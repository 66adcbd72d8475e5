"""One evaluation = closed-loop rollouts of one gait on K scenario instances (SPEC §1, §5).

A :class:`RolloutWorker` builds the diagram of each instance once (one per
``random_seed``; terrain generators will use the seed) and reuses it: every
rollout resets the simulator's context to the defaults
(:func:`modrob_drake.simulate.simulate` with ``simulator=``) and then writes
the gait's parameter vector into the controller's numeric parameter
(``IjspeertCpgSystem.set_parameters``) from the ``initial_state`` hook, which
``simulate`` calls after the reset and before ``Initialize``. So a rollout is
a deterministic function of the parameter vector and the seed, whichever
worker runs it.

Objectives (minimised value ``f`` per instance; the evaluation's objective
is the mean over its K instances):

* ``speed``: mean forward speed along the route, ``progress / duration``
  [m/s], maximised, so ``f = −speed`` (Sproewitz 2008's objective).
  ``progress`` is the arc length gained along the route between the first
  and the last sample of the centre of mass, measured on the route *extended*
  beyond its ends along its first and last segments (:func:`route_progress`):
  :meth:`RunResult.progress` clamps the projection to the route, so a gait
  that reaches the end of the route early would read as no faster than one
  that just reaches it, and one that goes backwards from the start reads 0
  (no signal for the optimiser);
* ``val``: the report's score Val (SPEC §5, eq. 21), minimised, with T the
  time of motion along the route: the score stops where the robot reaches the
  route's end, and a rollout that does not get there has T extrapolated at the
  target speed (:meth:`~modrob_drake.simulate.RunResult.val_to_route_end`) —
  with a fixed-duration rollout T would otherwise be the same for every gait
  and standing still would beat crawling. ``f = val_to_route_end``.

Failed rollouts get a penalty instead of their value, never an exception:

* ``invalid`` — the controller rejects the parameter vector (e.g. Matsuoka's
  oscillation condition); nothing is simulated;
* ``diverged`` — :class:`~modrob_drake.simulate.SimulationDiverged`;
* ``fallen`` — the centre of mass ends (mean over the last 10 % of samples)
  more than ``fall_drop`` lower *above the terrain* than it started
  (default half a module edge; the terrain height comes from the course
  route's z, so going down stairs is not a fall);
* ``flipped`` / ``airborne`` — a gait no robot could use
  (:mod:`modrob_drake.validity`, issue 14 §5): the base or the camera module
  past 120° tilt, or the formation without ground support, for longer than
  that module's rule allows (``EvalConfig.validity=False`` turns the check
  off; the figures ``max_tilt_deg``, ``flipped_time``, ``airborne_time``,
  ``torque_limit_share`` are reported either way);
* ``stuck`` — the horizontal displacement of the centre of mass is below
  ``stuck_speed · duration`` (default 1 mm/s).

Early termination (issue 14 §4, on by default: ``EvalConfig.early_stop``):
a rollout that is stuck, fallen or flipped is ended early
(:mod:`modrob_drake.early_stop`) and scored as its logs extended to the
horizon by replaying its last seconds, so the rules above give it the status
and ``f`` it would have had running on as it was going; its row records
``stopped_early`` (``{"rule", "t", "reason", "replay", "drift"}``) and every row
``sim_s``, the seconds actually simulated. ``early_stop=None`` runs every
rollout to the end.

Penalty ``f`` (the same for every failed status, invalid gaits included, so
no failure ranks above another and none above a gait that works):
``speed`` → +1.0 (as if it went backwards at 1 m/s, worse than
any gait of these modules); ``val`` → ``1000 + 10 · duration`` (Val of a real
run is about ``duration`` plus a few terms). Both are overridable
(``penalty``). The figures of a penalised instance are still reported where
the rollout produced them.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import scenario as sc
from ..early_stop import EarlyStop
from ..route import route_length, route_segment_lengths

__all__ = ["OBJECTIVES", "EvalConfig", "RolloutWorker", "penalty_value", "check_objective",
           "STATUSES", "classify", "summarize",
           "route_progress", "ROUTE_EXTENSION", "simulate_gait"]

#: Objective names.
OBJECTIVES = ("speed", "val")

#: Instance statuses, worst first (an evaluation reports its worst instance's).
STATUSES = ("invalid", "diverged", "fallen", "flipped", "airborne", "stuck", "ok")
#: Validity figures copied into each instance's row (modrob_drake.validity).
VALIDITY_KEYS = ("max_tilt_deg", "flipped_time", "airborne_time", "torque_limit_share")


def penalty_value(objective: str, duration: float) -> float:
    """The documented penalty ``f`` of a failed rollout (module docstring)."""
    if objective == "speed":
        return 1.0
    if objective == "val":
        return 1000.0 + 10.0 * float(duration)
    raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")


def check_objective(scenario: sc.Scenario, objective: str) -> None:
    """Raise ``ValueError`` if ``scenario`` cannot compute ``objective``.

    Both objectives measure travel along the route: they need a route of
    positive horizontal length (or a terrain course, which brings its own
    route) and a formation that is not welded to the
    world; and the metric sink needs at least two samples
    (``duration >= 2 · score.sample_period``).
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")
    terrain = getattr(scenario, "terrain", None)
    course_route = bool(terrain is not None and getattr(terrain, "preset", "")
                        and getattr(terrain, "route", "") == "course")
    route = getattr(scenario, "route", None)
    points = getattr(route, "points", None) if route is not None else None
    if not course_route:  # a generated course brings its own route
        if not points or len(points) < 2:
            raise ValueError(f"objective {objective!r} needs a route (scenario key 'route' "
                             "with at least 2 points); the scenario has none")
        xy = np.array([list(p)[:2] for p in points], dtype=float)
        if not route_length(xy) > 0:
            raise ValueError(f"objective {objective!r} needs a route of positive horizontal "
                             f"length; route.points = {points!r}")
    from ..builder import make_formation

    formation = make_formation(scenario.formation)
    if formation.fixed_base:
        raise ValueError(f"objective {objective!r} measures travel, but formation "
                         f"{scenario.formation.preset!r} is fixed-base (welded to the world)")
    if scenario.duration < 2 * scenario.score.sample_period:
        raise ValueError(f"duration {scenario.duration!r} s is too short to score: it must be "
                         f">= 2 sample periods ({2 * scenario.score.sample_period:g} s)")


@dataclass(frozen=True)
class EvalConfig:
    """How one evaluation is run and scored (picklable; sent to every worker).

    Attributes:
        objective: "speed" or "val".
        duration: simulated seconds per rollout (> 0).
        seeds: the ``random_seed`` of each instance averaged over (K >= 1).
        stuck_speed: stuck if displacement < stuck_speed · duration [m/s].
        fall_drop: fallen if the CoM ends this far below its start [m];
            None = half the module edge.
        penalty: penalty ``f`` of a failed instance; None = :func:`penalty_value`.
        validity: penalise flipped / airborne rollouts (:mod:`modrob_drake.validity`).
        early_stop: end stuck / fallen / flipped rollouts early and score them
            as extended to the horizon (:mod:`modrob_drake.early_stop`); None =
            run every rollout to the end. Its ``fall_drop`` (None) follows
            ``fall_drop`` here and its flipped rule ``validity``.
    """

    objective: str
    duration: float
    seeds: tuple[int, ...] = (0,)
    stuck_speed: float = 0.001
    fall_drop: float | None = None
    penalty: float | None = None
    validity: bool = True
    early_stop: EarlyStop | None = EarlyStop()
    incomplete_penalty: float = 0.0

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; "
                             f"got {self.objective!r}")
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration)
                and self.duration > 0):
            raise ValueError(f"duration must be a positive number of seconds; got "
                             f"{self.duration!r}")
        if not self.seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer))
                                 or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be non-negative integers (at least one); got "
                             f"{self.seeds!r}")
        if not (math.isfinite(self.stuck_speed) and self.stuck_speed >= 0):
            raise ValueError(f"stuck_speed must be a finite number >= 0; got {self.stuck_speed!r}")
        if self.fall_drop is not None and not (math.isfinite(self.fall_drop)
                                               and self.fall_drop > 0):
            raise ValueError(f"fall_drop must be a positive number [m] or None; got "
                             f"{self.fall_drop!r}")
        if self.penalty is not None and not math.isfinite(self.penalty):
            raise ValueError(f"penalty must be finite or None; got {self.penalty!r}")
        if self.early_stop is not None and not isinstance(self.early_stop, EarlyStop):
            raise ValueError(f"early_stop must be an EarlyStop or None; got {self.early_stop!r}")
        if isinstance(self.incomplete_penalty, bool) or not isinstance(
                self.incomplete_penalty, (int, float)) or not (
                math.isfinite(self.incomplete_penalty) and self.incomplete_penalty >= 0):
            raise ValueError(f"incomplete_penalty must be a finite number >= 0; got "
                             f"{self.incomplete_penalty!r}")
        if self.incomplete_penalty and self.objective != "val":
            raise ValueError("incomplete_penalty is for objective 'val' (Val to the route's "
                             f"end); got objective {self.objective!r}")

    @property
    def stop_rules(self) -> EarlyStop | None:
        """The early-stop rules in effect: ``early_stop`` with this config's fall and validity."""
        es = self.early_stop
        if es is None:
            return None
        return dataclasses.replace(
            es, fall_drop=self.fall_drop if es.fall_drop is None else es.fall_drop,
            invalid=es.invalid and bool(self.validity))

    @property
    def penalty_f(self) -> float:
        """The penalty in effect."""
        return penalty_value(self.objective, self.duration) if self.penalty is None \
            else float(self.penalty)

    def to_dict(self) -> dict:
        """JSON-ready form (part of the journal header).

        ``early_stop`` (the rules in effect) only when on, and
        ``incomplete_penalty`` only when non-zero, so a journal written before
        either existed resumes with it off.
        """
        d = {"objective": self.objective, "duration": float(self.duration),
             "seeds": [int(s) for s in self.seeds], "stuck_speed": float(self.stuck_speed),
             "fall_drop": self.fall_drop, "penalty": self.penalty_f,
             "validity": bool(self.validity)}
        if self.early_stop is not None:
            d["early_stop"] = self.stop_rules.to_dict()
        if self.incomplete_penalty:
            d["incomplete_penalty"] = float(self.incomplete_penalty)
        return d


def _finite_or_none(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def simulate_gait(built, vector, simulator=None, **kwargs):
    """Simulate ``built`` with its CPG's numeric parameter set to ``vector`` (SPEC §1).

    The vector (the controller's ``parameters`` layout, already validated by
    ``controller.params.with_vector``) is written into the simulator's context
    after the reset and before ``Initialize``, so the run is the scenario with
    that gait whatever the controller (with ``reflex.retry`` also into the
    reflex, which drives the CPG's ``parameters`` input). ``simulator``: reuse one (its context is
    reset); other keywords go to :func:`~modrob_drake.simulate.simulate`.
    """
    from pydrake.systems.analysis import Simulator

    from ..simulate import simulate

    vec = np.asarray(vector, dtype=float)
    sim = Simulator(built.diagram) if simulator is None else simulator

    def set_gait(plant, plant_context):
        built.controller.set_parameters(sim.get_mutable_context(), vec)
        if getattr(built, "reflex", None) is not None:  # it feeds the CPG's parameters
            built.reflex.set_forward_parameters(sim.get_mutable_context(), vec)

    return simulate(built, progress=False, simulator=sim, initial_state=set_gait, **kwargs)


@dataclass
class _Instance:
    built: Any
    simulator: Any


class RolloutWorker:
    """Builds each instance's diagram once and runs rollouts on it (module docstring).

    Args:
        scenario_yaml: the scenario as :func:`~modrob_drake.scenario.dump_scenario`
            text (text travels to worker processes unchanged).
        config: :class:`EvalConfig`.
        build_now: build the diagrams of ``config.seeds`` at construction
            (what a process-pool initializer wants); otherwise on first use.
    """

    def __init__(self, scenario_yaml: str, config: EvalConfig, *, build_now: bool = True):
        self._scenario = sc.load_scenario(data=scenario_yaml)
        self._scenario.duration = float(config.duration)
        self.config = config
        self._instances: dict[int, _Instance] = {}
        if build_now:
            for seed in config.seeds:
                self._instance(seed)

    def _instance(self, seed: int) -> _Instance:
        inst = self._instances.get(int(seed))
        if inst is None:
            from pydrake.systems.analysis import Simulator

            from ..builder import build

            s = copy.deepcopy(self._scenario)
            s.random_seed = int(seed)
            built = build(s)
            inst = _Instance(built, Simulator(built.diagram))
            self._instances[int(seed)] = inst
        return inst

    def rollout(self, vector, seed: int, config: EvalConfig | None = None) -> dict:
        """One rollout of controller vector ``vector`` on instance ``seed``: figures + ``f``.

        ``config``: run and score it with this :class:`EvalConfig` instead of the
        worker's (e.g. a multi-fidelity rung's shorter horizon; the diagram is
        the same)."""
        from ..simulate import SimulationDiverged

        cfg = self.config if config is None else config
        inst = self._instance(seed)
        controller = inst.built.controller
        vec = np.asarray(vector, dtype=float)
        out: dict[str, Any] = {"seed": int(seed)}
        try:
            controller.params.with_vector(vec)  # validates (ValueError names the field)
        except ValueError as e:
            out.update(status="invalid", reason=str(e), f=cfg.penalty_f)
            return out

        try:
            r = simulate_gait(inst.built, vec, inst.simulator, duration=cfg.duration,
                              stop_at_route_end=True, early_stop=cfg.stop_rules)
        except SimulationDiverged as e:
            out.update(status="diverged", reason=str(e), f=cfg.penalty_f)
            return out
        out.update(classify(r, cfg, inst.built.formation.module.size))
        stopped = getattr(r, "stopped_early", None)
        out["sim_s"] = float(r.sim_time if stopped is None else stopped["t"])
        if stopped is not None:
            out["stopped_early"] = dict(stopped)
        return out

    def evaluate(self, vector, seeds=None, config: EvalConfig | None = None) -> dict:
        """Evaluate a controller vector on ``seeds`` (default the config's).

        ``config`` replaces the worker's :class:`EvalConfig` for this evaluation
        (its seeds are the default ``seeds`` then).

        Returns ``{"objective", "status", "figures", "wall_s"}``: ``objective``
        is the mean ``f`` over the instances, ``status`` the worst instance
        status (order :data:`STATUSES`), ``figures`` the instances' means of
        ``speed``, ``val``, ``progress``, ``distance``, ``displacement``
        (over instances that produced them), ``sim_s`` (the simulated seconds
        of all instances: an early-stopped one counts to its stop) plus
        ``instances`` (each one's figures). ``wall_s`` is not deterministic
        and stays out of journals.
        """
        cfg = self.config if config is None else config
        seeds = tuple(cfg.seeds if seeds is None else seeds)
        start = time.perf_counter()
        rows = [self.rollout(vector, s, cfg) for s in seeds]
        wall = time.perf_counter() - start
        return summarize(rows) | {"wall_s": wall}


#: How far the route is extended beyond each end for :func:`route_progress` [m].
ROUTE_EXTENSION = 1000.0


def route_progress(route_W, p_start, p_end) -> float:
    """Arc length gained along the route from ``p_start`` to ``p_end`` [m] (horizontal).

    The route polyline is extended by :data:`ROUTE_EXTENSION` before its
    first vertex (along its first segment) and after its last (along its last
    segment), so progress keeps growing past the route's end and is negative
    for motion backwards from its start; inside the route it equals
    :meth:`RunResult.progress` (nearest point, SPEC §5 ``s_t``).
    """
    from ..metrics import distance_to_route

    xy = np.asarray(route_W, dtype=float)[:, :2]
    keep = np.concatenate([[True], route_segment_lengths(xy) > 0])
    xy = xy[keep]
    d0 = (xy[1] - xy[0]) / np.linalg.norm(xy[1] - xy[0])
    d1 = (xy[-1] - xy[-2]) / np.linalg.norm(xy[-1] - xy[-2])
    ext = np.vstack([xy[0] - ROUTE_EXTENSION * d0, xy, xy[-1] + ROUTE_EXTENSION * d1])
    _, s = distance_to_route(np.array([p_start[:2], p_end[:2]], dtype=float), ext)
    return float(s[1] - s[0])


def _ground_height(route_W, p) -> np.ndarray:
    """Terrain height under each CoM sample, read off the route's heights.

    Course routes run over the terrain at its surface height (their z), so the
    height under a point is the route's z at the nearest route point; on flat
    ground it is 0. Falls are measured as a drop of the CoM *above the
    terrain*, so walking down stairs is not a fall.
    """
    from ..metrics import ground_under

    route = np.asarray(route_W, dtype=float)
    if route.ndim != 2 or route.shape[1] < 3:
        return np.zeros(len(p))
    return ground_under(p, route)[0]


def classify(r, cfg: EvalConfig, module_size: float) -> dict:
    """Figures, status and ``f`` of one finished rollout ``r`` (a ``RunResult``).

    The rules of the module docstring: non-finite → diverged; CoM drop >
    ``fall_drop`` → fallen; an invalid gait (``r.validity["valid"]`` false,
    with ``cfg.validity``) → flipped or airborne; displacement <
    ``stuck_speed · duration`` → stuck;
    else ok with ``f = −speed`` or ``f = Val``. The figures include
    ``sim_s`` (simulated seconds: the run stops early at the route's end)
    and ``route_completed`` (it reached the route's end).
    """
    out: dict[str, Any] = {}
    progress = route_progress(r.route_W, r.com_p[0], r.com_p[-1])
    # A rollout ends early once it reaches the route's end (simulate's
    # stop_at_route_end): its speed is over the time it actually ran.
    run_time = float(getattr(r, "sim_time", cfg.duration) or cfg.duration)
    speed = progress / run_time
    z = r.com_p[:, 2] - _ground_height(r.route_W, r.com_p)
    tail = max(1, int(math.ceil(0.1 * len(z))))
    drop = float(z[0] - np.mean(z[-tail:]))
    fall_drop = cfg.fall_drop if cfg.fall_drop is not None \
        else 0.5 * module_size
    displacement = r.displacement()
    val_end = r.val_to_route_end()
    out.update(speed=_finite_or_none(speed), progress=_finite_or_none(progress),
               val=_finite_or_none(r.score.val), val_to_route_end=_finite_or_none(val_end),
               distance=_finite_or_none(r.score.distance),
               mean_speed=_finite_or_none(r.score.mean_speed),
               displacement=_finite_or_none(displacement), com_drop=_finite_or_none(drop),
               sim_s=run_time, route_completed=bool(getattr(r, "route_completed", False)))
    validity = getattr(r, "validity", None) or {}
    out.update({k: validity[k] for k in VALIDITY_KEYS if k in validity})
    if not all(math.isfinite(v) for v in (speed, r.score.val, val_end, drop, displacement)):
        out.update(status="diverged", reason="non-finite score", f=cfg.penalty_f)
    elif drop > fall_drop:
        out.update(status="fallen", reason=f"CoM ended {drop:.3f} m below its start "
                   f"(> {fall_drop:.3f} m)", f=cfg.penalty_f)
    elif cfg.validity and validity and not validity["valid"]:
        out.update(status=validity["invalid_reason"].split(":", 1)[0],
                   reason=validity["invalid_reason"], f=cfg.penalty_f)
    elif displacement < cfg.stuck_speed * cfg.duration:
        out.update(status="stuck", reason=f"CoM moved {displacement:.4f} m (< "
                   f"{cfg.stuck_speed * cfg.duration:.4f} m)", f=cfg.penalty_f)
    else:
        f = float(-speed if cfg.objective == "speed" else val_end)
        if cfg.incomplete_penalty and not out["route_completed"]:
            f += float(cfg.incomplete_penalty)
        out.update(status="ok", f=f)
    return out


def summarize(rows: list[dict]) -> dict:
    """Objective, worst status and mean figures of an evaluation's instance rows."""
    status = min((r["status"] for r in rows), key=STATUSES.index)
    figures: dict[str, Any] = {}
    for key in ("speed", "val", "progress", "distance", "displacement"):
        vals = [r[key] for r in rows if r.get(key) is not None]
        figures[key] = float(np.mean(vals)) if vals else None
    # Seconds actually simulated (early stops counted to their stop; issue 14 §4).
    figures["sim_s"] = float(sum(r.get("sim_s") or 0.0 for r in rows))
    figures["instances"] = rows
    return {"objective": float(np.mean([r["f"] for r in rows])), "status": status,
            "figures": figures}
