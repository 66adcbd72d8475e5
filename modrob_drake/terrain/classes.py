"""Ground-truth classes of generated surfaces (SPEC §2 table) and report Table 4.

The generator *parameters* decide the class, never a classifier's rules
(SPEC §2, "Ground truth of generated surfaces"). Thresholds, in SI units:

========================  =====================  ===========================
feature                   class                  parameter range
========================  =====================  ===========================
plane tilt                horizontal             tilt <= 1 deg
plane tilt                inclined               5 deg <= tilt <= 30 deg
stairs                    slope: inclined        always
arc                       slope: variable        tangent-angle change >= 10 deg
step height h, arc rise   small                  0.01 m <= h <= 0.03 m
(a - Cut), height-        significant            h >= 0.05 m
variation amplitude H     flat                   H == 0 (height variation only)
========================  =====================  ===========================

Everything between the classes (tilt in (1, 5) deg or above 30 deg, heights in
(0, 0.01) or (0.03, 0.05) m, arcs turning by less than 10 deg) is *ambiguous*:
a ``ValueError`` unless ``allow_ambiguous=True``, in which case the class is
``None`` (SPEC §2: "the dataset keeps a margin between classes").  For a
surface with several features the larger height class wins.

Groups are (U, V) as in report Table 4: U = 1 constant slope (horizontal or
inclined), U = 2 variable slope; V = 1 flat, 2 small, 3 significant.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

SLOPE_TYPES = ("horizontal", "inclined", "variable")
HEIGHT_TYPES = ("flat", "small", "significant")
SURFACE_TYPES = ("horizontal", "inclined", "arc", "stairs")

#: Tilt limits in degrees (SPEC §2 table).
HORIZONTAL_MAX_DEG = 1.0
INCLINED_MIN_DEG = 5.0
INCLINED_MAX_DEG = 30.0
#: Minimum change of the tangent angle over an arc patch, degrees (SPEC §2).
ARC_MIN_TURN_DEG = 10.0
#: Height limits in metres (SPEC §2 table).
SMALL_MIN_M = 0.01
SMALL_MAX_M = 0.03
SIGNIFICANT_MIN_M = 0.05

#: Report Table 4: the groups (U, V) each algorithm/surface type can produce.
TABLE4: dict[str, tuple[tuple[int, int], ...]] = {
    "horizontal": ((1, 1), (1, 2), (1, 3)),
    "inclined": ((1, 1), (1, 2), (1, 3)),
    "arc": ((2, 2), (2, 3)),
    "stairs": ((1, 2), (1, 3)),
}
#: Table 4 per algorithm number (1 planes, 2 arc, 3 stairs).
TABLE4_BY_ALGORITHM: dict[int, tuple[tuple[int, int], ...]] = {
    1: ((1, 1), (1, 2), (1, 3)),
    2: ((2, 2), (2, 3)),
    3: ((1, 2), (1, 3)),
}
_ALGORITHM_NAME = {1: "algorithm 1 (planar polygon)", 2: "algorithm 2 (arc)",
                   3: "algorithm 3 (stairs)"}

_U = {"horizontal": 1, "inclined": 1, "variable": 2}
_V = {"flat": 1, "small": 2, "significant": 3}


def _ambiguous(what: str, value: float, unit: str, allow_ambiguous: bool) -> None:
    if not allow_ambiguous:
        raise ValueError(
            f"ambiguous class: {what} = {value:.6g} {unit} lies in a margin between "
            "classes (SPEC §2: tilt <= 1 deg horizontal, 5-30 deg inclined; heights "
            "0.01-0.03 m small, >= 0.05 m significant); pass allow_ambiguous=True "
            "to get class None")


def slope_from_tilt(tilt_deg: float, *, allow_ambiguous: bool = False) -> str | None:
    """Slope type of a plane tilted by ``tilt_deg`` to the horizontal (SPEC §2).

    <= 1 deg horizontal, 5-30 deg inclined, otherwise ambiguous (``None`` with
    ``allow_ambiguous``, else ``ValueError``).
    """
    if not math.isfinite(tilt_deg) or tilt_deg < 0:
        raise ValueError(f"tilt_deg = {tilt_deg!r}: must be a finite angle >= 0")
    if tilt_deg <= HORIZONTAL_MAX_DEG + 1e-9:
        return "horizontal"
    if INCLINED_MIN_DEG - 1e-9 <= tilt_deg <= INCLINED_MAX_DEG + 1e-9:
        return "inclined"
    _ambiguous("plane tilt", tilt_deg, "deg", allow_ambiguous)
    return None


def height_from_size(h: float, what: str, *, allow_ambiguous: bool = False) -> str | None:
    """Height type of a height difference ``h`` metres (SPEC §2 table).

    0 flat (only meaningful for height variation), 0.01-0.03 small, >= 0.05
    significant; (0, 0.01) and (0.03, 0.05) are ambiguous.
    """
    if not math.isfinite(h) or h < 0:
        raise ValueError(f"{what} = {h!r}: must be a finite height >= 0 m")
    if h == 0.0:
        return "flat"
    if SMALL_MIN_M - 1e-12 <= h <= SMALL_MAX_M + 1e-12:
        return "small"
    if h >= SIGNIFICANT_MIN_M - 1e-12:
        return "significant"
    _ambiguous(what, h, "m", allow_ambiguous)
    return None


def combine_heights(classes: Iterable[str | None]) -> str | None:
    """Larger height class wins (SPEC §2); ``None`` if any part is ambiguous."""
    classes = list(classes)
    if any(c is None for c in classes):
        return None
    return max(classes, key=lambda c: _V[c]) if classes else "flat"


def group_of(slope_type: str | None, height_type: str | None) -> tuple[int, int] | None:
    """Classification group (U, V) of report Table 4, ``None`` if ambiguous."""
    if slope_type is None or height_type is None:
        return None
    return (_U[slope_type], _V[height_type])


def check_group(algorithm: int, surface_type: str, derived: tuple[int, int] | None,
                requested: Sequence[int] | None) -> None:
    """Enforce report Table 4 and the requested target group.

    Raises ``ValueError`` naming the groups ``algorithm`` can produce when the
    requested or the parameter-derived group lies outside Table 4, or when the
    parameters give a group other than the requested one.
    """
    allowed = TABLE4_BY_ALGORITHM[algorithm]
    name = _ALGORITHM_NAME[algorithm]
    allowed_txt = ", ".join(f"({u},{v})" for u, v in allowed)
    if requested is not None:
        try:
            req = (int(requested[0]), int(requested[1]))
            if len(requested) != 2 or req != tuple(requested):
                raise TypeError
        except (TypeError, IndexError, ValueError):
            raise ValueError(f"group = {requested!r}: must be a pair of ints (U, V)") from None
        if req not in allowed:
            raise ValueError(
                f"group = {req}: outside report Table 4 — {name} can produce only "
                f"groups {allowed_txt}")
    if derived is not None and derived not in TABLE4[surface_type]:
        raise ValueError(
            f"parameters give group {derived}, outside report Table 4 — {name} "
            f"({surface_type}) can produce only groups {allowed_txt}")
    if requested is not None:
        if derived is None:
            raise ValueError(
                f"group = {tuple(requested)} requested but the parameters give an "
                "ambiguous class (see SPEC §2 margins)")
        if tuple(requested) != derived:
            raise ValueError(
                f"group = {tuple(requested)} requested but the parameters give group "
                f"{derived}")
