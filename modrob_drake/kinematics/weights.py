"""The learned IK's weights without torch: normalisation, metadata checks, the numpy copy (SPEC §3).

Training writes ``<name>.pt`` (``torch.save``, :mod:`.model`) and, beside it,
``<name>.npz``: the same layers as float32 arrays (``W0, b0, W1, b1, …`` in
torch's ``(out, in)`` layout), the metadata as JSON, and the SHA-256 of the
``.pt`` it was copied from. :func:`~.load.load_ik_weights` reads the ``.npz``
whenever it is the copy of the ``.pt`` asked for, so running the learned IK
(``manipulator_reach``, ``modrob ik eval``) needs numpy only; torch (the
``learn`` extra) is needed to train, or to read a ``.pt`` without a current
copy.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from modrob_drake._io import atomic_path
from modrob_drake.formation import Formation

from .fk import as_formation

__all__ = ["MODEL_FORMAT", "NUMPY_FORMAT", "META_KEYS", "Normalization", "check_meta",
           "check_model_matches", "load_numpy_weights", "numpy_weights_path",
           "write_numpy_weights"]

MODEL_FORMAT = "modrob_drake.learned_ik/1"
NUMPY_FORMAT = "modrob_drake.learned_ik.numpy/1"
#: Metadata every weights file must hold.
META_KEYS = ("formation", "joint_names", "joint_axes", "module_size", "lower", "upper",
             "normalization", "hidden", "dropout", "activation")

#: Layers as ``[(W (out, in), b (out,)), …]`` float32, input layer first.
Layers = list[tuple[np.ndarray, np.ndarray]]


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


def check_meta(meta: Any, path: str | os.PathLike) -> dict[str, Any]:
    """``meta`` if it is a dict with every key of ``META_KEYS``; else ``ValueError`` naming ``path``."""
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: weights file metadata is not a mapping")
    for key in META_KEYS:
        if key not in meta:
            raise ValueError(f"{path}: weights file lacks metadata {key!r}")
    return meta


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


def numpy_weights_path(path: str | os.PathLike) -> Path:
    """The numpy copy beside a ``.pt`` weights file: the same name with ``.npz``."""
    return Path(path).with_suffix(".npz")


def sha256_file(path: Path) -> str:
    """SHA-256 (hex) of the file at ``path``: what a numpy copy records of its ``.pt``."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_numpy_weights(pt_path: str | os.PathLike, layers: Layers, meta: dict[str, Any]
                        ) -> Path:
    """Write the numpy copy of ``pt_path``'s network beside it (whole: temporary file + rename).

    ``layers`` are the network's ``Linear`` layers ``(W (out, in), b)`` in
    order; they are stored as float32 (torch's precision, exactly).
    """
    pt_path = Path(pt_path)
    arrays: dict[str, np.ndarray] = {}
    for k, (W, b) in enumerate(layers):
        arrays[f"W{k}"] = np.asarray(W, dtype=np.float32)
        arrays[f"b{k}"] = np.asarray(b, dtype=np.float32)
    arrays["format"] = np.array(NUMPY_FORMAT)
    arrays["meta_json"] = np.array(json.dumps(meta))
    arrays["source_sha256"] = np.array(sha256_file(pt_path))
    out = numpy_weights_path(pt_path)
    with atomic_path(out) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return out


def load_numpy_weights(path: str | os.PathLike) -> tuple[Layers, dict[str, Any], str]:
    """Read a ``.npz`` copy: ``(layers, meta, sha256 of the .pt it copies)``; ``ValueError`` if it is none."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if "format" not in z.files or str(z["format"]) != NUMPY_FORMAT:
                raise ValueError(f"{path}: not a numpy learned-IK weights file (expected format "
                                 f"{NUMPY_FORMAT!r})")
            n = sum(1 for k in z.files if k.startswith("W"))
            layers = [(z[f"W{k}"].astype(np.float32), z[f"b{k}"].astype(np.float32))
                      for k in range(n)]
            meta = json.loads(str(z["meta_json"]))
            source = str(z["source_sha256"])
    except (OSError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read a numpy learned-IK weights file ({exc})") from exc
    return layers, check_meta(meta, path), source
