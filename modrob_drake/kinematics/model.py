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

Weights file (``torch.save``), with a numpy copy beside it
(:mod:`.weights`: running the IK needs no torch): a dict of a format tag, the ``state_dict``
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
from .weights import (MODEL_FORMAT, Normalization, check_meta, check_model_matches,
                      write_numpy_weights)

__all__ = ["ACTIVATIONS", "IkMlp", "MODEL_FORMAT", "Normalization", "check_model_matches",
           "default_architecture", "load_model_file", "model_layers", "save_model_file"]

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


def save_model_file(path: str | os.PathLike, model: IkMlp, meta: dict[str, Any]) -> Path:
    """Write ``{format, state_dict, meta}`` with ``torch.save`` whole (temporary file + rename),
    and its numpy copy beside it (:func:`~.weights.write_numpy_weights`, read without torch)."""
    path = Path(path)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    with atomic_path(path) as tmp:
        torch.save({"format": MODEL_FORMAT, "state_dict": state, "meta": meta}, tmp)
    write_numpy_weights(path, model_layers(model), meta)
    return path


def model_layers(model: nn.Module) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(W (out, in), b)`` of every ``Linear`` of ``model`` in order, as float32 numpy arrays."""
    return [(m.weight.detach().cpu().numpy().astype(np.float32),
             m.bias.detach().cpu().numpy().astype(np.float32))
            for m in model.modules() if isinstance(m, nn.Linear)]


def load_model_file(path: str | os.PathLike) -> tuple[IkMlp, dict[str, Any]]:
    """Read a weights file safely (``weights_only=True``); return the network (eval mode) and metadata."""
    from .._io import load_weights_file

    blob = load_weights_file(path, "modrob weights file (learned IK)")
    if blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: not a learned-IK weights file (format tag "
                         f"{blob.get('format') if isinstance(blob, dict) else None!r}, "
                         f"expected {MODEL_FORMAT!r})")
    meta = blob.get("meta")
    if meta is None:
        raise ValueError(f"{path}: weights file lacks its metadata 'meta'")
    meta = check_meta(meta, path)
    model = IkMlp(len(meta["joint_names"]), tuple(meta["hidden"]), float(meta["dropout"]),
                  meta["activation"])
    try:
        model.load_state_dict(blob["state_dict"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the stored layer sizes ({exc})") from exc
    model.eval()
    return model, meta
