"""Learned inverse kinematics of chain formations (SPEC §3, report §3 and Table 3).

* :mod:`.fk` — forward kinematics: analytic modified DH (Craig) from the
  module geometry, and Drake ``MultibodyPlant`` frame poses; Jacobians;
* :mod:`.samples` — random joint tuples → FK → samples of a parent and all
  its child formations, de-duplication, sample files;
* :mod:`.branches` — the canonical IK branch of each sample (single-valued
  training targets where IK has several solutions);
* :mod:`.model`, :mod:`.train` — the MLP, 5-fold CV training, weights files;
* :mod:`.solve` — :class:`LearnedIk` (network + projected Levenberg–Marquardt
  refinement);
* :mod:`.evaluate` — the report's Table 3 re-measured.
"""

from .branches import TARGETS, canonical_solutions, ik_solutions
from .evaluate import evaluate_ik, evaluation_tuples
from .fk import FK_METHODS, DhChain, DhParameters, DrakeChainFk, as_formation, chain_fk
from .model import IkMlp, default_architecture, load_model_file
from .samples import (IkSamples, deduplicate, generate_samples, load_samples, make_samples,
                      sample_joint_tuples, samples_from_parent, save_samples)
from .solve import CONVERGED_TOL, IkResult, LearnedIk, refine_ik, refine_single
from .train import FitResult, TrainReport, fit_ik, train_ik

__all__ = [
    "CONVERGED_TOL", "DhChain", "DhParameters", "DrakeChainFk", "FK_METHODS", "FitResult",
    "IkMlp", "IkResult", "IkSamples", "LearnedIk", "TARGETS", "TrainReport", "as_formation",
    "canonical_solutions", "chain_fk", "deduplicate", "default_architecture", "evaluate_ik", "evaluation_tuples", "fit_ik",
    "generate_samples", "ik_solutions", "load_model_file", "load_samples", "make_samples",
    "refine_ik", "refine_single",
    "sample_joint_tuples", "samples_from_parent", "save_samples", "train_ik",
]
