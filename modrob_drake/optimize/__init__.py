"""CPG gait-parameter optimisation over closed-loop Drake simulations (SPEC §1).

SPEC §1: Powell's method (Sproewitz 2008, objective = mean forward speed), a
genetic algorithm (Kamimura 2003) — here scipy's differential evolution —
and CMA-ES, over the CPG's parameter vector; the report's score Val (§5) is
the alternative objective.

* :func:`optimize` — the whole run (journal, resume, executors, outputs), set by
  :class:`OptimizeSettings`;
* :class:`ParameterSpace` — named, bounded parameters ↔ unit cube ↔ Scenario;
* :func:`minimize` — the three optimisers behind one batch-objective interface
  (pure numpy/scipy/cma, no Drake);
* :class:`RolloutWorker` — one evaluation = rollouts on a reused diagram;
* ``modrob optimize`` — :func:`modrob_drake.optimize.cli.register`.
"""

from .evaluation import OBJECTIVES, EvalConfig, RolloutWorker, check_objective, penalty_value
from .executors import EXECUTORS, default_workers, make_executor
from .journal import Journal, JournalError, scenario_hash
from .optimizers import OPTIMIZERS, OptimizerTrace, minimize
from .run import OUTPUT_FILES, OptimizeResult, OptimizeSettings, optimize
from .space import (ParameterSpace, ParamInfo, available_parameters, default_parameter_names,
                    parse_bound)

__all__ = [
    "OBJECTIVES", "EXECUTORS", "OPTIMIZERS", "OUTPUT_FILES",
    "EvalConfig", "RolloutWorker", "check_objective", "penalty_value",
    "default_workers", "make_executor",
    "Journal", "JournalError", "scenario_hash",
    "OptimizerTrace", "minimize",
    "OptimizeResult", "OptimizeSettings", "optimize",
    "ParameterSpace", "ParamInfo", "available_parameters", "default_parameter_names",
    "parse_bound",
]
