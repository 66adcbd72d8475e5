"""Difficulty ladders: for every feature type, courses of rising difficulty (issue 14 §1).

As legged_gym's terrain curriculum has rows of difficulty, each *ladder* is
one feature type whose size rises level by level; each *level* is a course
the generators of report §4 make (:mod:`.generators`), laid out like the
presets (:mod:`.presets`: flat start zone, feature from x = 1 m, 1 m wide) and
labelled with its report Table 4 group (SPEC §2 ground truth).

Names: ``LADDER@LEVEL`` is one course, e.g. ``stairs_up@0.08`` (8 cm steps)
or ``incline@20`` (a 20° ramp); it works wherever a preset name does
(``terrain: {preset: stairs_up@0.08}`` in a scenario, ``modrob terrain
stairs_up@0.08``). The level is in the ladder's unit (metres, or degrees for
``incline``); any value of a class may be asked for, the listed levels are the
ladder. A value inside a margin between classes (SPEC §2: tilt in (1°, 5°)
or above 30°; heights in (0, 1 cm) or (3 cm, 5 cm)) is not a level: the
generator's ``ValueError`` says which margin.

===============  ==========================================================  =========================
ladder           course of level L                                           levels (groups)
===============  ==========================================================  =========================
``stairs_up``    4 steps of height L, depth 0.2 m, onto a 1 m landing;       1, 2, 3 cm (1,2);
                 the route ends on the landing (as ``stairs_up_large``)      5, 6, 8, 10, 12 cm (1,3)
``stairs_down``  1 m top landing, then 3 steps of height L down              2 cm (1,2); 6, 10 cm (1,3)
``incline``      ramp of tilt L over a 1 m run, up to a 1.5 m plateau        5, 10, 15, 20, 25, 30° (1,1)
``rough``        2 m plane with height variation of peak L (eq. 14)          1, 2, 3 cm (1,2);
                                                                             5, 6, 8 cm (1,3)
``arc_hump``     arc hump of rise L = a − Cut: b = 0.5 m, a = L / 0.3,       2, 3 cm (2,2);
                 Cut = 0.7 a (so the hump is 0.71 m long whatever L; the     5, 6, 8, 12 cm (2,3)
                 tangent turns by 15.5° at 2 cm, 78° at 12 cm)
===============  ==========================================================  =========================

Instances (the ``seed``): seed 0 is the nominal course of the table above.
Every other seed is another *instance* of the same level, as a held-out test
needs: the level's size and group stay, what a robot could not have learnt
by heart varies (:func:`instance_variation`): where the feature starts (± 15 cm,
so the robot meets it at another phase of its gait), the tread depth of stairs
(0.17–0.23 m) and the top landing of ``stairs_down`` (0.85–1.15 m), the arc's
half-length b (0.45–0.55 m), the friction μ (0.7–0.9), and the height
variation of ``rough`` (eq. 14's sectors, drawn from the seed as the presets do).

At seed 0, level 0.06 of ``stairs_up``, ``stairs_down`` and ``arc_hump`` is exactly
the preset ``stairs_up_large``, ``stairs_down`` and ``arc_hump_large``; 0.02 of
``stairs_up``, ``stairs_down`` and ``rough`` is ``stairs_up_small``,
``stairs_down_small`` and ``rough_small``; ``incline@10`` is ``incline_10``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from .classes import group_of, height_from_size, slope_from_tilt
from .course import Course
from .generators import arc_patch, stairs
from .layout import START, WIDTH, ending_on_top, plane, ramp_plateau

__all__ = ["LADDERS", "NOMINAL", "Ladder", "LadderLevel", "Variation", "instance_variation",
           "is_ladder_name", "ladder_course",
           "ladder_levels", "level_name", "parse_level_name"]


class Variation(NamedTuple):
    """What varies between instances of one ladder level (see the module docstring)."""

    shift: float   # feature start moved along x [m]
    tread: float   # stairs' tread depth D [m]
    landing: float  # stairs_down's top landing [m]
    arc_b: float   # arc hump's half-length b [m]
    mu: float      # friction coefficient of the course


#: The nominal instance (seed 0): the table's courses, equal to the presets.
NOMINAL = Variation(0.0, 0.2, 1.0, 0.5, 0.8)


def instance_variation(seed: int) -> Variation:
    """The instance ``seed`` of a level: :data:`NOMINAL` at 0, else uniform draws.

    Ranges: shift ±0.15 m, tread 0.17–0.23 m, landing 0.85–1.15 m, b 0.45–0.55 m,
    μ 0.7–0.9; one stream per seed (``numpy.random.default_rng((seed, 14))``),
    independent of the height-variation stream of eq. 14.
    """
    if int(seed) == 0:
        return NOMINAL
    u = np.random.default_rng((int(seed), 14)).uniform(-1.0, 1.0, 5).tolist()
    return Variation(shift=0.15 * u[0], tread=0.2 + 0.03 * u[1], landing=1.0 + 0.15 * u[2],
                     arc_b=0.5 + 0.05 * u[3], mu=0.8 + 0.1 * u[4])


def _placed(course: Course, v: Variation) -> Course:
    """``course`` with instance ``v``'s friction μ (the builders apply the rest of ``v``)."""
    return dataclasses.replace(course, mu=v.mu)


def _stairs_up(h: float, seed: int) -> Course:
    v = instance_variation(seed)
    return _placed(ending_on_top([stairs(1, WIDTH, 4, h, v.tread, landing_depth=1.0)],
                                 start=START + v.shift), v)


def _stairs_down(h: float, seed: int) -> Course:
    v = instance_variation(seed)
    return _placed(Course.along_x([stairs(-1, WIDTH, 3, h, v.tread, landing_depth=v.landing)],
                                  start=0.0), v)


def _incline(tilt_deg: float, seed: int) -> Course:
    v = instance_variation(seed)
    return _placed(ramp_plateau(tilt_deg, 1.0, 1.5, start=START + v.shift), v)


def _rough(peak: float, seed: int) -> Course:
    v = instance_variation(seed)
    return _placed(Course.along_x([plane(2.0, height_amplitude=peak, seed=seed)],
                                  start=START + v.shift), v)


#: Arc hump shape of the ladder: half-length b [m] (nominal) and Cut / a.
ARC_B = NOMINAL.arc_b
ARC_CUT_RATIO = 0.7


def _arc_hump(rise: float, seed: int) -> Course:
    v = instance_variation(seed)
    # Rounded so that a level equal to a preset's rise gives that preset's numbers.
    a = round(rise / (1.0 - ARC_CUT_RATIO), 12)
    return _placed(Course.along_x([arc_patch(a, v.arc_b, WIDTH, round(ARC_CUT_RATIO * a, 12))],
                                  start=START + v.shift), v)


def _height_group(slope: str, what: str) -> Callable[[float], tuple[int, int]]:
    def group(level: float) -> tuple[int, int]:
        return group_of(slope, height_from_size(level, what))
    return group


def _incline_group(tilt_deg: float) -> tuple[int, int]:
    # A plane without height variation: flat (SPEC §2 table).
    return group_of(slope_from_tilt(tilt_deg), "flat")


@dataclass(frozen=True)
class Ladder:
    """One feature type's ladder: its levels, their unit, the course builder and group rule.

    ``group(level)`` is the SPEC §2 ground-truth rule of the feature's size
    (raising ``ValueError`` in a margin); the generators apply the same rule
    when they build the course, which the tests compare.
    """

    name: str
    levels: tuple[float, ...]
    unit: str
    description: str
    build: Callable[[float, int], Course]
    group: Callable[[float], tuple[int, int]]

    def format_level(self, level: float) -> str:
        """The level as it appears in a name: ``0.08`` [m] or ``20`` [deg]."""
        return f"{level:g}"


LADDERS: dict[str, Ladder] = {lad.name: lad for lad in (
    Ladder("stairs_up", (0.01, 0.02, 0.03, 0.05, 0.06, 0.08, 0.10, 0.12), "m",
           "4 steps of this height up onto a 1 m landing", _stairs_up,
           _height_group("inclined", "step_height")),
    Ladder("stairs_down", (0.02, 0.06, 0.10), "m",
           "1 m top landing, 3 steps of this height down", _stairs_down,
           _height_group("inclined", "step_height")),
    Ladder("incline", (5.0, 10.0, 15.0, 20.0, 25.0, 30.0), "deg",
           "ramp of this tilt (1 m run) up to a 1.5 m plateau", _incline, _incline_group),
    Ladder("rough", (0.01, 0.02, 0.03, 0.05, 0.06, 0.08), "m",
           "2 m plane with height variation of this peak", _rough,
           _height_group("horizontal", "height_amplitude")),
    Ladder("arc_hump", (0.02, 0.03, 0.05, 0.06, 0.08, 0.12), "m",
           "arc hump of this rise, 0.71 m long", _arc_hump,
           _height_group("variable", "rise a - cut")),
)}


class LadderLevel(NamedTuple):
    """One level of a ladder: its size, the course name (a preset name) and its group."""

    level: float
    preset: str
    group: tuple[int, int]


def level_name(ladder: str, level: float) -> str:
    """The course name ``LADDER@LEVEL`` of a level (e.g. ``stairs_up@0.08``)."""
    return f"{_ladder(ladder).name}@{_ladder(ladder).format_level(float(level))}"


def _ladder(name: str) -> Ladder:
    if name not in LADDERS:
        raise ValueError(f"ladder {name!r}: must be one of {list(LADDERS)}")
    return LADDERS[name]


def is_ladder_name(name: object) -> bool:
    """Whether ``name`` reads ``LADDER@LEVEL`` (not whether the level is valid)."""
    return isinstance(name, str) and "@" in name


def parse_level_name(name: str) -> tuple[Ladder, float]:
    """``"stairs_up@0.08"`` → (the ``stairs_up`` ladder, 0.08), the level checked.

    Raises ``ValueError`` naming the ladder or the level: an unknown ladder,
    a level that is not a finite positive number, or one inside a margin
    between classes (SPEC §2).
    """
    ladder_name, sep, level_text = str(name).partition("@")
    if not sep:
        raise ValueError(f"course {name!r}: a ladder level reads LADDER@LEVEL, e.g. "
                         "stairs_up@0.08")
    ladder = _ladder(ladder_name)
    try:
        level = float(level_text)
    except ValueError:
        level = math.nan
    if not (math.isfinite(level) and level > 0):
        raise ValueError(f"course {name!r}: level {level_text!r} must be a positive number "
                         f"[{ladder.unit}]; the ladder's levels are "
                         f"{[ladder.format_level(v) for v in ladder.levels]}")
    try:
        ladder.group(level)
    except ValueError as e:
        reason = str(e).split("; pass allow_ambiguous", 1)[0]
        raise ValueError(f"course {name!r} is not a level of ladder {ladder.name!r}: "
                         f"{reason}") from None
    return ladder, level


def ladder_course(name: str, seed: int = 0) -> Course:
    """The course of ladder level ``name`` (``LADDER@LEVEL``); ``seed`` drives height variation."""
    ladder, level = parse_level_name(name)
    return ladder.build(level, int(seed))


def ladder_levels(name: str) -> list[LadderLevel]:
    """Every level of ladder ``name``, easiest first: ``[(level, preset name, group)]``.

    The preset name goes where a preset does (``scenario.terrain.preset``,
    :func:`~modrob_drake.terrain.presets.preset`); the group (U, V) is report
    Table 4's, by the SPEC §2 rule of the level's size.
    """
    ladder = _ladder(name)
    return [LadderLevel(v, level_name(name, v), ladder.group(v)) for v in ladder.levels]
