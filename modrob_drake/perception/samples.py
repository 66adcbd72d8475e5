"""Storage of rendered surface samples (SPEC §2): the manifest, the surface
files and the world points of a sample's target patch.

A dataset folder holds ``manifest.json`` and one ``surface_XXXXX.npz`` per
surface, written by :func:`~.dataset.make_dataset` (the generator's family)
or :func:`~.family.make_family_dataset` (the independent family).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from modrob_drake.perception.geometry import points_from_depth

__all__ = ["FORMAT", "load_manifest", "list_samples", "load_sample", "sample_points"]

FORMAT = "modrob_drake.perception.dataset/1"



def load_manifest(data_dir: str | os.PathLike) -> dict[str, Any]:
    """The ``manifest.json`` of a dataset (ValueError naming the file if it is missing,
    unreadable or holds no ``surfaces`` list)."""
    path = Path(data_dir) / "manifest.json"
    if not path.is_file():
        raise ValueError(f"data_dir: {str(data_dir)!r} holds no manifest.json (not a dataset "
                         "written by make_dataset)")
    from modrob_drake._io import read_json_file

    m = read_json_file(path, "dataset manifest")
    if not isinstance(m, dict) or not isinstance(m.get("surfaces"), list):
        raise ValueError(f"{path}: not a dataset manifest (no 'surfaces' list)")
    return m


def list_samples(data_dir: str | os.PathLike) -> list[Path]:
    """The surface files of a dataset, in manifest order."""
    m = load_manifest(data_dir)
    return [Path(data_dir) / e["file"] for e in m["surfaces"]]


def load_sample(path: str | os.PathLike) -> dict[str, Any]:
    """One surface: arrays, ``truth`` (dict), ``camera_info`` (CameraInfo) and
    ``X_WC`` (4×4)."""
    import zipfile

    from pydrake.systems.sensors import CameraInfo

    if not Path(path).is_file():
        raise ValueError(f"{path}: surface file of the dataset is missing")
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
        out["truth"] = json.loads(str(out["truth"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path}: not a readable surface file ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})") from None
    w, h, fx, fy, cx, cy = out["intrinsics"]
    out["camera_info"] = CameraInfo(int(w), int(h), fx, fy, cx, cy)
    out["target_label"] = int(out["target_label"])
    return out


def sample_points(sample: Mapping[str, Any], *, model: str = "pinhole", noisy: bool = True,
                  mask: np.ndarray | None = None) -> np.ndarray:
    """World points of the surface under study (report eq. 1–2): the depth
    image (noisy or exact) back-projected through ``mask`` (default: the
    label image's target patch)."""
    depth = sample["depth_noisy"] if noisy else sample["depth"]
    if mask is None:
        mask = sample["label"] == sample["target_label"]
    return points_from_depth(depth, sample["camera_info"], sample["X_WC"], model=model,
                             mask=mask)
