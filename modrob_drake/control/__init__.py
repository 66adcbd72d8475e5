"""Locomotion controllers of SPEC §1 as pure numpy cores (no pydrake).

* :mod:`.ijspeert` — Ijspeert phase-oscillator CPG (Ijspeert 2007, Sproewitz 2008);
* :mod:`.matsuoka` — Matsuoka mutually-inhibiting neuron CPG (Matsuoka 1985/87/2011);
* :mod:`.gait_table` — periodic keyframe gait table, the open-loop baseline.

The Drake wrappers live in :mod:`modrob_drake.systems.cpg` and
:mod:`modrob_drake.systems.gait_table`.
"""

from .gait_table import GaitTableCore
from .ijspeert import IjspeertCore, IjspeertParams, chain_adjacency, rk4_integrate
from .matsuoka import MatsuokaCore, MatsuokaParams, descending_chain_adjacency

__all__ = [
    "GaitTableCore",
    "IjspeertCore",
    "IjspeertParams",
    "MatsuokaCore",
    "MatsuokaParams",
    "chain_adjacency",
    "descending_chain_adjacency",
    "rk4_integrate",
]
