"""The identical module every formation is made of (report §1, §3).

A module is a box of edge ``size`` split across its middle into two rigid
halves, *A* (the connector side, ``x ∈ [-size/2, 0]`` in the module frame) and
*B* (``x ∈ [0, size/2]``), joined by the module's own revolute joint at the
module origin — the YaMoR / M-TRAN style of module that the report's chain
formations are built from. Modules connect rigidly face to face, so a chain of
``n`` modules has ``n`` joints. With ``joints=2`` a module carries two
orthogonal joints through a light cross-piece at its centre (the second axis is
the first axis turned 90° about the module's ``x`` axis).

The default numbers describe a small hobby-servo module: a 0.10 m cube of
0.30 kg (two 0.15 kg halves), ±90° joint range, 3.0 N·m effort limit (a
metal-gear servo of the Dynamixel XM430 class; with 1.5 N·m the middle joints
of a 6-module caterpillar saturate lifting their neighbours), joint PD gains 4 N·m/rad and 0.04 N·m·s/rad
applied by the plant's actuator (Drake SAP's implicit PD), Coulomb friction
μ = 0.8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .._checks import nonnegative, positive


def _check_positive(name: str, value: float) -> None:
    if isinstance(value, str):
        raise ValueError(f"ModuleSpec.{name} must be a real number, got {value!r}")
    positive(f"ModuleSpec.{name}", value)


def _check_non_negative(name: str, value: float) -> None:
    if isinstance(value, str):
        raise ValueError(f"ModuleSpec.{name} must be a real number, got {value!r}")
    nonnegative(f"ModuleSpec.{name}", value)


def _check_rgba(name: str, value: tuple) -> None:
    if len(value) != 4 or not all(0.0 <= float(c) <= 1.0 for c in value):
        raise ValueError(f"ModuleSpec.{name} must be 4 numbers in [0, 1] (RGBA); got {value!r}")


@dataclass(frozen=True)
class ModuleSpec:
    """Physical parameters of one module (shared by every module of a formation).

    Attributes:
        size: edge length of the cubic module [m]; each half is size/2 long.
        mass: mass of the whole module [kg], split equally between the halves.
        joints: 1 (one revolute joint) or 2 (two orthogonal revolute joints).
        joint_limit: symmetric joint range ±joint_limit [rad] (default ±90°).
        effort_limit: actuator torque limit [N·m].
        kp, kd: PD gains of the joint actuator [N·m/rad], [N·m·s/rad]; Drake
            applies them implicitly inside SAP (they need
            ``discrete_contact_approximation="sap"``).
        joint_damping: viscous damping in the joint itself [N·m·s/rad].
        mu_static, mu_dynamic: Coulomb friction coefficients of the surface.
        contact_sphere_radius: radius of the spheres at the box corners used
            for point contact [m] (boxes on a plane under point contact have a
            single, jumping contact point; corner spheres give stable support).
        hydroelastic_modulus: modulus of the compliant-hydroelastic box used
            against rigid-hydroelastic terrain meshes [Pa].
        hunt_crossley_dissipation: contact dissipation [s/m].
        rgba_a, rgba_b: colours of the two halves.
    """

    size: float = 0.1
    mass: float = 0.3
    joints: int = 1
    joint_limit: float = math.pi / 2
    effort_limit: float = 3.0
    kp: float = 4.0
    kd: float = 0.04
    joint_damping: float = 0.005
    mu_static: float = 0.8
    mu_dynamic: float = 0.8
    contact_sphere_radius: float = 0.005
    hydroelastic_modulus: float = 5.0e6
    hunt_crossley_dissipation: float = 5.0
    rgba_a: tuple = field(default=(0.20, 0.36, 0.62, 1.0))
    rgba_b: tuple = field(default=(0.95, 0.55, 0.15, 1.0))

    def __post_init__(self) -> None:
        for name in ("size", "mass", "joint_limit", "effort_limit",
                     "contact_sphere_radius", "hydroelastic_modulus"):
            _check_positive(name, getattr(self, name))
        for name in ("kp", "kd", "joint_damping", "mu_static", "mu_dynamic",
                     "hunt_crossley_dissipation"):
            _check_non_negative(name, getattr(self, name))
        if self.joints not in (1, 2):
            raise ValueError(f"ModuleSpec.joints must be 1 or 2; got {self.joints!r}")
        if self.joint_limit > math.pi:
            raise ValueError(
                f"ModuleSpec.joint_limit must be in (0, pi] rad; got {self.joint_limit!r}")
        if self.contact_sphere_radius >= self.size / 4:
            raise ValueError(
                "ModuleSpec.contact_sphere_radius must be smaller than size/4 "
                f"({self.size / 4:g} m); got {self.contact_sphere_radius!r}")
        if self.mu_dynamic > self.mu_static:
            raise ValueError(
                f"ModuleSpec.mu_dynamic ({self.mu_dynamic}) must not exceed "
                f"mu_static ({self.mu_static})")
        _check_rgba("rgba_a", self.rgba_a)
        _check_rgba("rgba_b", self.rgba_b)

    @property
    def half_mass(self) -> float:
        """Mass of one half [kg]."""
        return self.mass / 2.0

    @property
    def half_extents(self) -> tuple[float, float, float]:
        """Box size (x, y, z) of one half [m]."""
        return (self.size / 2.0, self.size, self.size)

    def half_inertia(self) -> tuple[float, float, float]:
        """Principal moments (Ixx, Iyy, Izz) of one half about its centroid [kg·m²]."""
        a, b, c = self.half_extents
        m = self.half_mass
        return (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0,
                m * (a * a + b * b) / 12.0)
