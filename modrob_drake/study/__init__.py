"""The study of the report's aim (SPEC §6): terrain class × formation → Val, and the policy."""

from .run import (DEFAULT_FORMATIONS, DEFAULT_TERRAINS, StudySettings, cell_scenario,
                  choose_gaits, cross_evaluate, make_policy, rescore, study, terrain_group)

__all__ = ["DEFAULT_FORMATIONS", "DEFAULT_TERRAINS", "StudySettings", "cell_scenario",
           "choose_gaits", "cross_evaluate", "make_policy", "rescore", "study", "terrain_group"]
