"""Named courses sized for a ~0.6 m modular robot of 0.1 m modules.

The robot walks along +x from x = 0. Every preset has a flat start zone on the
ground for x ∈ [0, 1) m (the ``stairs_down`` presets start on their top
landing instead, x ∈ [0, 1) at z = n·h) and the feature from x = 1 m; features
are 1 m wide (y ∈ [−0.5, 0.5]). Courses that climb (inclines, stairs up) end
their route on the plateau or landing, :data:`TOP_MARGIN` before its edge:
stepping off the far edge would be a drop of the whole rise (8–24 cm), a
feature of another group than the one the preset stands for. Ground-truth
groups (report Table 4) of each preset's feature patches:

==================  ===========================================  ==========
preset              feature                                      group(s)
==================  ===========================================  ==========
flat                horizontal plane on the ground, 2 m          (1,1)
incline_10          10 deg ramp (1 m run) up to a 1.5 m plateau  (1,1) (1,1)
incline_20          20 deg ramp (0.8 m run) up to a plateau      (1,1) (1,1)
rough_small         2 m plane, height variation H = 2 cm         (1,2)
rough_large         2 m plane, H = 6 cm                          (1,3)
arc_hump_small      arc a=0.1, b=0.4, Cut=0.08: rise 2 cm        (2,2)
arc_hump_large      arc a=0.2, b=0.5, Cut=0.14: rise 6 cm        (2,3)
stairs_up_small     4 steps h = 2 cm, D = 0.2 m, 1 m landing     (1,2)
stairs_up_large     4 steps h = 6 cm, D = 0.2 m, 1 m landing     (1,3)
stairs_down_small   1 m top landing, 3 steps h = 2 cm down       (1,2)
stairs_down         1 m top landing, 3 steps h = 6 cm down       (1,3)
mixed               rough 2 cm, arc 2 cm, 3 steps up, 3 down     (1,2) (2,2) (1,2) (1,2)
mixed_large         1 m top landing, 3 steps h = 6 cm down, then (1,3) (1,2) (2,2)
                    mixed's rough, arc, 3 steps up and 3 down    (1,2) (1,2)
==================  ===========================================  ==========

``mixed`` has small features only; ``mixed_large`` starts with a significant
one (the stairs of ``stairs_down``), so a course crosses two height classes:
on it, the surface-adaptive robot of ``systems/mixed_course_adaptive.yaml``
meets a group for which the study chooses another gait than for the rest.
"""

from __future__ import annotations

import numpy as np

from .course import Course
from .generators import arc_patch, stairs
from .ladders import is_ladder_name, ladder_course, level_name, parse_level_name
# WIDTH, START, ROUGH_SECTORS, TOP_MARGIN: the layout, re-exported (.layout holds it).
from .layout import (ROUGH_SECTORS, START, TOP_MARGIN, WIDTH, ending_on_top,  # noqa: F401
                     plane, ramp_plateau)

PRESETS = ("flat", "incline_10", "incline_20", "rough_small", "rough_large",
           "arc_hump_small", "arc_hump_large", "stairs_up_small", "stairs_up_large",
           "stairs_down_small", "stairs_down", "mixed", "mixed_large")


def check_name(name: str) -> str:
    """``name`` in canonical form if it is a preset or a ladder level (``stairs_up@0.08``;
    ``stairs_up@0.080`` reads ``stairs_up@0.08``), else ``ValueError``."""
    if is_ladder_name(name):
        ladder, level = parse_level_name(name)
        return level_name(ladder.name, level)
    if name not in PRESETS:
        raise ValueError(f"name = {name!r}: must be one of {PRESETS} or a ladder level "
                         "LADDER@LEVEL (`modrob terrain --list`)")
    return name


def preset(name: str, seed: int = 0) -> Course:
    """The course ``name``: one of :data:`PRESETS` or a ladder level ``LADDER@LEVEL``
    (:mod:`.ladders`); ``seed`` drives height variation."""
    check_name(name)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r}: must be an int >= 0")
    if "@" in name:
        return ladder_course(name, seed)
    if name == "flat":
        return Course.along_x([plane(2.0)], start=START)
    if name == "incline_10":
        return ramp_plateau(10.0, 1.0, 1.5)
    if name == "incline_20":
        return ramp_plateau(20.0, 0.8, 1.5)
    if name == "rough_small":
        return Course.along_x([plane(2.0, height_amplitude=0.02, seed=seed)], start=START)
    if name == "rough_large":
        return Course.along_x([plane(2.0, height_amplitude=0.06, seed=seed)], start=START)
    if name == "arc_hump_small":
        return Course.along_x([arc_patch(0.1, 0.4, WIDTH, 0.08)], start=START)
    if name == "arc_hump_large":
        return Course.along_x([arc_patch(0.2, 0.5, WIDTH, 0.14)], start=START)
    if name == "stairs_up_small":
        return ending_on_top([stairs(1, WIDTH, 4, 0.02, 0.2, landing_depth=1.0)])
    if name == "stairs_up_large":
        return ending_on_top([stairs(1, WIDTH, 4, 0.06, 0.2, landing_depth=1.0)])
    if name == "stairs_down_small":
        return Course.along_x([stairs(-1, WIDTH, 3, 0.02, 0.2, landing_depth=1.0)],
                              start=0.0)
    if name == "stairs_down":
        return Course.along_x([stairs(-1, WIDTH, 3, 0.06, 0.2, landing_depth=1.0)],
                              start=0.0)
    if name == "mixed_large":
        # From a top landing down the 6 cm stairs, then mixed's small features.
        return Course.along_x(
            [stairs(-1, WIDTH, 3, 0.06, 0.2, landing_depth=1.0),
             plane(1.0, height_amplitude=0.02, seed=seed), arc_patch(0.1, 0.4, WIDTH, 0.08),
             stairs(1, WIDTH, 3, 0.02, 0.2, landing_depth=0.4),
             stairs(-1, WIDTH, 3, 0.02, 0.2, landing_depth=0.0)],
            start=0.0, gap=[0.3, 0.3, 0.3, 0.0])
    # mixed: rough, gap, arc, gap, stairs up onto a landing, straight down again.
    return Course.along_x(
        [plane(1.0, height_amplitude=0.02, seed=seed), arc_patch(0.1, 0.4, WIDTH, 0.08),
         stairs(1, WIDTH, 3, 0.02, 0.2, landing_depth=0.4),
         stairs(-1, WIDTH, 3, 0.02, 0.2, landing_depth=0.0)],
        start=START, gap=[0.3, 0.3, 0.0])
