"""Formations: trees of identical modules, and their SDFormat models.

A :class:`Formation` is a tree of :class:`ModuleNode` s. Module 0 is the root;
every other module hangs off a *connector face* of its parent, its own ``x``
axis along the face's outward normal and its ``z`` axis along the parent's
``z`` axis. The presets are the formations the report studies:

* ``snake-<n>``: floating chain, joint axes alternate yaw / pitch (report §1:
  snake gaits — sidewinding, rolling, caterpillar);
* ``caterpillar-<n>``: floating chain, all joints pitch (vertical travelling
  wave);
* ``manipulator-<n>``: chain welded to the world at its first module, first
  axis yaw, then pitch (report §3's "manipulator" with 1–3 moving modules);
* ``quadruped``: a core module (yaw spine joint) with four legs of two modules
  each (hip yaw, knee pitch).

Rigidly connected halves are merged into one Drake body when the model is
written (a chain of ``n`` modules has ``n + 1`` bodies and ``n`` joints), which
keeps the multibody tree as small as the mechanism allows. Body ``m0_a`` is the
root module's connector half; body ``m<i>_b`` is module ``i``'s far half
together with the connector halves of the modules attached to it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable
from xml.sax.saxutils import escape

import numpy as np

from .._io import atomic_write_text
from .module import ModuleSpec

#: Connector faces of a module: (half, face centre in the module frame as a
#: multiple of the module size, outward unit normal).
FACES: dict[str, tuple[str, tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ("b", (0.5, 0.0, 0.0), (1.0, 0.0, 0.0)),
    "left_a": ("a", (-0.25, 0.5, 0.0), (0.0, 1.0, 0.0)),
    "right_a": ("a", (-0.25, -0.5, 0.0), (0.0, -1.0, 0.0)),
    "left_b": ("b", (0.25, 0.5, 0.0), (0.0, 1.0, 0.0)),
    "right_b": ("b", (0.25, -0.5, 0.0), (0.0, -1.0, 0.0)),
}

#: Joint axes by name, in the module frame.
AXES: dict[str, tuple[float, float, float]] = {
    "roll": (1.0, 0.0, 0.0),
    "pitch": (0.0, 1.0, 0.0),
    "yaw": (0.0, 0.0, 1.0),
}

PRESET_KINDS = ("snake", "caterpillar", "manipulator")
_NAME_RE = re.compile(r"^(?P<kind>[a-z]+)-(?P<n>-?\d+)$")


@dataclass(frozen=True)
class ModuleNode:
    """One module of a formation tree.

    Attributes:
        parent: index of the parent module, ``None`` for the root (module 0).
        face: connector face of the parent this module is attached to (a key
            of :data:`FACES`); ignored for the root.
        axis: joint axis in the module frame, ``"roll"``, ``"pitch"`` or
            ``"yaw"`` (for two-joint modules: the first axis).
    """

    parent: int | None
    face: str = "front"
    axis: str = "pitch"


def _rot_from_x_and_z(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    x = x / np.linalg.norm(x)
    z = z - x * float(x @ z)
    z = z / np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


def _inv(X: np.ndarray) -> np.ndarray:
    R, p = X[:3, :3], X[:3, 3]
    return _pose(R.T, -R.T @ p)


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """SDFormat roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything into yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _fmt(*values: float) -> str:
    return " ".join(f"{0.0 if abs(v) < 1e-15 else v:.9g}" for v in values)


def _pose_xml(X: np.ndarray) -> str:
    return f"<pose>{_fmt(*X[:3, 3], *_rpy(X[:3, :3]))}</pose>"


@dataclass(frozen=True)
class Formation:
    """A formation: a named tree of identical modules (report §1, §3).

    Attributes:
        name: formation name; presets use ``<kind>-<n>`` or ``quadruped``.
        nodes: the modules; ``nodes[0]`` is the root, every parent index
            precedes its children.
        module: the module every node is made of.
        fixed_base: weld the root module's connector half to the world (the
            manipulator); otherwise the formation floats.
    """

    name: str
    nodes: tuple[ModuleNode, ...]
    module: ModuleSpec = field(default_factory=ModuleSpec)
    fixed_base: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", self.name):
            raise ValueError(
                f"Formation.name must be letters, digits, '_', '.', '-'; got {self.name!r}")
        nodes = tuple(self.nodes)
        object.__setattr__(self, "nodes", nodes)
        if len(nodes) < 1:
            raise ValueError("Formation.nodes must hold at least one module; got 0")
        if nodes[0].parent is not None:
            raise ValueError("Formation.nodes[0] must be the root (parent=None); "
                             f"got parent={nodes[0].parent!r}")
        used_faces: set[tuple[int, str]] = set()
        for i, node in enumerate(nodes):
            if node.axis not in AXES:
                raise ValueError(f"Formation.nodes[{i}].axis must be one of {sorted(AXES)}; "
                                 f"got {node.axis!r}")
            if i == 0:
                continue
            if node.parent is None or not (0 <= node.parent < i):
                raise ValueError(
                    f"Formation.nodes[{i}].parent must be the index of an earlier module "
                    f"(0..{i - 1}); got {node.parent!r}")
            if node.face not in FACES:
                raise ValueError(f"Formation.nodes[{i}].face must be one of {sorted(FACES)}; "
                                 f"got {node.face!r}")
            if (node.parent, node.face) in used_faces:
                raise ValueError(f"Formation.nodes[{i}]: face {node.face!r} of module "
                                 f"{node.parent} is already taken")
            used_faces.add((node.parent, node.face))
        if not isinstance(self.module, ModuleSpec):
            raise ValueError(f"Formation.module must be a ModuleSpec; got {type(self.module)}")

    # ------------------------------------------------------------------ structure
    @property
    def num_modules(self) -> int:
        """Number of modules."""
        return len(self.nodes)

    @property
    def num_joints(self) -> int:
        """Number of actuated joints (``num_modules`` × joints per module)."""
        return len(self.nodes) * self.module.joints

    @property
    def joint_names(self) -> list[str]:
        """Joint names in actuator order (module order; ``m<i>_joint``, ``m<i>_joint2``)."""
        names = []
        for i in range(self.num_modules):
            names.append(f"m{i}_joint")
            if self.module.joints == 2:
                names.append(f"m{i}_joint2")
        return names

    @property
    def joint_axes(self) -> list[str]:
        """Axis name of every joint, in actuator order."""
        out = []
        for node in self.nodes:
            out.append(node.axis)
            if self.module.joints == 2:
                out.append(_second_axis(node.axis))
        return out

    def is_chain(self) -> bool:
        """True if every module hangs off the front face of the previous one."""
        return all(n.parent == i - 1 and n.face == "front"
                   for i, n in enumerate(self.nodes) if i > 0)

    def leaves(self) -> list[int]:
        """Indices of modules that no other module hangs off."""
        parents = {n.parent for n in self.nodes[1:]}
        return [i for i in range(self.num_modules) if i not in parents]

    def children(self) -> list["Formation"]:
        """The child formations (report §3's parent → children sampling).

        Chains: the first ``k`` modules for every ``k < n`` (largest first).
        Trees: the tree without its leaves (then recursively its own children).
        """
        out: list[Formation] = []
        if self.num_modules <= 1:
            return out
        if self.is_chain():
            kind = self.name.rsplit("-", 1)[0] if _NAME_RE.match(self.name) else self.name
            for k in range(self.num_modules - 1, 0, -1):
                out.append(replace(self, name=f"{kind}-{k}", nodes=self.nodes[:k]))
            return out
        leaves = set(self.leaves())
        keep = [i for i in range(self.num_modules) if i not in leaves]
        remap = {old: new for new, old in enumerate(keep)}
        nodes = tuple(
            ModuleNode(parent=None if self.nodes[i].parent is None else remap[self.nodes[i].parent],
                       face=self.nodes[i].face, axis=self.nodes[i].axis)
            for i in keep)
        child = replace(self, name=f"{self.name}-core{len(nodes)}", nodes=nodes)
        return [child] + child.children()

    # ------------------------------------------------------------------ geometry
    def module_poses(self) -> list[np.ndarray]:
        """Pose (4×4) of every module frame in the model frame at zero joint angles.

        The root module frame is the model frame; a child module's frame sits
        half a module beyond its parent's face, ``x`` along the face normal.
        """
        s = self.module.size
        poses: list[np.ndarray] = [np.eye(4)]
        for node in self.nodes[1:]:
            _, centre, normal = FACES[node.face]
            n = np.array(normal)
            R_PC = _rot_from_x_and_z(n, np.array([0.0, 0.0, 1.0]))
            p_PC = np.array(centre) * s + n * s / 2.0
            poses.append(poses[node.parent] @ _pose(R_PC, p_PC))
        return poses

    def bodies(self) -> dict[str, list[tuple[int, str]]]:
        """Rigid bodies (merged halves) → the (module, half) pairs they hold.

        Body ``m0_a`` holds the root's connector half; body ``m<i>_b`` holds
        module ``i``'s far half. The connector half of every other module is
        merged into the body holding the parent half it is attached to.
        """
        owner: dict[tuple[int, str], str] = {(0, "a"): "m0_a"}
        for i in range(self.num_modules):
            owner[(i, "b")] = f"m{i}_b"
        for i, node in enumerate(self.nodes[1:], start=1):
            half, _, _ = FACES[node.face]
            owner[(i, "a")] = owner[(node.parent, half)]
        bodies: dict[str, list[tuple[int, str]]] = {"m0_a": []}
        for i in range(self.num_modules):
            bodies[f"m{i}_b"] = []
        for key in sorted(owner, key=lambda k: (k[0], k[1])):
            bodies[owner[key]].append(key)
        return bodies

    def body_frame_module(self, body: str) -> int:
        """Index of the module whose frame is the frame of ``body``."""
        return int(body[1:].split("_")[0])

    def to_sdf(self, *, contact: str = "points") -> str:
        """Write this formation as an SDFormat 1.9 model that Drake's Parser loads.

        Args:
            contact: ``"points"`` — spheres at the corners of every half, for
                point contact on flat ground and box stairs; ``"hydroelastic"``
                — one compliant-hydroelastic box per half, for rigid
                hydroelastic terrain meshes (non-convex terrain collides
                correctly only that way); ``"both"`` — boxes and spheres.

        The joint actuators carry Drake's ``drake:controller_gains`` so the
        plant's ``<model>_desired_state`` input drives them (SAP only).
        """
        if contact not in ("points", "hydroelastic", "both"):
            raise ValueError(
                f"contact must be 'points', 'hydroelastic' or 'both'; got {contact!r}")
        m = self.module
        s = m.size
        poses = self.module_poses()
        bodies = self.bodies()
        hx, hy, hz = m.half_extents
        ixx, iyy, izz = m.half_inertia()
        lines: list[str] = [
            '<?xml version="1.0"?>',
            f"<!-- Generated by modrob_drake.formation from preset {escape(self.name)!s}; "
            "regenerate with `modrob models`, do not edit by hand. -->",
            '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
            f'  <model name="{escape(self.name)}">',
        ]

        def props(kind: str) -> str:
            body = (f"<drake:mu_dynamic>{_fmt(m.mu_dynamic)}</drake:mu_dynamic>"
                    f"<drake:mu_static>{_fmt(m.mu_static)}</drake:mu_static>"
                    f"<drake:hunt_crossley_dissipation>{_fmt(m.hunt_crossley_dissipation)}"
                    "</drake:hunt_crossley_dissipation>")
            if kind == "hydro":
                body = ("<drake:compliant_hydroelastic/>"
                        f"<drake:hydroelastic_modulus>{_fmt(m.hydroelastic_modulus)}"
                        "</drake:hydroelastic_modulus>"
                        f"<drake:mesh_resolution_hint>{_fmt(s / 2)}</drake:mesh_resolution_hint>"
                        + body)
            return f"<drake:proximity_properties>{body}</drake:proximity_properties>"

        r = m.contact_sphere_radius
        for body, members in bodies.items():
            X_MB = poses[self.body_frame_module(body)]
            X_BM = _inv(X_MB)
            lines.append(f'    <link name="{body}">')
            lines.append("      " + _pose_xml(X_MB))
            # Inertia: the halves' masses and inertias combined about the body origin.
            mass, com, inertia = _combine_inertia(
                [X_BM @ poses[i] @ _half_pose(h, s) for i, h in members],
                m.half_mass, np.diag([ixx, iyy, izz]))
            lines.append(
                "      <inertial>"
                f"<pose>{_fmt(*com, 0, 0, 0)}</pose><mass>{_fmt(mass)}</mass><inertia>"
                f"<ixx>{_fmt(inertia[0, 0])}</ixx><ixy>{_fmt(inertia[0, 1])}</ixy>"
                f"<ixz>{_fmt(inertia[0, 2])}</ixz><iyy>{_fmt(inertia[1, 1])}</iyy>"
                f"<iyz>{_fmt(inertia[1, 2])}</iyz><izz>{_fmt(inertia[2, 2])}</izz>"
                "</inertia></inertial>")
            corners: list[np.ndarray] = []
            for i, h in members:
                X_BH = X_BM @ poses[i] @ _half_pose(h, s)
                rgba = m.rgba_a if h == "a" else m.rgba_b
                lines.append(
                    f'      <visual name="m{i}_{h}_visual">{_pose_xml(X_BH)}'
                    f"<geometry><box><size>{_fmt(hx, hy, hz)}</size></box></geometry>"
                    f"<material><diffuse>{_fmt(*rgba)}</diffuse></material></visual>")
                if contact in ("hydroelastic", "both"):
                    lines.append(
                        f'      <collision name="m{i}_{h}_box">{_pose_xml(X_BH)}'
                        f"<geometry><box><size>{_fmt(hx, hy, hz)}</size></box></geometry>"
                        f"{props('hydro')}</collision>")
                for sx in (-1, 1):
                    for sy in (-1, 1):
                        for sz in (-1, 1):
                            local = np.array([sx * (hx / 2 - r), sy * (hy / 2 - r),
                                              sz * (hz / 2 - r), 1.0])
                            corners.append((X_BH @ local)[:3])
            if contact in ("points", "both"):
                for k, p in enumerate(_outer_corners(corners, 2.5 * r)):
                    lines.append(
                        f'      <collision name="{body}_sphere{k}"><pose>{_fmt(*p, 0, 0, 0)}</pose>'
                        f"<geometry><sphere><radius>{_fmt(r)}</radius></sphere></geometry>"
                        f"{props('point')}</collision>")
            lines.append("    </link>")
        # Two-joint modules: a light cross-piece between the halves.
        cross_mass = 0.01 * m.mass
        cross_inertia = cross_mass * (s / 10) ** 2
        for i, node in enumerate(self.nodes):
            parent_body = self._body_of(i, "a")
            if m.joints == 2:
                lines.append(
                    f'    <link name="m{i}_cross">{_pose_xml(poses[i])}<inertial><mass>'
                    f"{_fmt(cross_mass)}</mass><inertia><ixx>{_fmt(cross_inertia)}</ixx>"
                    f"<iyy>{_fmt(cross_inertia)}</iyy><izz>{_fmt(cross_inertia)}</izz>"
                    "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>")
                lines.append(self._joint_xml(f"m{i}_joint", parent_body, f"m{i}_cross", node.axis))
                lines.append(self._joint_xml(f"m{i}_joint2", f"m{i}_cross", f"m{i}_b",
                                             _second_axis(node.axis)))
            else:
                lines.append(self._joint_xml(f"m{i}_joint", parent_body, f"m{i}_b", node.axis))
        # Frames: module frames on either side of the joint, and the module ends.
        for i in range(self.num_modules):
            a_body = self._body_of(i, "a")
            X_aM = _inv(poses[self.body_frame_module(a_body)]) @ poses[i]
            lines.append(f'    <frame name="m{i}" attached_to="{a_body}">'
                         f"{_pose_xml_rel(X_aM, a_body)}</frame>")
            lines.append(f'    <frame name="m{i}_base" attached_to="{a_body}">'
                         f"{_pose_xml_rel(X_aM @ _pose(np.eye(3), np.array([-s / 2, 0, 0])), a_body)}"
                         "</frame>")
            lines.append(f'    <frame name="m{i}_end" attached_to="m{i}_b">'
                         f'<pose relative_to="m{i}_b">{_fmt(s / 2, 0, 0, 0, 0, 0)}</pose></frame>')
        # Modules never collide with themselves (their halves overlap at bends).
        lines.append('    <drake:collision_filter_group name="self">')
        for body in bodies:
            lines.append(f"      <drake:member>{body}</drake:member>")
        lines.append("      <drake:ignored_collision_filter_group>self"
                     "</drake:ignored_collision_filter_group>")
        lines.append("    </drake:collision_filter_group>")
        lines.append("  </model>")
        lines.append("</sdf>")
        return "\n".join(lines) + "\n"

    def _body_of(self, module: int, half: str) -> str:
        for body, members in self.bodies().items():
            if (module, half) in members:
                return body
        raise KeyError((module, half))

    def _joint_xml(self, name: str, parent: str, child: str, axis: str) -> str:
        m = self.module
        lim = m.joint_limit
        return (
            f'    <joint name="{name}" type="revolute"><parent>{parent}</parent>'
            f"<child>{child}</child><axis><xyz>{_fmt(*AXES[axis])}</xyz>"
            f"<limit><lower>{_fmt(-lim)}</lower><upper>{_fmt(lim)}</upper>"
            f"<effort>{_fmt(m.effort_limit)}</effort><velocity>10</velocity></limit>"
            f"<dynamics><damping>{_fmt(m.joint_damping)}</damping></dynamics></axis>"
            f'<drake:controller_gains p="{_fmt(m.kp)}" d="{_fmt(m.kd)}"/></joint>')

    def write_sdf(self, path: str | Path, *, contact: str = "points") -> Path:
        """Write :meth:`to_sdf` to ``path`` whole (temporary file + rename)."""
        return atomic_write_text(path, self.to_sdf(contact=contact))

    def with_module(self, module: ModuleSpec) -> "Formation":
        """The same tree made of another module."""
        return replace(self, module=module)


def _second_axis(axis: str) -> str:
    """The second joint of a two-joint module: the first axis turned 90° about x."""
    return {"pitch": "yaw", "yaw": "pitch", "roll": "pitch"}[axis]


def _half_pose(half: str, size: float) -> np.ndarray:
    return _pose(np.eye(3), np.array([(-size / 4) if half == "a" else (size / 4), 0.0, 0.0]))


def _pose_xml_rel(X: np.ndarray, relative_to: str) -> str:
    return f'<pose relative_to="{relative_to}">{_fmt(*X[:3, 3], *_rpy(X[:3, :3]))}</pose>'


def _combine_inertia(poses: Iterable[np.ndarray], mass: float, I_c: np.ndarray):
    poses = list(poses)
    total = mass * len(poses)
    com = sum(X[:3, 3] for X in poses) * mass / total
    inertia = np.zeros((3, 3))
    for X in poses:
        R, p = X[:3, :3], X[:3, 3] - com
        inertia += R @ I_c @ R.T + mass * (float(p @ p) * np.eye(3) - np.outer(p, p))
    return total, com, inertia


def _outer_corners(points: list[np.ndarray], tol: float) -> list[np.ndarray]:
    """Corner points of a body's halves, less those where two halves touch.

    Where the halves of a merged body meet face to face, their corner spheres
    sit in pairs (``tol`` apart) inside the body's support polygon: they carry
    no load the outer corners do not, but each would be one more contact for
    the solver, so they are dropped.
    """
    groups: list[list[np.ndarray]] = []
    for p in points:
        for g in groups:
            if np.linalg.norm(g[0] - p) < tol:
                g.append(p)
                break
        else:
            groups.append([p])
    return [g[0] for g in groups if len(g) == 1]


# ---------------------------------------------------------------------- presets
def _check_n(kind: str, n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{kind}(n): n must be an integer >= 1; got {n!r}")
    return int(n)


def snake(n: int, module: ModuleSpec | None = None) -> Formation:
    """Floating chain of ``n`` modules, joint axes alternating yaw / pitch."""
    n = _check_n("snake", n)
    nodes = [ModuleNode(parent=None if i == 0 else i - 1,
                        axis="yaw" if i % 2 == 0 else "pitch") for i in range(n)]
    return Formation(f"snake-{n}", tuple(nodes), module or ModuleSpec())


def caterpillar(n: int, module: ModuleSpec | None = None) -> Formation:
    """Floating chain of ``n`` modules, all joints pitch (vertical travelling wave)."""
    n = _check_n("caterpillar", n)
    nodes = [ModuleNode(parent=None if i == 0 else i - 1, axis="pitch") for i in range(n)]
    return Formation(f"caterpillar-{n}", tuple(nodes), module or ModuleSpec())


def manipulator(n: int, module: ModuleSpec | None = None) -> Formation:
    """Chain of ``n`` modules welded to the world: first axis yaw, then pitch (report §3)."""
    n = _check_n("manipulator", n)
    nodes = [ModuleNode(parent=None if i == 0 else i - 1,
                        axis="yaw" if i == 0 else "pitch") for i in range(n)]
    return Formation(f"manipulator-{n}", tuple(nodes), module or ModuleSpec(), fixed_base=True)


def quadruped(module: ModuleSpec | None = None) -> Formation:
    """A core module (yaw spine) with four legs of two modules (hip yaw, knee pitch).

    Module order: 0 core; 1–2 front-left leg (hip, knee), 3–4 front-right,
    5–6 rear-left, 7–8 rear-right. The front legs hang off the core's far
    half (``+x``), the rear legs off its connector half.
    """
    nodes = [ModuleNode(parent=None, axis="yaw")]
    for face in ("left_b", "right_b", "left_a", "right_a"):
        hip = len(nodes)
        nodes.append(ModuleNode(parent=0, face=face, axis="yaw"))
        nodes.append(ModuleNode(parent=hip, face="front", axis="pitch"))
    return Formation("quadruped", tuple(nodes), module or ModuleSpec())


#: The presets written to ``models/sdf/`` by ``modrob models``.
DEFAULT_PRESETS = (
    "caterpillar-6", "snake-8", "quadruped",
    "manipulator-1", "manipulator-2", "manipulator-3",
    "snake-1", "snake-2", "snake-3",
)


def from_name(name: str, module: ModuleSpec | None = None) -> Formation:
    """Build a preset by name: ``<kind>-<n>`` (snake, caterpillar, manipulator) or ``quadruped``."""
    if not isinstance(name, str):
        raise ValueError(f"formation name must be a string; got {name!r}")
    if name == "quadruped":
        return quadruped(module)
    m = _NAME_RE.match(name)
    if not m or m.group("kind") not in PRESET_KINDS:
        raise ValueError(
            f"unknown formation {name!r}; expected one of "
            + ", ".join(f"'{k}-<n>'" for k in PRESET_KINDS) + " or 'quadruped'")
    n = int(m.group("n"))
    return {"snake": snake, "caterpillar": caterpillar,
            "manipulator": manipulator}[m.group("kind")](n, module)
