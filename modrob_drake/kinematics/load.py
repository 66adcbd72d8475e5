"""Reading a learned-IK weights file: its numpy copy where current, else the ``.pt`` (SPEC §3).

Apart from :mod:`.weights` (numpy only) because a ``.pt`` without a current copy
is read through :mod:`.model`, which imports torch and :mod:`.weights`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from modrob_drake._learn import import_torch

from .weights import Layers, load_numpy_weights, numpy_weights_path, sha256_file

__all__ = ["load_ik_weights"]


def load_ik_weights(path: str | os.PathLike) -> tuple[Layers, dict[str, Any]]:
    """The layers and metadata of a learned-IK weights file, without torch where possible.

    ``path`` a ``.npz``: read it. Otherwise (a ``.pt``): its ``.npz`` copy
    when that is present and was made from this very file (SHA-256), else
    the ``.pt`` itself with torch — ``NeedsLearnExtra`` (a ``ValueError``)
    if torch is not installed.
    """
    path = Path(path)
    if path.suffix == ".npz":
        layers, meta, _ = load_numpy_weights(path)
        return layers, meta
    copy = numpy_weights_path(path)
    if copy.is_file():
        layers, meta, source = load_numpy_weights(copy)
        if source == sha256_file(path):
            return layers, meta
    import_torch(f"{path}: reading a .pt without its numpy copy ({copy.name}, written by "
                 "`modrob ik train` / `modrob ik export`)")
    from .model import load_model_file, model_layers

    model, meta = load_model_file(path)
    return model_layers(model), meta
