"""Modules and formations of identical modules (report §1, §3), and their SDFormat models."""

from .formation import (AXES, DEFAULT_PRESETS, FACES, Formation, ModuleNode, caterpillar,
                        from_name, manipulator, quadruped, snake)
from .module import ModuleSpec

__all__ = ["AXES", "DEFAULT_PRESETS", "FACES", "Formation", "ModuleNode", "ModuleSpec",
           "caterpillar", "from_name", "manipulator", "quadruped", "snake"]
