"""The adaptive robot against fixed gaits on one course (SPEC §6: the online choice).

:func:`compare_adaptive` runs a scenario whose camera → ``SurfaceClassifier``
→ ``GaitSupervisor`` chain picks the gait from a policy, then the same
formation on the same course (same random seed: terrain instance and start)
with each distinct gait the policy lists for that formation held fixed (no
camera, no supervisor), plus the scenario's own gait. Every run is scored
with the report's Val (eq. 21) with T the time along the whole route
(:meth:`~modrob_drake.simulate.RunResult.val_to_route_end`), so a run that
does not reach the route's end is charged for the rest at the target speed.
``bench/adaptive.py`` is its command line.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from .. import scenario as sc
from ..policy import GaitPolicy

__all__ = ["FixedRuns", "compare_adaptive", "run_fixed", "run_figures"]

#: The figures of a run kept by :func:`compare_adaptive`.
FIGURES = ("val", "val_to_route_end", "route_completed", "completion_time", "progress",
           "tr", "v_tr", "a_tr", "total_time", "wall_time")


def run_figures(result) -> dict:
    """Val (eq. 21) and its terms, completion and progress of a ``RunResult``."""
    s = result.summary()
    return {k: s[k] for k in FIGURES}


def _without_supervisor(scenario: sc.Scenario) -> sc.Scenario:
    s = copy.deepcopy(scenario)
    s.camera.enabled = False
    s.supervisor.policy = ""
    s.visualization.recording = False
    return s.validate()


class FixedRuns:
    """Runs of ``scenario`` without camera and supervisor, one fixed gait each, on one diagram.

    The diagram is built once and every run re-uses it and its simulator
    (reset to the defaults, then the gait written in), as the optimiser's
    rollouts do (:class:`~modrob_drake.optimize.evaluation.RolloutWorker`):
    the same runs as fresh builds bit for bit (``tests/test_playback.py``,
    ``tests/test_study.py``), without a build per gait.
    """

    def __init__(self, scenario: sc.Scenario):
        from pydrake.systems.analysis import Simulator

        from ..builder import build

        self.built = build(_without_supervisor(scenario))
        self.simulator = Simulator(self.built.diagram)

    def run(self, parameters: Any | None = None):
        """One run with the CPG held at ``parameters`` (:func:`run_fixed`)."""
        from ..optimize.evaluation import simulate_gait
        from ..simulate import simulate

        if parameters is None:
            return simulate(self.built, progress=False, simulator=self.simulator)
        self.built.controller.params.with_vector(parameters)  # validates (ValueError names it)
        return simulate_gait(self.built, parameters, self.simulator)


def run_fixed(scenario: sc.Scenario, parameters: Any | None = None):
    """``scenario`` without camera and supervisor, its CPG held at ``parameters``.

    ``parameters``: the controller's ``parameters``-port vector (a policy
    entry's); None = the scenario's own gait. The vector is written into the
    controller's numeric parameter before the run starts, as an optimisation
    rollout does, so any controller a policy can name is covered exactly.
    Several gaits on one scenario: :class:`FixedRuns` (one build).
    """
    return FixedRuns(scenario).run(parameters)


def compare_adaptive(scenario: sc.Scenario, policy: GaitPolicy | None = None) -> dict:
    """The adaptive run of ``scenario`` and every fixed gait of ``policy`` on its course.

    ``policy``: default the scenario's ``supervisor.policy``. Returns
    ``{"runs", "best_fixed", "adaptive_minus_best_fixed",
    "adaptive_beats_every_fixed_gait"}``: ``runs["adaptive"]`` (with
    ``switches``: (time, active group, x of the centre of mass) at each change
    of the active group), ``runs["fixed: preset gait"]`` and one
    ``runs["fixed: gait of <terrain>"]`` per distinct gait of the formation in
    the policy (``policy_groups``: the groups the policy chooses it for; a
    policy gait equal to the scenario's own is not run twice — the preset run
    lists it under ``same_as``).
    """
    from ..builder import build, resolve_data_path
    from ..simulate import simulate

    if not scenario.supervisor.policy:
        raise ValueError("the scenario has no supervisor (supervisor.policy is empty)")
    if policy is None:
        policy = GaitPolicy.load(resolve_data_path(scenario.supervisor.policy))
    adaptive = copy.deepcopy(scenario)
    adaptive.visualization.recording = False
    built = build(adaptive)
    r = simulate(built, progress=False)
    runs: dict[str, dict] = {"adaptive": run_figures(r)}
    t, g = r.timeline["active_group"]
    x = np.interp(t, r.com_t, r.com_p[:, 0])
    runs["adaptive"]["switches"] = [
        (float(t[k]), [int(v) for v in g[k]], round(float(x[k]), 3))
        for k in range(1, len(t)) if np.any(g[k] != g[k - 1])]
    fixed_runs = FixedRuns(scenario)          # one diagram for every fixed gait
    runs["fixed: preset gait"] = run_figures(fixed_runs.run())
    formation = built.formation.name
    gaits: dict[tuple, dict] = {}
    for e in policy.entries:
        if e.formation != formation:
            continue
        gi = gaits.setdefault(tuple(e.parameters), {"terrain": e.terrain, "used_for": []})
        best = policy.best(e.group, e.formation)
        if best is not None and tuple(best.parameters) == tuple(e.parameters) \
                and list(e.group) not in gi["used_for"]:
            gi["used_for"].append(list(e.group))
    own = built.controller.params.to_vector()
    for params, gi in gaits.items():
        if np.array_equal(np.asarray(params), own):  # the preset run already is this gait
            runs["fixed: preset gait"].setdefault("same_as", []).append(gi["terrain"])
            runs["fixed: preset gait"]["policy_groups"] = gi["used_for"]
            continue
        name = f"fixed: gait of {gi['terrain']}"
        runs[name] = run_figures(fixed_runs.run(params))
        runs[name]["policy_groups"] = gi["used_for"]
    fixed = {k: v["val_to_route_end"] for k, v in runs.items() if k.startswith("fixed")}
    best_fixed = min(fixed, key=fixed.get)
    return {"runs": runs, "best_fixed": best_fixed,
            "adaptive_minus_best_fixed": runs["adaptive"]["val_to_route_end"] - fixed[best_fixed],
            "adaptive_beats_every_fixed_gait": bool(runs["adaptive"]["val_to_route_end"]
                                                    < fixed[best_fixed])}
