"""Early termination of rollouts that are stuck, fallen or flipped (issue 14 §4; SPEC §5, §6).

Most of an optimisation's simulated seconds go to gaits that stopped making
progress long before the horizon (a caterpillar stuck at a riser since
second 5 of 60). :func:`~modrob_drake.simulate.simulate` with
``early_stop=EarlyStop()`` checks the rules below every
:attr:`EarlyStop.check_period` simulated seconds (at its chunk boundaries,
from the formation's state at the last logged sample: one centre-of-mass and
two body poses per check, no pass over the log) and ends the run when one
holds. A diverged simulation already raises
(:class:`~modrob_drake.simulate.SimulationDiverged`).

Rules (all measured at the check times ``t_k = k · check_period``):

* **stuck**: the route progress ``s`` of the centre of mass (the arc-length
  position of its nearest route point, SPEC §5 ``s_t``) gained over the last
  :attr:`~EarlyStop.window` seconds is below ``min_progress`` module edges
  (``s(t) − s(t − window) < min_progress · module edge``), and the centre of
  mass stayed within ``max_wander`` module edges (horizontally) of where it
  is now at every check of that window: a robot that walks away from the
  route or backwards is moving, not stuck, and is left to run. Defaults 10 s,
  0.1 edge (1 cm for the 10 cm modules, i.e. 1 mm/s, 1.25 % of the
  caterpillar's target speed) and 0.5 edge (5 cm). Measured with
  ``bench/early_stop.py`` (caterpillar-6 on ``stairs_up@0.03``,
  ``stairs_up@0.06`` and flat): runs that ended ``ok`` stalled at most 7 s
  before moving on (a 5 s window judged some of them stuck); the robots
  stuck at a riser rock within 1-8 cm; with 1 edge of wander one gait that
  wandered 7.6 cm while gaining 0.6 cm was stopped at 15 s, and its full run
  went 20 cm further before it flipped;
* **fallen**: the centre of mass stays more than ``fall_drop`` (default half
  a module edge, the same as :func:`~modrob_drake.optimize.evaluation.classify`)
  lower *above the terrain* (the route's z under it) than at the start, at
  every check of the last :attr:`~EarlyStop.fall_hold` seconds;
* **flipped** (only with ``invalid=True``): the base or the camera module
  tilts beyond :data:`~modrob_drake.validity.FLIP_TILT_DEG` at every check of
  the last :attr:`~EarlyStop.flip_hold` seconds (longer than
  :data:`~modrob_drake.validity.MAX_FLIP_STRETCH`, the validity rule's
  admissible stretch).

Scoring a stopped run (so that the ranking of candidates does not change
against running to the end): the run gets the score it would have had had
it gone on *as it was going*. Its logs are extended from the stop to the
horizon by replaying its last ``R`` seconds (the rule's window: ``window``,
``fall_hold`` or ``flip_hold``) over and over, in place (a stuck robot keeps
wriggling where it is; a robot lying on its back stays there). With
``drift=True`` the centre of mass is also shifted by the displacement it made
over those seconds at every repetition (it keeps creeping at its rate):
measured with ``bench/early_stop.py`` (58 candidates, 30 s), in place
matches the full runs better — a robot rocking at a riser that slid back
2-3 cm over the window does not go on sliding back (largest |Δ speed| of a
stopped run against its full run 0.0013 m/s in place, 0.0050 m/s with drift,
on ``stairs_up@0.06``; the README has the figures). Sample times continue the log's period to
the horizon. Then the normal rules score the extended run unchanged: Val
and its terms (SPEC §5, eqs. 16–21, with T the full horizon), T to the
route's end, the validity figures, and the stuck / fallen / flipped
classification of the optimiser. ``RunResult.stopped_early`` records
``{"reason", "t", "rule", "replay", "drift"}``; ``RunResult.sim_time`` is the horizon the score
stands for and ``stopped_early["t"]`` the simulated part. The formation's
state log (``RunResult.state``) is not extended: it holds what was simulated.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["EarlyStop", "StopMonitor", "extend_logs", "extend_run"]

#: Rule names, in the order they are checked.
RULES = ("fallen", "flipped", "stuck")


def _positive(name: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise ValueError(f"early_stop.{name} must be a positive number; got {x!r}")
    return float(x)


@dataclass(frozen=True)
class EarlyStop:
    """The early-termination rules and their thresholds (module docstring; issue 14 §4).

    Attributes:
        window: stuck window W [s] (>= check_period).
        min_progress: stuck if the route progress over W is below this many
            module edges (>= 0; 0 turns the stuck rule off).
        max_wander: ... and the CoM stayed within this many module edges of
            its current horizontal position at every check of W (> 0).
        fall_hold: fallen if the CoM drop exceeds ``fall_drop`` at every check
            over this long [s] (>= check_period).
        fall_drop: drop above the terrain that counts as fallen [m]; None =
            half the module edge (:func:`~modrob_drake.optimize.evaluation.classify`'s).
        flip_hold: flipped if the base or camera tilt exceeds the validity
            bound at every check over this long [s] (>= check_period).
        invalid: apply the flipped rule (off when the optimiser does not
            penalise invalid gaits, ``EvalConfig.validity=False``).
        check_period: simulated seconds between checks (0.25 .. 1).
        drift: in the replay, shift the centre of mass by the stretch's
            displacement at every repetition (the robot keeps creeping at its
            rate); False (default) = the stretch replayed in place.
    """

    window: float = 10.0
    min_progress: float = 0.1
    max_wander: float = 0.5
    fall_hold: float = 3.0
    fall_drop: float | None = None
    flip_hold: float = 1.0
    invalid: bool = True
    check_period: float = 0.5
    drift: bool = False

    def __post_init__(self):
        cp = _positive("check_period", self.check_period)
        if not 0.25 <= cp <= 1.0:
            raise ValueError(f"early_stop.check_period must be within 0.25 .. 1 s (checks "
                             f"every 0.25-1 s of simulated time); got {self.check_period!r}")
        for name in ("window", "fall_hold", "flip_hold"):
            if _positive(name, getattr(self, name)) < cp - 1e-12:
                raise ValueError(f"early_stop.{name} must be >= check_period ({cp:g} s); got "
                                 f"{getattr(self, name)!r}")
        mp = self.min_progress
        if isinstance(mp, bool) or not isinstance(mp, (int, float)) or not math.isfinite(mp) \
                or mp < 0:
            raise ValueError(f"early_stop.min_progress must be a number >= 0 (module edges); "
                             f"got {mp!r}")
        _positive("max_wander", self.max_wander)
        if self.fall_drop is not None:
            _positive("fall_drop", self.fall_drop)
        for name in ("invalid", "drift"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"early_stop.{name} must be true or false; got "
                                 f"{getattr(self, name)!r}")

    def to_dict(self) -> dict:
        """JSON-ready form (journal headers, evaluation rows)."""
        return asdict(self)

    def monitor(self, built, chunk: float) -> "StopMonitor":
        """A :class:`StopMonitor` for one run of ``built`` (``chunk``: simulate's chunk [s])."""
        return StopMonitor(self, built, chunk)


class StopMonitor:
    """The rules of one run: ``check(t, plant_context)`` at chunk boundaries (module docstring).

    ``plant_context`` holds the formation's state at the last logged sample
    (time ``t``). ``start(plant_context)`` records the start (t = 0) height.
    After a stop, :attr:`stopped` is ``{"reason", "t", "rule", "replay", "drift"}``.
    """

    def __init__(self, cfg: EarlyStop, built, chunk: float):
        from .validity import tilt_bodies

        self.cfg = cfg
        self._built = built
        self._route = np.asarray(built.route_W, dtype=float)
        size = float(built.formation.module.size)
        self._min_progress = cfg.min_progress * size
        self._max_wander = cfg.max_wander * size
        self._fall_drop = cfg.fall_drop if cfg.fall_drop is not None else 0.5 * size
        self._bodies = list(tilt_bodies(built).values()) if cfg.invalid \
            and not built.formation.fixed_base else []
        # check_period is a multiple of chunk's grid only if the caller's chunk divides it
        self._every = max(1, int(round(cfg.check_period / chunk)))
        self._period = self._every * chunk
        self.next_check = self._period
        self._t: list[float] = []
        self._s: list[float] = []
        self._xy: list[np.ndarray] = []
        self._fallen_since: float | None = None
        self._flipped_since: float | None = None
        self._h0: float | None = None
        self.stopped: dict | None = None

    def _record(self, t: float, plant_context, com=None) -> tuple[float, float]:
        p = self._com(plant_context) if com is None else np.asarray(com)
        h, s = self._height_and_s(p)
        self._t.append(float(t))
        self._s.append(s)
        self._xy.append(p[:2].copy())
        return h, s

    def _height_and_s(self, p: np.ndarray) -> tuple[float, float]:
        from .metrics import ground_under

        z, s = ground_under(p[None, :], self._route)
        return float(p[2]) - float(z[0]), float(s[0])

    def _since(self, since: float | None, holds: bool) -> float | None:
        """When a condition that ``holds`` now began: the previous check's time if it is new."""
        if not holds:
            return None
        return self._t[-2] if since is None else since

    def _com(self, plant_context) -> np.ndarray:
        plant, mi = self._built.plant, self._built.model_instance
        return np.asarray(plant.CalcCenterOfMassPositionInWorld(plant_context, [mi]))

    def start(self, plant_context) -> None:
        """Record the state at t = 0 (the reference of the fall and progress rules)."""
        self._t, self._s, self._xy = [], [], []
        self._h0, _ = self._record(0.0, plant_context)

    def due(self, t: float) -> bool:
        """Whether ``t`` is a check time."""
        return t >= self.next_check - 1e-9

    def check(self, t: float, plant_context, com=None) -> bool:
        """Apply the rules at check time ``t``; True (and :attr:`stopped` set) to stop.

        ``com``: the centre of mass of the state in ``plant_context`` when the
        caller has computed it already (the open loop's route-end check), so
        it is not computed twice; None = computed here.
        """
        cfg = self.cfg
        self.next_check += self._period
        h, s = self._record(t, plant_context, com)
        eps = 1e-9
        self._fallen_since = self._since(self._fallen_since,
                                         self._h0 is not None and self._h0 - h > self._fall_drop)
        if self._fallen_since is not None and t - self._fallen_since >= cfg.fall_hold - eps:
            return self._stop("fallen", t, cfg.fall_hold,
                              f"CoM {self._h0 - h:.3f} m below its start height (> "
                              f"{self._fall_drop:.3f} m) for {t - self._fallen_since:.1f} s")
        if self._bodies:
            from .validity import FLIP_TILT_DEG, tilt_deg

            plant = self._built.plant
            tilt = max(float(tilt_deg(plant.EvalBodyPoseInWorld(plant_context, b)
                                      .rotation().matrix())) for b in self._bodies)
            self._flipped_since = self._since(self._flipped_since, tilt > FLIP_TILT_DEG)
            if self._flipped_since is not None and t - self._flipped_since >= cfg.flip_hold - eps:
                return self._stop("flipped", t, cfg.flip_hold,
                                  f"tilt {tilt:.0f} deg > {FLIP_TILT_DEG:g} deg for "
                                  f"{t - self._flipped_since:.1f} s")
        if self._min_progress > 0 and t >= cfg.window - eps:
            k = int(np.searchsorted(self._t, t - cfg.window - eps))
            gained = s - self._s[k]
            wander = float(np.max(np.linalg.norm(np.asarray(self._xy[k:]) - self._xy[-1],
                                                 axis=1)))
            if gained < self._min_progress and wander <= self._max_wander:
                return self._stop("stuck", t, cfg.window,
                                  f"{gained * 100:.1f} cm along the route in the last "
                                  f"{cfg.window:g} s (< {self._min_progress * 100:.1f} cm), "
                                  f"within {wander * 100:.1f} cm")
        return False

    def _stop(self, rule: str, t: float, replay: float, reason: str) -> bool:
        self.stopped = {"rule": rule, "t": float(t), "replay": float(replay),
                        "drift": bool(self.cfg.drift),
                        "reason": f"{rule}: {reason} at t = {t:.1f} s"}
        return True


def extend_logs(stopped: dict, horizon: float, period: float, com_t: np.ndarray,
                com_p: np.ndarray, com_v: np.ndarray, rows: dict[str, np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The logs of a stopped run extended to ``horizon`` (module docstring: replay).

    ``com_t`` (N,), ``com_p``/``com_v`` (N, 3): the centre-of-mass log at
    ``period``; ``rows``: other per-sample arrays at the same times (state,
    set-points), whose rows are repeated with the same
    source samples. The last ``stopped["replay"]`` seconds of samples are
    repeated, in place, or (``stopped["drift"]`` true) with the positions
    shifted at each repetition by the CoM displacement over that stretch.
    New sample times are ``k · period`` up to ``horizon``, continuing the log.
    """
    com_t = np.asarray(com_t, dtype=float)
    n = len(com_t)
    k_last = int(round(com_t[-1] / period))
    k_end = int(math.floor(horizon / period + 1e-9))
    m = k_end - k_last
    if m <= 0 or n < 2:
        return com_t, com_p, com_v, rows
    w = int(min(n - 1, max(1, round(stopped["replay"] / period))))
    j = np.arange(m)
    src = n - w + (j % w)
    reps = (j // w + 1)[:, None]
    shift = com_p[-1] - com_p[n - 1 - w] if stopped.get("drift", False) else np.zeros(3)
    t_ext = np.concatenate([com_t, np.arange(k_last + 1, k_end + 1) * period])
    p_ext = np.vstack([com_p, com_p[src] + reps * shift])
    v_ext = np.vstack([com_v, com_v[src]])
    out = {}
    for key, a in rows.items():
        a = np.asarray(a)
        out[key] = a if len(a) != n else np.concatenate([a, a[src]])
    return t_ext, p_ext, v_ext, out


def extend_run(built, stopped: dict, duration: float, chunk: float, stop_at_route_end: bool,
               com: tuple, state_t: np.ndarray, rows: dict[str, np.ndarray],
               completion_index) -> tuple:
    """The logs of a stopped run as :func:`~modrob_drake.simulate.simulate` scores them.

    :func:`extend_logs` to ``duration`` at the score's sample period; then,
    with ``stop_at_route_end``, cut where that run would have ended: at the
    end of the chunk in which the extended CoM reached the route's end.
    ``com`` = ``(t, p, v)``; ``rows`` as for :func:`extend_logs` (``state_t``
    is extended with them when it has the CoM log's length);
    ``completion_index(p, route)``: the first sample at the route's end or
    None (:func:`modrob_drake.simulate.route_completion_index`, passed in: the
    simulation imports this module). Returns
    ``(com_t, com_p, com_v, state_t, rows, horizon)``.
    """
    com_t, com_p, com_v = (np.asarray(a) for a in com)
    rows = {k: v for k, v in rows.items() if v is not None}
    same = len(state_t) == len(com_t)
    com_t, com_p, com_v, rows = extend_logs(stopped, duration, built.scenario.score.sample_period,
                                            com_t, com_p, com_v, rows)
    horizon = float(com_t[-1])
    done = completion_index(com_p, built.sink.route)
    if stop_at_route_end and done is not None:
        horizon = min(duration, math.ceil(com_t[done] / chunk - 1e-9) * chunk)
        keep = int(np.count_nonzero(com_t <= horizon + 1e-9))
        rows = {k: v[:keep] if len(v) == len(com_t) else v for k, v in rows.items()}
        com_t, com_p, com_v = com_t[:keep], com_p[:keep], com_v[:keep]
    return com_t, com_p, com_v, (com_t if same else state_t), rows, horizon
