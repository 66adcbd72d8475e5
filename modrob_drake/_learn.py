"""The ``learn`` extra (torch): imported only where a network is trained or the segnet runs.

``pip install modrob-drake`` leaves torch out; simulation, terrain, the
geometric classifier, optimisation, the study and the learned IK at run time
(its numpy weights copy) never import it. What does need it calls
:func:`import_torch`, which turns a missing torch into one clear error.
"""

from __future__ import annotations

__all__ = ["LEARN_EXTRA", "NeedsLearnExtra", "import_torch"]

#: The one-line hint of every error about a missing torch.
LEARN_EXTRA = "needs the learn extra: pip install modrob-drake[learn]"


class NeedsLearnExtra(ValueError):
    """torch is not installed but the requested work needs it (a ``ValueError``: bad setup)."""


def import_torch(what: str):
    """``import torch`` for ``what`` (e.g. ``"modrob ik train"``); ``NeedsLearnExtra`` if absent."""
    try:
        import torch
    except ImportError:
        raise NeedsLearnExtra(f"{what} {LEARN_EXTRA}") from None
    return torch
