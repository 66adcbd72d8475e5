"""modrob_drake: modular robots on Drake.

Implements the methods of the 2021 report on choosing the optimal formation of
a modular robot from the geometry of its surroundings (see ``shared/SPEC.md``):
CPG locomotion (report §1), RGB-D surface classification (§2), learned inverse
kinematics (§3), procedural terrain (§4) and the motion-optimality score Val
(§5).
"""

__version__ = "0.1.0"
