"""The result of every terrain generator, and the sector model of step 9.

:class:`TerrainPatch` carries the report's point set ``Surf_P_fin`` together
with what a simulator needs (a mesh or solid boxes) and the ground-truth
classes of SPEC §2. :class:`Sectors` describes the random rectangular sectors
of step 9 / eq. (14) of report §4.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import trimesh

from .classes import HEIGHT_TYPES, SLOPE_TYPES, SURFACE_TYPES


@dataclasses.dataclass(frozen=True)
class Sectors:
    """Random rectangular sectors of step 9 (report §4, eq. 14).

    ``count``: inclusive range of the number of sectors drawn per patch; if
    ``None`` (default) the number is ``round(area · ρ)`` with ρ drawn uniformly
    from ``per_m2`` (sectors per square metre of the patch's bounding box in
    the surface frame, at least 1), so large patches are not left mostly
    smooth. ``n``, ``m``: inclusive ranges of a sector's size in grid cells
    along the surface frame's x and y (the report's "random size n·m"); a
    sector's sides are ``n * resolution`` by ``m * resolution`` metres, its
    centre is uniform over the bounding box of the patch in the surface frame.
    """

    count: tuple[int, int] | None = None
    n: tuple[int, int] = (5, 20)
    m: tuple[int, int] = (5, 20)
    per_m2: tuple[float, float] = (8.0, 16.0)

    def __post_init__(self) -> None:
        for field in ("count", "n", "m"):
            value = getattr(self, field)
            if value is None and field == "count":
                continue
            ok = (isinstance(value, (tuple, list)) and len(value) == 2
                  and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                          for v in value)
                  and 1 <= value[0] <= value[1])
            if not ok:
                raise ValueError(
                    f"Sectors.{field} = {value!r}: must be a pair of ints (lo, hi) "
                    "with 1 <= lo <= hi")
            object.__setattr__(self, field, (int(value[0]), int(value[1])))
        d = self.per_m2
        ok = (isinstance(d, (tuple, list)) and len(d) == 2
              and all(isinstance(v, (int, float)) and math.isfinite(v) for v in d)
              and 0 < d[0] <= d[1])
        if not ok:
            raise ValueError(f"Sectors.per_m2 = {d!r}: must be a pair (lo, hi) with "
                             "0 < lo <= hi")
        object.__setattr__(self, "per_m2", (float(d[0]), float(d[1])))

    def draw_count(self, area: float, rng: np.random.Generator) -> int:
        """Number of sectors for a patch of bounding-box ``area`` m²."""
        if self.count is not None:
            return int(rng.integers(self.count[0], self.count[1] + 1))
        rho = self.per_m2[0] + rng.random() * (self.per_m2[1] - self.per_m2[0])
        return max(1, int(round(area * rho)))

    def to_json(self) -> dict[str, Any]:
        """JSON-able form (for ``TerrainPatch.params``)."""
        return {"count": None if self.count is None else list(self.count),
                "n": list(self.n), "m": list(self.m), "per_m2": list(self.per_m2)}


@dataclasses.dataclass
class TerrainPatch:
    """One generated surface: report §4 output plus its simulation geometry.

    Fields
    ------
    surface_type: "horizontal", "inclined" (algorithm 1), "arc" (2), "stairs" (3).
    group: (U, V) of report Table 4, ``None`` when the class is ambiguous.
    slope_type, height_type: SPEC §2 ground truth, from the parameters only.
    points: (N, 3) the report's ``Surf_P_fin`` in the base (course) frame.
    offsets: (N,) the step-9 offset of each point along the surface normal (m);
        zeros without height variation.
    mesh: collision/visual mesh (``None`` for stairs, which are solids).
    mesh_kind: "slab" (closed volume: top surface, walls, flat bottom at z = 0),
        "surface" (top surface and walls, no bottom: patches that lie on the
        ground, whose box closes them from below) or ``None``.
    solids: boxes as (size (3,), pose X_WB (4, 4)) — stairs.
    params: the generator inputs, JSON-able.
    sectors: the step-9 sectors drawn (centre, size, ξ), JSON-able.
    """

    surface_type: str
    group: tuple[int, int] | None
    slope_type: str | None
    height_type: str | None
    points: np.ndarray
    offsets: np.ndarray
    mesh: trimesh.Trimesh | None
    mesh_kind: str | None
    solids: list[tuple[np.ndarray, np.ndarray]]
    params: dict[str, Any]
    sectors: list[dict[str, Any]] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        if self.surface_type not in SURFACE_TYPES:
            raise ValueError(f"surface_type = {self.surface_type!r}: must be one of "
                             f"{SURFACE_TYPES}")
        if self.slope_type is not None and self.slope_type not in SLOPE_TYPES:
            raise ValueError(f"slope_type = {self.slope_type!r}: must be one of {SLOPE_TYPES}")
        if self.height_type is not None and self.height_type not in HEIGHT_TYPES:
            raise ValueError(f"height_type = {self.height_type!r}: must be one of "
                             f"{HEIGHT_TYPES}")
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 3)
        self.offsets = np.asarray(self.offsets, dtype=float).reshape(-1)
        if self.offsets.shape[0] != self.points.shape[0]:
            raise ValueError("offsets must have one entry per point")
        if self.mesh is None and not self.solids:
            raise ValueError("a TerrainPatch needs a mesh or solids")

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounds [min, max] of points, mesh and solids."""
        parts = [self.points]
        if self.mesh is not None:
            parts.append(np.asarray(self.mesh.vertices))
        for size, pose in self.solids:
            parts.append(box_corners(size, pose))
        allp = np.vstack([p for p in parts if len(p)])
        return np.vstack([allp.min(axis=0), allp.max(axis=0)])

    @property
    def triangle_count(self) -> int:
        """Triangles in the collision geometry (12 per box)."""
        n = 0 if self.mesh is None else len(self.mesh.faces)
        return n + 12 * len(self.solids)

    def translated(self, offset: np.ndarray) -> "TerrainPatch":
        """A copy moved by ``offset`` (3,) metres; ``params`` are unchanged."""
        offset = np.asarray(offset, dtype=float).reshape(3)
        if not np.all(np.isfinite(offset)):
            raise ValueError(f"offset = {offset!r}: must be finite")
        mesh = None
        if self.mesh is not None:
            mesh = self.mesh.copy()
            mesh.apply_translation(offset)
        solids = []
        for size, pose in self.solids:
            pose = np.array(pose, dtype=float)
            pose[:3, 3] += offset
            solids.append((np.array(size, dtype=float), pose))
        return dataclasses.replace(
            self, points=self.points + offset, offsets=self.offsets.copy(), mesh=mesh,
            solids=solids, params=dict(self.params),
            sectors=[dict(s) for s in self.sectors])

    def union_mesh(self) -> trimesh.Trimesh:
        """Mesh of everything (the mesh plus the boxes), for previews."""
        parts = [] if self.mesh is None else [self.mesh]
        for size, pose in self.solids:
            parts.append(trimesh.creation.box(extents=size, transform=pose))
        return trimesh.util.concatenate(parts)


def box_corners(size: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of a box of ``size`` centred at ``pose``."""
    size = np.asarray(size, dtype=float)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    local = 0.5 * signs * size
    pose = np.asarray(pose, dtype=float)
    return local @ pose[:3, :3].T + pose[:3, 3]


def height_variation(uv: np.ndarray, *, resolution: float, V: float,
                     height_amplitude: float, sectors: Sectors,
                     rng: np.random.Generator, lower: np.ndarray | None = None,
                     upper: np.ndarray | None = None
                     ) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Step 9 of algorithm 1 (report §4, eq. 14), shared by algorithm 2.

    ``uv`` (N, 2) are the points in the surface frame (metres; for the arc: arc
    length and generatrix coordinate). Random rectangles (``sectors``) of
    ``n x m`` grid cells are drawn; a point P in sector k gets
    ``ξ_k · D_k(P)`` with ``ξ_k ~ N(0, σ² = 1 + V)`` and
    ``D_k(P) = c · |P − centre_k|`` (eq. 14, read literally: zero at the
    centre, largest at the sector's corners, so sector edges are steps).
    Overlapping sectors add.

    ``lower``/``upper`` (N,) bound each offset (the generators pass the offsets
    along the normal at which a point would reach z = 0, so nothing goes below
    the ground: the point stops on the ground along its normal).

    The report leaves the constant c (m/m) free; we choose the largest c for
    which the peak of the *bounded* offsets, ``max_P |offset(P)|``, equals
    ``height_amplitude`` exactly for the drawn ξ: with raw_P = Σ_k ξ_k |P − c_k|
    and lim_P the bound on the side of raw_P's sign,
    ``c = min{height_amplitude / |raw_P| : lim_P >= height_amplitude}`` (if no
    point can reach the amplitude, the sectors are drawn again, up to 100
    times). A consequence: the spread √(1+V) of ξ cancels in c, so V changes
    neither the peak nor the shape (the relative ξ_k come from the same
    standard-normal draws); V is validated and recorded. ``height_amplitude
    == 0`` draws no sectors (flat groups (·;1) get none, SPEC §4). Returns
    (offsets (N,), sector records).
    """
    n_pts = uv.shape[0]
    if height_amplitude == 0.0 or n_pts == 0:
        return np.zeros(n_pts), []
    lower = np.full(n_pts, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    upper = np.full(n_pts, np.inf) if upper is None else np.asarray(upper, dtype=float)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    sigma = math.sqrt(1.0 + V)
    for _attempt in range(100):
        raw = np.zeros(n_pts)
        records = []
        count = sectors.draw_count(float(np.prod(np.maximum(hi - lo, resolution))), rng)
        for _k in range(count):
            n = int(rng.integers(sectors.n[0], sectors.n[1] + 1))
            m = int(rng.integers(sectors.m[0], sectors.m[1] + 1))
            centre = lo + rng.random(2) * (hi - lo)
            xi = float(rng.normal(0.0, sigma))
            half = 0.5 * resolution * np.array([n, m])
            inside = np.all(np.abs(uv - centre) <= half + 1e-12, axis=1)
            raw[inside] += xi * np.linalg.norm(uv[inside] - centre, axis=1)
            records.append({"centre_uv": centre.tolist(), "n": n, "m": m,
                            "size": (2 * half).tolist(), "xi": xi,
                            "points": int(inside.sum())})
        lim = np.where(raw >= 0, upper, -lower)
        can_reach = (np.abs(raw) > 1e-12) & (lim >= height_amplitude)
        if can_reach.any():
            scale = float(np.min(height_amplitude / np.abs(raw[can_reach])))
            for r in records:
                r["c"] = scale
            return np.clip(raw * scale, lower, upper), records
    raise ValueError("height variation: in 100 draws no sector reached the amplitude "
                     f"{height_amplitude} m within the bounds (ground); increase Sectors "
                     "or the patch size")


def orient_faces(vertices: np.ndarray, faces: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Flip faces so their normal has a positive component along ``up``.

    ``up`` is (3,) or (F, 3) (one reference direction per face).
    """
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, np.broadcast_to(up, normal.shape)) < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Directed edges (E, 2) used by exactly one face, in that face's order."""
    edges = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges[counts[inverse.reshape(-1)] == 1]


def slab_mesh(top: np.ndarray, faces: np.ndarray, *, closed: bool = True) -> trimesh.Trimesh:
    """Mesh of a terrain patch from its upward-oriented top triangulation.

    Always: the top surface plus vertical walls from every boundary edge down to
    z = 0 (outward normals), so a raised edge is a wall, not a free edge a
    robot could get under. ``closed=True`` adds a flat bottom at z = 0 (the top
    connectivity reversed on the top vertices projected to z = 0), giving a
    closed slab: Drake's rigid hydroelastic contact uses the surface triangles,
    and a closed volume keeps mesh tools and any fallback sane. Coincident
    vertices are merged and zero-area faces dropped, so where the top touches
    the ground (an arc's feet, a ramp's foot) walls vanish and the slab stays
    closed (two raised regions may touch along a ground edge). Under strong
    height variation the bottom may fold; it faces down onto the ground and
    never takes part in contact. Top faces lying on the ground (flattened pits)
    are dropped with their bottom twins. ``closed=False`` (patches lying on
    the ground, whose box closes them from below) omits the bottom.
    """
    top = np.asarray(top, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    n = top.shape[0]
    bottom = top.copy()
    bottom[:, 2] = 0.0
    edges = boundary_edges(faces)
    i, j = edges[:, 0], edges[:, 1]
    walls = np.vstack([np.column_stack([i, i + n, j + n]),
                       np.column_stack([i, j + n, j])])
    vertices = np.vstack([top, bottom])
    if closed:
        # Top faces lying on the ground coincide with their bottom twin: drop both.
        raised = faces[np.any(top[faces][:, :, 2] > 1e-12, axis=1)]
        all_faces = np.vstack([raised, raised[:, ::-1] + n, walls])
    else:
        all_faces = np.vstack([faces, walls])
    mesh = trimesh.Trimesh(vertices=vertices, faces=all_faces, process=True)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-9))
    mesh.remove_unreferenced_vertices()
    return mesh
