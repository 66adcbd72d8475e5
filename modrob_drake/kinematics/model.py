"""The IK network and its weights file (SPEC §3, report Fig. 4).

Network: an MLP from the working point ``p`` (3, in the base module frame
``m0``) to the joint angles ``q`` (n). Layers by default as in the report:
1 module 3×32, 2 modules 3×64, 3 (or more) modules 3×256 with 20 % dropout;
ReLU activations (the report does not name one; ReLU is the usual default).

Angle representation: **direct angles**, each mapped linearly from its joint
range ``[lower, upper]`` onto ``[-1, 1]``. The modules' joint range is ±90°
(at most ±180°), an interval without wrap-around, so a ``(sin, cos)`` pair
would double the outputs and need an ``atan2`` that can leave the range
without removing any discontinuity. The input is standardised per axis
(mean / standard deviation of the training positions; a constant axis —
``z`` of the 1-module manipulator — gets scale 1).

Weights file (``torch.save``): a dict of a format tag, the ``state_dict``
(tensors) and plain-python metadata only, so ``torch.load(path,
weights_only=True)`` reads it: formation name, joint names and axes, module
size, limits, normalisation, layer sizes, dropout, activation and the
training figures (CV curve, chosen epochs, training MAE, times).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from modrob_drake._io import atomic_path
from modrob_drake.formation import Formation

from .fk import as_formation

__all__ = ["ACTIVATIONS", "IkMlp", "MODEL_FORMAT", "Normalization", "check_model_matches",
           "default_architecture", "load_model_file", "save_model_file"]

MODEL_FORMAT = "modrob_drake.learned_ik/1"
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU}


def default_architecture(num_modules: int) -> tuple[tuple[int, ...], float]:
    """The report's layers (SPEC §3): ``(hidden sizes, dropout)`` for a chain of ``num_modules``.

    1 module: 3×32; 2 modules: 3×64; 3 modules: 3×256 with 20 % dropout
    (longer chains, which the report does not train, get the 3-module net).
    """
    if isinstance(num_modules, bool) or not isinstance(num_modules, int) or num_modules < 1:
        raise ValueError(f"num_modules must be an integer >= 1; got {num_modules!r}")
    if num_modules == 1:
        return (32, 32, 32), 0.0
    if num_modules == 2:
        return (64, 64, 64), 0.0
    return (256, 256, 256), 0.2


class IkMlp(nn.Module):
    """MLP ``p (normalised, 3) → q (normalised, n)``: Linear–act(–Dropout) per hidden layer, then Linear."""

    def __init__(self, num_joints: int, hidden: tuple[int, ...], dropout: float = 0.0,
                 activation: str = "relu") -> None:
        super().__init__()
        if isinstance(num_joints, bool) or not isinstance(num_joints, int) or num_joints < 1:
            raise ValueError(f"num_joints must be an integer >= 1; got {num_joints!r}")
        hidden = tuple(int(h) for h in hidden)
        if not hidden or any(h < 1 for h in hidden):
            raise ValueError(f"hidden must be a non-empty list of positive sizes; got {hidden!r}")
        if not (0.0 <= float(dropout) < 1.0):
            raise ValueError(f"dropout must be in [0, 1); got {dropout!r}")
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}; "
                             f"got {activation!r}")
        layers: list[nn.Module] = []
        width = 3
        for h in hidden:
            layers += [nn.Linear(width, h), ACTIVATIONS[activation]()]
            if dropout > 0:
                layers.append(nn.Dropout(float(dropout)))
            width = h
        layers.append(nn.Linear(width, num_joints))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Normalization:
    """Affine maps ``p ↦ (p − p_mean) / p_scale`` and ``q ↦ (q − q_mid) / q_half``."""

    def __init__(self, p_mean, p_scale, q_mid, q_half) -> None:
        self.p_mean = np.asarray(p_mean, dtype=float)
        self.p_scale = np.asarray(p_scale, dtype=float)
        self.q_mid = np.asarray(q_mid, dtype=float)
        self.q_half = np.asarray(q_half, dtype=float)
        if self.p_mean.shape != (3,) or self.p_scale.shape != (3,) or np.any(self.p_scale <= 0):
            raise ValueError("Normalization: p_mean, p_scale must be 3 numbers, p_scale > 0")
        if self.q_mid.shape != self.q_half.shape or np.any(self.q_half <= 0):
            raise ValueError("Normalization: q_mid, q_half must have one shape, q_half > 0")

    @classmethod
    def fit(cls, p: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> "Normalization":
        """Input statistics of the training positions; output map from the joint limits."""
        mean = p.mean(axis=0)
        std = p.std(axis=0)
        std = np.where(std > 1e-9, std, 1.0)
        return cls(mean, std, (lower + upper) / 2.0, (upper - lower) / 2.0)

    def p_in(self, p: np.ndarray) -> np.ndarray:
        return (p - self.p_mean) / self.p_scale

    def q_out(self, y: np.ndarray) -> np.ndarray:
        return y * self.q_half + self.q_mid

    def q_in(self, q: np.ndarray) -> np.ndarray:
        return (q - self.q_mid) / self.q_half

    def to_dict(self) -> dict[str, list[float]]:
        return {"p_mean": self.p_mean.tolist(), "p_scale": self.p_scale.tolist(),
                "q_mid": self.q_mid.tolist(), "q_half": self.q_half.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Normalization":
        return cls(d["p_mean"], d["p_scale"], d["q_mid"], d["q_half"])


def save_model_file(path: str | os.PathLike, model: IkMlp, meta: dict[str, Any]) -> Path:
    """Write ``{format, state_dict, meta}`` with ``torch.save`` whole (temporary file + rename)."""
    path = Path(path)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    with atomic_path(path) as tmp:
        torch.save({"format": MODEL_FORMAT, "state_dict": state, "meta": meta}, tmp)
    return path


def load_model_file(path: str | os.PathLike) -> tuple[IkMlp, dict[str, Any]]:
    """Read a weights file safely (``weights_only=True``); return the network (eval mode) and metadata."""
    from .._io import load_weights_file

    blob = load_weights_file(path, "modrob weights file (learned IK)")
    if blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: not a learned-IK weights file (format tag "
                         f"{blob.get('format') if isinstance(blob, dict) else None!r}, "
                         f"expected {MODEL_FORMAT!r})")
    meta = blob.get("meta")
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: weights file lacks its metadata 'meta'")
    for key in ("formation", "joint_names", "joint_axes", "module_size", "lower", "upper",
                "normalization", "hidden", "dropout", "activation"):
        if key not in meta:
            raise ValueError(f"{path}: weights file lacks metadata {key!r}")
    model = IkMlp(len(meta["joint_names"]), tuple(meta["hidden"]), float(meta["dropout"]),
                  meta["activation"])
    try:
        model.load_state_dict(blob["state_dict"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the stored layer sizes ({exc})") from exc
    model.eval()
    return model, meta


def check_model_matches(meta: dict[str, Any], formation: Formation | str, where: str = "") -> None:
    """``ValueError`` unless the weights' metadata describe ``formation``.

    Compared: formation name, joint names, joint axes, module size and joint
    limits — a network trained on another chain (or other modules) would
    answer with wrong angles without any error.
    """
    f = as_formation(formation)
    lim = f.module.joint_limit
    checks = [
        ("formation", meta["formation"], f.name),
        ("joint_names", list(meta["joint_names"]), list(f.joint_names)),
        ("joint_axes", list(meta["joint_axes"]), list(f.joint_axes)),
    ]
    for key, got, want in checks:
        if got != want:
            raise ValueError(f"{where}weights file is for {key}={got!r}, but the formation "
                             f"has {key}={want!r}")
    if not np.isclose(float(meta["module_size"]), f.module.size, rtol=0, atol=1e-12):
        raise ValueError(f"{where}weights file is for module_size={meta['module_size']!r}, "
                         f"but the formation has {f.module.size!r}")
    if not (np.allclose(meta["lower"], -lim, atol=1e-12)
            and np.allclose(meta["upper"], lim, atol=1e-12)):
        raise ValueError(f"{where}weights file has joint limits {meta['lower']}..{meta['upper']}, "
                         f"but the formation has ±{lim!r}")
