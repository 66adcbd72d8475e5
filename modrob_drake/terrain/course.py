"""Courses: a ground plane plus terrain patches, written as one SDFormat model.

A *course* is "a stretch of terrain represented by a finite set of complex
surfaces" (report §5, SPEC §4). :class:`Course` holds placed
:class:`~modrob_drake.terrain.patch.TerrainPatch` objects and writes

    <dir>/model.sdf            one static ``<model name="course">``
    <dir>/meshes/patch_XX.obj  the mesh patches
    <dir>/course.json          sidecar: per patch label, classes, group, params,
                               bounds; the route

Contact (Drake 1.51): every collision is **rigid hydroelastic**
(``<drake:rigid_hydroelastic/>``) with friction ``mu`` (default 0.8). Meshes
are non-convex, and Drake's point contact uses a mesh's convex hull, so a
robot's geometries must be *compliant hydroelastic* to touch mesh patches
correctly (under ``contact_model="hydroelastic_with_fallback"`` a
non-hydroelastic robot geometry would fall back to point contact against the
hull). Stairs and the ground are ``<box>`` collisions, right under both models.

Ground: a box whose collision top is at z = 0 and whose *visual* top is 2 mm
lower, so patches lying on the ground render on top of it (no z-fighting of
render labels). A patch lying on the ground (``mesh_kind == "surface"``) keeps
its full mesh as visual, but its collision drops the faces lying at z = 0 —
the ground box already supplies them and coincident rigid surfaces would
double the contact force.

Render labels: SDFormat has no tag for a render label (Drake's parser reads
only the enabled flag of ``<drake:perception_properties>``), and
MultibodyPlant gives a geometry without one the label of its body index. Each
patch is its own link, and :func:`assign_render_labels` sets the label of the
patch (``label_base + 1 + index``; the ground ``label_base``) after parsing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence
from xml.sax.saxutils import escape

import numpy as np
from scipy.spatial.transform import Rotation

from .._io import atomic_path, atomic_write_json, atomic_write_text
from .patch import TerrainPatch


def _export_obj(mesh: Any, path: Path) -> None:
    """Write ``mesh`` as an OBJ with vertex normals (Drake's parser needs them), whole.

    trimesh's OBJ writer catches ``BaseException`` around the normals, so a
    SIGTERM / Ctrl-C landing there (the CLI raises ``Terminated`` /
    ``KeyboardInterrupt``) was swallowed and an OBJ without normals was written;
    the parser then failed on it instead of the command stopping. The signal is
    raised again here, before the file is kept."""
    from ..cli_common import raise_if_signalled

    with atomic_path(path) as tmp:
        mesh.export(tmp, file_type="obj", include_normals=True, include_texture=False)
        raise_if_signalled()


#: Version of the files written; part of the cache key.
FORMAT = "modrob_drake.course/3"
#: Visual colours (RGBA) per classification group (U;V) of report Table 4: U = 1
#: (constant slope) greens and blues, U = 2 (variable slope) yellow to red; a
#: deeper shade for a larger height class V (1 flat, 2 small, 3 significant).
#: ``None`` (an ambiguous class) is mid grey; the ground is light grey.
GROUP_COLORS: dict[tuple[int, int] | None, tuple[float, float, float, float]] = {
    (1, 1): (0.55, 0.80, 0.45, 1.0),
    (1, 2): (0.35, 0.60, 0.90, 1.0),
    (1, 3): (0.35, 0.30, 0.75, 1.0),
    (2, 1): (0.95, 0.85, 0.35, 1.0),
    (2, 2): (0.95, 0.60, 0.25, 1.0),
    (2, 3): (0.80, 0.25, 0.20, 1.0),
    None: (0.60, 0.60, 0.60, 1.0),
}
GROUND_COLOR = (0.80, 0.80, 0.78, 1.0)
#: Ground box thickness (m) and how far its visual top sits below z = 0 (m).
GROUND_THICKNESS = 0.5
GROUND_VISUAL_DROP = 0.002


def _json_ready(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_ready(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"non-finite number {obj!r} cannot be written to JSON")
    return obj


def canonical_json(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces) used for cache keys."""
    return json.dumps(_json_ready(obj), sort_keys=True, separators=(",", ":"),
                      allow_nan=False)


def _up_triangles(patch: TerrainPatch) -> np.ndarray:
    """(T, 3, 3) triangles of a patch facing up (normal z > 0)."""
    mesh = patch.union_mesh()
    tri = np.asarray(mesh.triangles)
    if len(tri) == 0:
        return tri.reshape(0, 3, 3)
    nz = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    return tri[nz > 1e-12]


class _TriangleIndex:
    """Uniform-grid hash of upward triangles for vertical height queries.

    The cell size is the median triangle extent (so each triangle spans a few
    cells, each cell holds a few triangles); a query tests only the triangles
    of its cell.
    """

    def __init__(self, tri: np.ndarray) -> None:
        self.tri = tri
        if len(tri) == 0:
            return
        lo = tri[:, :, :2].min(axis=1)
        hi = tri[:, :, :2].max(axis=1)
        self.cell = max(float(np.median((hi - lo).max(axis=1))), 1e-3)
        self.origin = lo.min(axis=0)
        i0 = np.floor((lo - self.origin) / self.cell).astype(np.int64)
        i1 = np.floor((hi - self.origin) / self.cell).astype(np.int64)
        self.shape = i1.max(axis=0) + 1
        span = i1 - i0 + 1
        count = span[:, 0] * span[:, 1]
        tri_id = np.repeat(np.arange(len(tri)), count)
        local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        cx = i0[tri_id, 0] + local // span[tri_id, 1]
        cy = i0[tri_id, 1] + local % span[tri_id, 1]
        key = cx * self.shape[1] + cy
        order = np.argsort(key, kind="stable")
        self.key, self.tri_id = key[order], tri_id[order]
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        self.det = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                    - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))

    def heights(self, x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
        """out = max(out, z of a triangle above (x, y))."""
        if len(self.tri) == 0 or len(x) == 0:
            return
        q = np.column_stack([x, y])
        ij = np.floor((q - self.origin) / self.cell).astype(np.int64)
        ok = np.all((ij >= 0) & (ij < self.shape), axis=1)
        qid = np.nonzero(ok)[0]
        key = ij[qid, 0] * self.shape[1] + ij[qid, 1]
        start = np.searchsorted(self.key, key, side="left")
        stop = np.searchsorted(self.key, key, side="right")
        n = stop - start
        pq = np.repeat(qid, n)
        pt = self.tri_id[np.repeat(start, n) + (np.arange(n.sum())
                                                - np.repeat(np.cumsum(n) - n, n))]
        tri, det = self.tri[pt], self.det[pt]
        px, py = x[pq], y[pq]
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        l1 = ((b[:, 0] - px) * (c[:, 1] - py) - (c[:, 0] - px) * (b[:, 1] - py)) / det
        l2 = ((c[:, 0] - px) * (a[:, 1] - py) - (a[:, 0] - px) * (c[:, 1] - py)) / det
        l3 = 1.0 - l1 - l2
        inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (l3 >= -1e-9)
        z = l1 * a[:, 2] + l2 * b[:, 2] + l3 * c[:, 2]
        np.maximum.at(out, pq[inside], z[inside])


@dataclasses.dataclass
class Course:
    """A ground plane plus placed patches (report §5 "course", SPEC §4).

    ``patches`` are in course coordinates already (see :meth:`along_x` to place
    them one after another along +x). ``ground``: add the ground box (top at
    z = 0) covering the patches and the route with ``margin`` metres to spare
    (default 20 m: a gait that overshoots the route must not fall off the world).
    ``mu``: Coulomb friction of every terrain collision. ``route_x`` = (start,
    end) of the route along x at y = 0 (default: from x = 0 to the end of the
    last patch plus ``run_out``); ``route_step`` its spacing. ``label_base``:
    render label of the ground; patch i gets ``label_base + 1 + i`` (well above
    the body indices MultibodyPlant uses as labels for robot geometries).
    ``placements``: the offset applied to each patch by :meth:`along_x`
    (recorded in the sidecar; zeros for patches given in place).
    """

    patches: list[TerrainPatch]
    _: dataclasses.KW_ONLY
    ground: bool = True
    mu: float = 0.8
    margin: float = 20.0
    route_x: tuple[float, float] | None = None
    run_out: float = 1.0
    route_step: float = 0.05
    label_base: int = 1000
    name: str = "course"
    placements: list[list[float]] | None = None

    def __post_init__(self) -> None:
        self.patches = list(self.patches)
        for i, p in enumerate(self.patches):
            if not isinstance(p, TerrainPatch):
                raise ValueError(f"patches[{i}] = {type(p).__name__}: must be a TerrainPatch")
        for field in ("mu", "margin", "run_out"):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(v) or v < 0:
                raise ValueError(f"{field} = {v!r}: must be a finite number >= 0")
            setattr(self, field, float(v))  # a numpy scalar would reach the SDFormat as text
        if not (isinstance(self.route_step, (int, float)) and math.isfinite(self.route_step)
                and self.route_step > 0):
            raise ValueError(f"route_step = {self.route_step!r}: must be > 0")
        if (isinstance(self.label_base, bool) or not isinstance(self.label_base, int)
                or not 0 <= self.label_base <= 30000 - len(self.patches)):
            raise ValueError(f"label_base = {self.label_base!r}: must be an int in "
                             f"[0, {30000 - len(self.patches)}] (RenderLabel range)")
        if not self.name or not all(ch.isalnum() or ch in "_-" for ch in self.name):
            raise ValueError(f"name = {self.name!r}: must be a non-empty identifier")
        if self.route_x is not None:
            x0, x1 = (float(v) for v in self.route_x)
            if not (math.isfinite(x0) and math.isfinite(x1) and x1 > x0):
                raise ValueError(f"route_x = {self.route_x!r}: must be (start, end), end > start")
            self.route_x = (x0, x1)
        if self.placements is None:
            self.placements = [[0.0, 0.0, 0.0] for _ in self.patches]
        self._up: list[_TriangleIndex] | None = None

    # ------------------------------------------------------------------ placement
    @classmethod
    def along_x(cls, patches: Sequence[TerrainPatch], *, start: float = 1.0,
                gap: float | Sequence[float] = 0.0, **kwargs: Any) -> "Course":
        """Place ``patches`` one after another along +x, centred on y = 0.

        The first patch's lowest x is moved to ``start``; every next patch starts
        where the previous one ended plus ``gap`` (a number, or one gap per
        patch after the first). Heights are kept. Other keywords go to
        :class:`Course`.
        """
        patches = list(patches)
        gaps = ([float(gap)] * max(0, len(patches) - 1) if np.isscalar(gap)
                else [float(g) for g in gap])
        if len(gaps) != max(0, len(patches) - 1):
            raise ValueError(f"gap: need {max(0, len(patches) - 1)} gaps, got {len(gaps)}")
        if any(not math.isfinite(g) or g < 0 for g in gaps):
            raise ValueError(f"gap = {gap!r}: gaps must be finite and >= 0")
        if not math.isfinite(float(start)):
            raise ValueError(f"start = {start!r}: must be finite")
        placed, placements = [], []
        x = float(start)
        for i, p in enumerate(patches):
            if i > 0:
                x += gaps[i - 1]
            lo, hi = p.bounds
            offset = np.array([x - lo[0], -0.5 * (lo[1] + hi[1]), 0.0])
            placed.append(p.translated(offset))
            placements.append(offset.tolist())
            x += hi[0] - lo[0]
        return cls(placed, placements=placements, **kwargs)

    # ------------------------------------------------------------------ geometry
    def _index(self) -> list[_TriangleIndex]:
        if self._up is None:
            self._up = [_TriangleIndex(_up_triangles(p)) for p in self.patches]
        return self._up

    def height_at(self, x: Any, y: Any) -> np.ndarray:
        """Surface height (m) at points (x, y): the highest upward face above them.

        The ground counts as z = 0 (also where there is no ground box).
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        y = np.broadcast_to(np.atleast_1d(np.asarray(y, dtype=float)), x.shape)
        out = np.zeros(x.shape).reshape(-1)
        xr, yr = x.reshape(-1), np.ascontiguousarray(y).reshape(-1)
        for index in self._index():
            index.heights(xr, yr, out)
        return out.reshape(x.shape)

    @property
    def extent_x(self) -> tuple[float, float]:
        """(start, end) of the route along x."""
        if self.route_x is not None:
            return self.route_x
        end = max([0.0] + [float(p.bounds[1, 0]) for p in self.patches]) + self.run_out
        return (0.0, end)

    @property
    def route(self) -> np.ndarray:
        """(M, 3) reference route: along x at y = 0, at the surface height."""
        x0, x1 = self.extent_x
        m = max(2, int(math.ceil((x1 - x0) / self.route_step)) + 1)
        x = np.linspace(x0, x1, m)
        return np.column_stack([x, np.zeros(m), self.height_at(x, np.zeros(m))])

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) bounds of the patches and the route."""
        r = self.route
        parts = [r.min(axis=0), r.max(axis=0)]
        for p in self.patches:
            parts += list(p.bounds)
        allp = np.vstack(parts)
        return np.vstack([allp.min(axis=0), allp.max(axis=0)])

    def label_of(self, index: int) -> int:
        """Render label of patch ``index`` (the ground: ``label_base``)."""
        return self.label_base + 1 + index

    # ------------------------------------------------------------------ writing
    def sidecar(self) -> dict[str, Any]:
        """The ``course.json`` content (without file names of meshes)."""
        patches = []
        for i, p in enumerate(self.patches):
            link = f"patch_{i:02d}"
            patches.append({
                "index": i, "link": link, "label": self.label_of(i),
                "surface_type": p.surface_type, "slope_type": p.slope_type,
                "height_type": p.height_type,
                "group": None if p.group is None else list(p.group),
                "params": p.params, "placement": self.placements[i],
                "bounds": p.bounds.tolist(), "mesh_kind": p.mesh_kind,
                "triangles": p.triangle_count, "points": int(len(p.points)),
                "sectors": p.sectors,
            })
        return _json_ready({
            "format": FORMAT, "model_name": self.name, "sdf": "model.sdf",
            "mu": self.mu, "label_base": self.label_base,
            "ground": {"link": "ground", "label": self.label_base,
                       "present": bool(self.ground)},
            "patches": patches, "route": self.route.tolist(),
            "bounds": self.bounds.tolist(),
        })

    def _proximity(self) -> str:
        return ("<drake:proximity_properties><drake:rigid_hydroelastic/>"
                f"<drake:mu_dynamic>{self.mu!r}</drake:mu_dynamic>"
                f"<drake:mu_static>{self.mu!r}</drake:mu_static>"
                "</drake:proximity_properties>")

    @staticmethod
    def _pose(X: np.ndarray) -> str:
        rpy = Rotation.from_matrix(X[:3, :3]).as_euler("xyz")
        return " ".join(f"{v:.9g}" for v in (*X[:3, 3], *rpy))

    def _box(self, name: str, size, X: np.ndarray, color, visual_X=None) -> str:
        size_txt = " ".join(f"{v:.9g}" for v in size)
        c = " ".join(f"{v:.3g}" for v in color)
        vX = X if visual_X is None else visual_X
        return (f'<collision name="{name}_collision"><pose>{self._pose(X)}</pose>'
                f"<geometry><box><size>{size_txt}</size></box></geometry>{self._proximity()}"
                f'</collision><visual name="{name}_visual"><pose>{self._pose(vX)}</pose>'
                f"<geometry><box><size>{size_txt}</size></box></geometry>"
                f"<material><diffuse>{c}</diffuse><ambient>{c}</ambient></material></visual>")

    def _write_tree(self, root: Path) -> None:
        (root / "meshes").mkdir(parents=True, exist_ok=True)
        links = []
        sidecar = self.sidecar()
        if self.ground:
            b = self.bounds
            lo = b[0, :2] - self.margin
            hi = b[1, :2] + self.margin
            size = (hi[0] - lo[0], hi[1] - lo[1], GROUND_THICKNESS)
            X = np.eye(4)
            X[:3, 3] = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), -0.5 * GROUND_THICKNESS]
            Xv = X.copy()
            Xv[2, 3] -= GROUND_VISUAL_DROP
            links.append(f'<link name="ground">{self._box("ground", size, X, GROUND_COLOR, Xv)}'
                         "</link>")
        for i, p in enumerate(self.patches):
            link = f"patch_{i:02d}"
            color = GROUP_COLORS[None if p.group is None else tuple(p.group)]
            c = " ".join(f"{v:.3g}" for v in color)
            body = []
            entry = sidecar["patches"][i]
            entry["visual_names"], entry["collision_names"] = [], []
            if p.mesh is not None:
                vis_rel = f"meshes/{link}.obj"
                _export_obj(p.mesh, root / vis_rel)
                entry["mesh"] = vis_rel
                body.append(f'<visual name="{link}_visual"><geometry><mesh><uri>{vis_rel}'
                            f"</uri></mesh></geometry><material><diffuse>{c}</diffuse>"
                            f"<ambient>{c}</ambient></material></visual>")
                entry["visual_names"].append(f"{link}_visual")
                col_mesh = p.mesh
                if p.mesh_kind == "surface":
                    tri_z = p.mesh.triangles[:, :, 2]
                    raised = np.any(tri_z > 1e-9, axis=1)
                    col_mesh = None
                    if raised.any():
                        col_mesh = p.mesh.submesh([np.nonzero(raised)[0]], append=True)
                if col_mesh is not None:
                    col_rel = vis_rel if col_mesh is p.mesh else f"meshes/{link}_collision.obj"
                    if col_mesh is not p.mesh:
                        _export_obj(col_mesh, root / col_rel)
                    entry["collision_mesh"] = col_rel
                    body.append(f'<collision name="{link}_collision"><geometry><mesh><uri>'
                                f"{col_rel}</uri></mesh></geometry>{self._proximity()}"
                                "</collision>")
                    entry["collision_names"].append(f"{link}_collision")
            for k, (size, X) in enumerate(p.solids):
                name = f"{link}_box_{k:02d}"
                body.append(self._box(name, size, np.asarray(X), color))
                entry["visual_names"].append(f"{name}_visual")
                entry["collision_names"].append(f"{name}_collision")
            links.append(f'<link name="{link}">{"".join(body)}</link>')
        sdf = ('<?xml version="1.0"?>\n<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n'
               f'<model name="{escape(self.name)}"><static>true</static>\n'
               + "\n".join(links) + "\n</model>\n</sdf>\n")
        atomic_write_text(root / "model.sdf", sdf)
        atomic_write_json(root / "course.json", sidecar)   # last: marks completeness

    def write(self, directory: str | os.PathLike, *, force: bool = False,
              preview: bool = False) -> Path:
        """Write the course into ``directory``; return the path of model.sdf.

        Through :func:`modrob_drake.outdir.staged_dir`: the files are written
        into a staging folder and moved in when complete (readers never see a
        half-written course); a folder holding files modrob did not write is
        refused unless ``force``, and nothing but the course's own files
        (:data:`COURSE_OUTPUTS`) is ever replaced. ``preview``: also
        ``preview.png`` (a top view, :func:`~.preview.preview_png`).
        """
        from ..outdir import staged_dir

        directory = Path(directory)
        with staged_dir(directory, own=COURSE_OUTPUTS, force=force,
                        command="terrain") as tmp:
            self._write_tree(tmp)
            if preview:
                from .preview import preview_png

                preview_png(self, tmp / "preview.png")
        return directory / "model.sdf"


#: Names a course folder holds (its own outputs; see :meth:`Course.write`).
COURSE_OUTPUTS = ("model.sdf", "course.json", "meshes/", "preview.png", "cache_key.json")


# ---------------------------------------------------------------------- sidecar, labels
def load_sidecar(path: str | os.PathLike) -> dict[str, Any]:
    """Read ``course.json`` (``path`` may be it, model.sdf, or their folder)."""
    path = Path(path)
    if path.is_dir():
        path = path / "course.json"
    elif path.suffix == ".sdf":
        path = path.with_name("course.json")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: course sidecar not found") from None
    except (UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"{path}: not a course sidecar (invalid JSON: {e})") from None


def assign_render_labels(plant: Any, scene_graph: Any,
                         sidecar: dict[str, Any] | str | os.PathLike,
                         model_instance: Any = None) -> dict[int, str]:
    """Give each patch of a parsed course its own render label.

    Call after ``Parser(plant).AddModels(model.sdf)`` (before or after
    ``plant.Finalize()``) and before creating a Context. For every link named
    in the sidecar (``ground``, ``patch_XX``) the perception geometries of its
    body get ``("label", "id") = RenderLabel(label)``: SceneGraph refuses
    ``RoleAssign.kReplace`` for perception properties, so the role is removed
    and assigned anew. ``model_instance`` defaults to the instance named
    ``sidecar["model_name"]``. Returns {label: link name}.
    """
    from pydrake.geometry import PerceptionProperties, RenderLabel, Role

    data = sidecar if isinstance(sidecar, dict) else load_sidecar(sidecar)
    if model_instance is None:
        model_instance = plant.GetModelInstanceByName(data["model_name"])
    inspector = scene_graph.model_inspector()
    source_id = plant.get_source_id()
    targets = [(data["ground"]["link"], data["ground"]["label"])] if data["ground"]["present"] \
        else []
    targets += [(p["link"], p["label"]) for p in data["patches"]]
    assigned = {}
    for link, label in targets:
        body = plant.GetBodyByName(link, model_instance)
        frame_id = plant.GetBodyFrameIdOrThrow(body.index())
        for gid in inspector.GetGeometries(frame_id, Role.kPerception):
            props = PerceptionProperties(inspector.GetPerceptionProperties(gid))
            props.UpdateProperty("label", "id", RenderLabel(int(label)))
            scene_graph.RemoveRole(source_id, gid, Role.kPerception)
            scene_graph.AssignRole(source_id, gid, props)
        assigned[int(label)] = link
    return assigned
