"""The study of the report's aim (SPEC §6): terrain class × formation → Val, and the policy."""

from .cells import Cell, cell_scenario, rescore, terrain_group
from .cross import choose_gaits, choose_group_gaits, cross_evaluate, make_policy
from .envelope import envelope
from .run import study
from .settings import DEFAULT_FORMATIONS, DEFAULT_TERRAINS, StudySettings, expand_terrains

__all__ = ["DEFAULT_FORMATIONS", "DEFAULT_TERRAINS", "Cell", "StudySettings", "cell_scenario",
           "choose_gaits", "choose_group_gaits", "cross_evaluate", "envelope",
           "expand_terrains", "make_policy", "rescore", "study", "terrain_group"]
