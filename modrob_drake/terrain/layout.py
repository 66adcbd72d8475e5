"""Layout shared by the presets (:mod:`.presets`) and the ladders (:mod:`.ladders`).

The robot walks along +x from x = 0; features start at :data:`START` and are
:data:`WIDTH` wide; a climbing course's route ends :data:`TOP_MARGIN` before
the top's far edge (see :mod:`.presets`).
"""

from __future__ import annotations

import dataclasses
import math

from .course import Course
from .generators import planar_patch
from .patch import Sectors

__all__ = ["WIDTH", "START", "ROUGH_SECTORS", "TOP_MARGIN", "plane", "ending_on_top",
           "ramp_plateau"]

#: Feature width across the route (m) and where features start (m).
WIDTH = 1.0
START = 1.0
#: Sector density of the rough presets: dense enough that bumps cover the
#: patch (about half the sectors are pits that flatten onto the ground).
ROUGH_SECTORS = Sectors(per_m2=(30.0, 40.0))


def plane(length: float, *, z: float = 0.0, tilt_deg: float = 0.0,
          height_amplitude: float = 0.0, seed: int = 0):
    """A WIDTH-wide rectangle rising along +x by ``tilt_deg`` (run ``length``)."""
    t = math.radians(tilt_deg)
    normal = (-math.sin(t), 0.0, math.cos(t))
    slope_len = length / math.cos(t)
    # P1 -> P2 along -y puts the surface frame's y up the slope along +x.
    return planar_patch(normal, (0.0, WIDTH / 2, z), (0.0, -WIDTH / 2, z),
                        [(WIDTH, slope_len), (0.0, slope_len)],
                        height_amplitude=height_amplitude, sectors=ROUGH_SECTORS, seed=seed)


#: Where a climbing course's route ends: this far before the top's far edge [m]
#: (the front of a 0.6 m formation whose centre of mass is there is still on top).
TOP_MARGIN = 0.4


def ending_on_top(patches, *, start: float = START, **kwargs) -> Course:
    """``patches`` along x from ``start``, the route ending TOP_MARGIN before the last one's end.

    Other keywords (``gap``, ``mu``) go to :meth:`Course.along_x`."""
    course = Course.along_x(patches, start=start, **kwargs)
    end = float(course.patches[-1].bounds[1, 0])
    return dataclasses.replace(course, route_x=(0.0, end - TOP_MARGIN))


def ramp_plateau(tilt_deg: float, run: float, plateau: float, *, start: float = START) -> Course:
    """A ``tilt_deg`` ramp over ``run`` metres up to a ``plateau`` metres long, ending on top."""
    rise = run * math.tan(math.radians(tilt_deg))
    return ending_on_top([plane(run, tilt_deg=tilt_deg), plane(plateau, z=rise)], start=start)
