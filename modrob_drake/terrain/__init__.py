"""Procedural terrain (report §4, SPEC §4): generators, courses, presets.

    planar_patch(...)   algorithm 1 — horizontal/inclined polygons (eq. 13, 14)
    arc_patch(...)      algorithm 2 — elliptic-cylinder humps (eq. 15)
    stairs(...)         algorithm 3 — stairs as solid boxes
    Course              ground + placed patches -> SDFormat model + meshes + sidecar
    preset(name)        the courses of PRESETS, sized for a ~0.6 m modular robot, and the
                        difficulty ladders' levels LADDER@LEVEL (.ladders: ladder_levels)
    generate_cached     write a course once per parameter set (.cache)
    assign_render_labels  one render label per patch after parsing (Drake)
    preview_png         top view + route profile picture

Ground truth (SPEC §2) and report Table 4 are in :mod:`.classes`.
"""

from .classes import TABLE4, TABLE4_BY_ALGORITHM
from .cache import generate_cached
from .course import Course, assign_render_labels, canonical_json, load_sidecar
from .generators import arc_patch, arc_turn_deg, planar_patch, stairs
from .patch import Sectors, TerrainPatch
from .presets import PRESETS, preset
from .preview import preview_png

__all__ = [
    "TABLE4", "TABLE4_BY_ALGORITHM", "Course", "assign_render_labels", "canonical_json",
    "generate_cached", "load_sidecar", "arc_patch", "arc_turn_deg", "planar_patch",
    "stairs", "Sectors", "TerrainPatch", "PRESETS", "preset", "preview_png",
]
