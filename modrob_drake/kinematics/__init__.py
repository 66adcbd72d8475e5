"""Learned inverse kinematics of chain formations (SPEC §3, report §3 and Table 3).

* :mod:`.fk` — forward kinematics: analytic modified DH (Craig) from the
  module geometry, and Drake ``MultibodyPlant`` frame poses; Jacobians;
* :mod:`.samples` — random joint tuples → FK → samples of a parent and all
  its child formations, de-duplication, sample files;
* :mod:`.branches` — the canonical IK branch of each sample (single-valued
  training targets where IK has several solutions);
* :mod:`.model`, :mod:`.train` — the MLP, 5-fold CV training, weights files
  (torch: the ``learn`` extra; their names here are imported on first use);
* :mod:`.weights` — the weights' numpy copy, read without torch;
* :mod:`.refine` — projected Levenberg–Marquardt refinement on the DH model;
* :mod:`.solve` — :class:`LearnedIkModel` (network as a numpy forward pass +
  refinement);
* :mod:`.evaluate` — the report's Table 3 re-measured.
"""

import importlib

from .branches import TARGETS, canonical_solutions, ik_solutions
from .evaluate import evaluate_ik, evaluation_tuples
from .fk import FK_METHODS, DhChain, DhParameters, DrakeChainFk, as_formation, chain_fk
from .samples import (IkSamples, deduplicate, generate_samples, load_samples, make_samples,
                      sample_joint_tuples, samples_from_parent, save_samples)
from .refine import CONVERGED_TOL, IkResult, refine_ik, refine_single
from .solve import LearnedIkModel

#: Names that need torch, imported from their module when first used.
_TORCH_NAMES = {"IkMlp": "model", "default_architecture": "model", "load_model_file": "model",
                "FitResult": "train", "TrainReport": "train", "fit_ik": "train",
                "train_ik": "train"}

__all__ = [
    "CONVERGED_TOL", "DhChain", "DhParameters", "DrakeChainFk", "FK_METHODS", "FitResult",
    "IkMlp", "IkResult", "IkSamples", "LearnedIkModel", "TARGETS", "TrainReport", "as_formation",
    "canonical_solutions", "chain_fk", "deduplicate", "default_architecture", "evaluate_ik", "evaluation_tuples", "fit_ik",
    "generate_samples", "ik_solutions", "load_model_file", "load_samples", "make_samples",
    "refine_ik", "refine_single",
    "sample_joint_tuples", "samples_from_parent", "save_samples", "train_ik",
]


def __getattr__(name: str):
    """The torch-dependent names of ``_TORCH_NAMES`` (PEP 562: importing the package stays torch-free)."""
    if name in _TORCH_NAMES:
        return getattr(importlib.import_module(f".{_TORCH_NAMES[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
