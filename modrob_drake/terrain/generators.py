"""The three terrain generators of report §4 (SPEC §4), one function each.

* :func:`planar_patch` — algorithm 1, horizontal and inclined polygons (eq. 13,
  step 9 / eq. 14);
* :func:`arc_patch` — algorithm 2, part of an elliptic cylinder (eq. 15);
* :func:`stairs` — algorithm 3, straight stairs as solid boxes.

Every generator validates its inputs (one ``ValueError`` per bad input, naming
the field, value and allowed range), decides the ground-truth classes of SPEC
§2 from its parameters, enforces report Table 4 and returns a
:class:`~modrob_drake.terrain.patch.TerrainPatch`. Lengths are metres.

Mesh resolution: the point set ``points`` (the report's ``Surf_P_fin``) is
always sampled every ``resolution`` metres, but a mesh is only as fine as the
shape needs — a plane without height variation is meshed from its outline
alone, an arc without height variation with two rows along its (straight)
generatrix — because rigid hydroelastic contact uses the triangles as they
are and extra coplanar triangles add cost, not accuracy. Height variation
needs the full grid (one vertex per point).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .._checks import value_non_negative, value_positive, value_vector

from ._polygon import (clip_to_upper_halfspace, contains, densify, self_intersection,
                       signed_area, triangulate)
from .classes import (check_group, combine_heights, group_of, height_from_size,
                      slope_from_tilt, ARC_MIN_TURN_DEG)
from .patch import (Sectors, TerrainPatch, box_corners, height_variation, orient_faces,
                    slab_mesh)

#: Most points one patch may have (guards against a tiny ``resolution``).
MAX_POINTS = 2_000_000


# --------------------------------------------------------------------------- checks
def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r}: must be an int >= 0")
    return int(seed)


def _sectors(sectors: Any) -> Sectors:
    if sectors is None:
        return Sectors()
    if isinstance(sectors, Sectors):
        return sectors
    if isinstance(sectors, dict):
        try:
            return Sectors(**{k: (None if v is None else tuple(v)) for k, v in sectors.items()})
        except TypeError as exc:
            raise ValueError(f"sectors = {sectors!r}: {exc}") from None
    raise ValueError(f"sectors = {sectors!r}: must be a Sectors, a dict or None")


def _pose(name: str, pose: Any, default: np.ndarray) -> np.ndarray:
    if pose is None:
        return default.copy()
    try:
        X = np.asarray(pose, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {pose!r}: must be a 4x4 rigid transform") from None
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise ValueError(f"{name}: must be a finite 4x4 rigid transform, got shape {X.shape}")
    R = X[:3, :3]
    if (not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or abs(np.linalg.det(R) - 1) > 1e-9
            or not np.allclose(X[3], [0, 0, 0, 1])):
        raise ValueError(f"{name}: rotation part must be orthonormal with det +1 and the "
                         "last row [0, 0, 0, 1]")
    return X


def _check_points(n: int) -> None:
    if n > MAX_POINTS:
        raise ValueError(f"resolution too fine: {n} points > {MAX_POINTS}; increase "
                         "resolution")


def _grid(lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    nx = int(np.floor((hi[0] - lo[0]) / spacing + 1e-9)) + 1
    ny = int(np.floor((hi[1] - lo[1]) / spacing + 1e-9)) + 1
    _check_points(nx * ny)
    gx = lo[0] + spacing * np.arange(nx)
    gy = lo[1] + spacing * np.arange(ny)
    return np.array(np.meshgrid(gx, gy, indexing="ij")).reshape(2, -1).T


def _distance_to_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("nkd,kd->nk", pts[:, None, :] - a[None], ab)
                / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-300), 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(pts[:, None, :] - closest, axis=2).min(axis=1)


# ----------------------------------------------------------------------- algorithm 1
def planar_patch(normal: Sequence[float], p1: Sequence[float], p2: Sequence[float],
                 outline: Sequence[Sequence[float]], *, V: float = 0.0,
                 height_amplitude: float = 0.0, sectors: Sectors | dict | None = None,
                 resolution: float = 0.02, group: Sequence[int] | None = None,
                 allow_ambiguous: bool = False, seed: int = 0) -> TerrainPatch:
    """Algorithm 1 of report §4: a horizontal or inclined planar polygon.

    ``normal`` = (A, B, C) of the plane (eq. 3), flipped if needed so that C > 0
    (the surface frame's z points up; a vertical plane, C = 0, is rejected);
    D = −A·P1x − B·P1y − C·P1z (step 2). Surface frame (step 3): origin
    ``p1``, x along P1→P2 projected into the plane, z the unit normal,
    y = z × x. ``outline`` are the further edge points P3..PN as (x, y) in that
    frame relative to P1; the polygon is P1 = (0, 0), P2 = (|P1P2|, 0) with
    |P1P2| measured after projecting P2 into the plane (P2 off the plane is
    projected, not rejected), P3..PN (a clockwise polygon is reversed, which
    keeps the same region). Eq. (13)
    maps them to the base frame; the polygon is clipped to z >= 0 (steps 6-7),
    sampled on a grid of spacing ``resolution`` plus its boundary (step 8) and
    given height variation (step 9, eq. 14: see
    :func:`~modrob_drake.terrain.patch.height_variation`; ``height_amplitude``
    is the peak |offset| in metres, ``V`` the report's coefficient, ``sectors``
    the sector count/size ranges). A negative offset stops where its point
    reaches z = 0 along the normal (so a plane on the ground gets bumps, and
    pits flatten onto the ground); the peak still equals the amplitude.

    Mesh: a closed slab down to z = 0, or top surface and walls without a
    bottom when the plane lies on the ground (z = 0 everywhere; the course's
    ground box is below).
    Ground truth: slope from the tilt, height from ``height_amplitude``
    (SPEC §2). ``group`` (U, V), if given, must be in Table 4 and match.
    """
    n_raw = value_vector("normal", normal, 3)
    if np.linalg.norm(n_raw) < 1e-12:
        raise ValueError(f"normal = {normal!r}: must have non-zero length")
    n_hat = n_raw / np.linalg.norm(n_raw)
    if abs(n_hat[2]) < 1e-9:
        raise ValueError(f"normal = {normal!r}: C = 0 is a vertical plane; need C != 0 "
                         "(tilt < 90 deg)")
    if n_hat[2] < 0:
        n_raw, n_hat = -n_raw, -n_hat
    P1 = value_vector("p1", p1, 3)
    P2 = value_vector("p2", p2, 3)
    try:
        out = np.asarray(outline, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"outline = {outline!r}: must be a (K, 2) array of numbers") from None
    if out.ndim != 2 or out.shape[1] != 2 or out.shape[0] < 1 or not np.all(np.isfinite(out)):
        raise ValueError(f"outline: must be a finite (K, 2) array with K >= 1 (P3..PN in "
                         f"the surface frame), got shape {out.shape}")
    V = value_non_negative("V", V)
    H = value_non_negative("height_amplitude", height_amplitude)
    res = value_positive("resolution", resolution)
    sec = _sectors(sectors)
    seed = _seed(seed)

    D = float(-n_raw @ P1)
    d12 = P2 - P1
    x_axis = d12 - (d12 @ n_hat) * n_hat
    L = float(np.linalg.norm(x_axis))
    if L < 1e-9:
        raise ValueError(f"p2 = {P2.tolist()}: must differ from p1 after projection into "
                         "the plane (|P1P2| > 0)")
    x_axis /= L
    y_axis = np.cross(n_hat, x_axis)
    R = np.column_stack([x_axis, y_axis, n_hat])
    poly = np.vstack([[0.0, 0.0], [L, 0.0], out])
    if len(poly) < 3:
        raise ValueError("outline: the polygon needs at least 3 vertices")
    if np.any(np.linalg.norm(poly - np.roll(poly, -1, axis=0), axis=1) < 1e-9):
        raise ValueError("outline: consecutive polygon vertices coincide (degenerate edge)")
    hit = self_intersection(poly)
    if hit is not None:
        raise ValueError(f"outline: the polygon is self-intersecting (edges {hit[0]} and "
                         f"{hit[1]}, vertex order P1, P2, P3..PN)")
    area = signed_area(poly)
    if abs(area) < 1e-10:
        raise ValueError(f"outline: the polygon has zero area ({area:.3g} m^2)")
    if area < 0:
        poly = poly[::-1]

    # Eq. (13): P_i^0 = T_Surf^0 · P_i, then clip to z >= 0 (steps 6-7).
    poly0 = P1 + np.column_stack([poly, np.zeros(len(poly))]) @ R.T
    clipped0 = clip_to_upper_halfspace(poly0)
    uv_poly = (clipped0 - P1) @ R[:, :2] if len(clipped0) else np.zeros((0, 2))
    if len(clipped0) < 3 or abs(signed_area(uv_poly)) < 1e-10:
        raise ValueError("the patch lies entirely below the ground z = 0 after clipping")
    if signed_area(uv_poly) < 0:
        uv_poly = uv_poly[::-1]

    # Ground truth (SPEC §2) and Table 4.
    tilt = math.degrees(math.acos(min(1.0, float(n_hat[2]))))
    slope = slope_from_tilt(tilt, allow_ambiguous=allow_ambiguous)
    height = combine_heights([height_from_size(H, "height_amplitude",
                                               allow_ambiguous=allow_ambiguous)])
    surface_type = "horizontal" if tilt <= 1.0 + 1e-9 else "inclined"
    derived = group_of(slope, height)
    check_group(1, surface_type, derived, group)

    # Step 8: grid points strictly inside (away from the edge) plus the boundary.
    lo, hi = uv_poly.min(axis=0), uv_poly.max(axis=0)
    grid = _grid(lo, hi, res)
    grid = grid[contains(uv_poly, grid)]
    if len(grid):
        grid = grid[_distance_to_polygon(grid, uv_poly) > 0.3 * res]
    rng = np.random.default_rng(seed)
    to_base = lambda uv, off: P1 + np.column_stack([uv, off]) @ R.T  # noqa: E731
    if H > 0:
        uv_mesh, faces, _ = triangulate(uv_poly, grid, res)
        uv_pts = uv_mesh
    else:
        uv_mesh, faces, _ = triangulate(uv_poly, np.zeros((0, 2)), math.inf)
        boundary, _ = densify(uv_poly, res)
        uv_pts = np.vstack([boundary, grid])
    _check_points(len(uv_pts))
    # Step 9 (eq. 14).
    z_base = to_base(uv_pts, np.zeros(len(uv_pts)))[:, 2]
    offsets, records = height_variation(uv_pts, resolution=res, V=V, height_amplitude=H,
                                        sectors=sec, rng=rng,
                                        lower=-np.maximum(z_base, 0.0) / n_hat[2])
    points = to_base(uv_pts, offsets)
    points[:, 2] = np.maximum(points[:, 2], 0.0)
    base = to_base(uv_mesh, np.zeros(len(uv_mesh)))
    base[:, 2] = np.maximum(base[:, 2], 0.0)
    top = points if H > 0 else base.copy()
    faces = orient_faces(base, faces, n_hat)   # on the plane: folds cannot flip faces
    on_ground = float(base[:, 2].max()) <= 1e-9
    mesh = slab_mesh(top, faces, closed=not on_ground)
    params = {"algorithm": 1, "normal": n_raw.tolist(), "p1": P1.tolist(),
              "p2": P2.tolist(), "outline": out.tolist(), "V": V,
              "height_amplitude": H, "sectors": sec.to_json(), "resolution": res,
              "seed": seed, "D": D, "tilt_deg": tilt,
              "group": None if group is None else list(group),
              "allow_ambiguous": bool(allow_ambiguous)}
    return TerrainPatch(surface_type=surface_type, group=derived, slope_type=slope,
                        height_type=height, points=points, offsets=offsets, mesh=mesh,
                        mesh_kind="surface" if on_ground else "slab", solids=[],
                        params=params, sectors=records)


# ----------------------------------------------------------------------- algorithm 2
#: Default arc pose: cylinder x (cut direction) -> up, y -> +x of the course,
#: generatrix z -> +y; the cut plane x = Cut is lowered onto the ground.
_ARC_R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def arc_turn_deg(a: float, b: float, cut: float) -> float:
    """Change of the tangent angle over the arc x >= Cut of eq. (15), degrees.

    The profile point at parameter t is (a cos t, b sin t); the edges are at
    t = ±arccos(Cut/a), where the tangent makes atan((a/b)·tan t) with the
    tangent at the crown; the total turn is twice that.
    """
    te = math.acos(cut / a)
    return math.degrees(2.0 * math.atan((a / b) * math.tan(te)))


def arc_patch(a: float, b: float, length: float, cut: float, *,
              pose: np.ndarray | None = None, V: float = 0.0,
              height_amplitude: float = 0.0, sectors: Sectors | dict | None = None,
              resolution: float = 0.02, group: Sequence[int] | None = None,
              allow_ambiguous: bool = False, seed: int = 0) -> TerrainPatch:
    """Algorithm 2 of report §4: the part x >= Cut of an elliptic cylinder.

    Eq. (15): x²/a² + y²/b² = 1 with generatrix along z, of length ``length``
    (the report's l, centred on z = 0); ``cut`` ∈ [0, a) keeps x >= Cut
    (step 3). ``pose`` (4x4, the report's ``rot`` plus a translation so it can
    be placed) maps the cylinder frame to the base frame (step 4); the default
    lays the axis horizontal along the course's y, crown up and the cut plane
    on the ground z = 0, i.e. a hump of rise a − Cut whose profile runs along
    +x (centred on x = 0) and whose width is 2·b·sqrt(1 − Cut²/a²). Points with
    z < 0 are dropped (step 5), then height variation as in step 9 with the
    sectors in (arc length, generatrix) coordinates, offsets along the surface
    normal (the outward normal, or its opposite if that points down on
    average, so offsets and faces face the walkable side), each stopped where
    its point would reach z = 0.

    Ground truth: slope "variable" if the tangent angle turns by >= 10 deg
    over the patch (:func:`arc_turn_deg`), height = larger of the rise a − Cut
    and ``height_amplitude`` classes. Table 4 allows only (2,2), (2,3): an arc
    without height differences is an error.
    """
    a = value_positive("a", a)
    b = value_positive("b", b)
    length = value_positive("length", length)
    try:
        cut = float(cut)
    except (TypeError, ValueError):
        raise ValueError(f"cut = {cut!r}: must be a number in [0, a)") from None
    if not math.isfinite(cut) or not (0.0 <= cut < a):
        raise ValueError(f"cut = {cut!r}: must lie in [0, a) = [0, {a})")
    V = value_non_negative("V", V)
    H = value_non_negative("height_amplitude", height_amplitude)
    res = value_positive("resolution", resolution)
    sec = _sectors(sectors)
    seed = _seed(seed)
    default = np.eye(4)
    default[:3, :3] = _ARC_R
    default[2, 3] = -cut
    X = _pose("pose", pose, default)

    rise = a - cut
    turn = arc_turn_deg(a, b, cut)
    if turn >= ARC_MIN_TURN_DEG - 1e-9:
        slope = "variable"
    elif allow_ambiguous:
        slope = None
    else:
        raise ValueError(
            f"ambiguous class: the arc's tangent angle turns by {turn:.3g} deg < "
            f"{ARC_MIN_TURN_DEG} deg (SPEC §2: variable slope needs >= 10 deg); make a/b "
            "larger or cut smaller, or pass allow_ambiguous=True")
    height = combine_heights([
        height_from_size(rise, "rise a - cut", allow_ambiguous=allow_ambiguous),
        height_from_size(H, "height_amplitude", allow_ambiguous=allow_ambiguous)])
    derived = group_of(slope, height)
    check_group(2, "arc", derived, group)

    # Steps 1-3: sample the profile evenly in arc length, the generatrix evenly.
    te = math.acos(cut / a)
    t_fine = np.linspace(-te, te, 4097)
    xy_fine = np.column_stack([a * np.cos(t_fine), b * np.sin(t_fine)])
    s_fine = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy_fine, axis=0),
                                                             axis=1))])
    ns = max(3, int(np.ceil(s_fine[-1] / res)) + 1)
    ns += 1 - ns % 2                                   # odd: the crown t = 0 is a sample
    nz_pts = max(2, int(np.ceil(length / res)) + 1)
    _check_points(ns * nz_pts)
    s = np.linspace(0.0, s_fine[-1], ns)
    t = np.interp(s, s_fine, t_fine)

    def grid(nz: int):
        z = np.linspace(-0.5 * length, 0.5 * length, nz)
        tt, zz = np.meshgrid(t, z, indexing="ij")
        ss, _ = np.meshgrid(s, z, indexing="ij")
        local = np.column_stack([a * np.cos(tt).ravel(), b * np.sin(tt).ravel(), zz.ravel()])
        nrm = np.column_stack([np.cos(tt).ravel() / a, np.sin(tt).ravel() / b,
                               np.zeros(tt.size)])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        world = local @ X[:3, :3].T + X[:3, 3]
        nrm_w = nrm @ X[:3, :3].T
        ii, jj = np.meshgrid(np.arange(ns - 1), np.arange(nz - 1), indexing="ij")
        v00 = (ii * nz + jj).ravel()
        quads = np.column_stack([v00, v00 + nz, v00 + nz + 1, v00 + 1])
        faces = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        return world, nrm_w, np.column_stack([ss.ravel(), zz.ravel()]), faces

    world, nrm_w, uv, faces_all = grid(nz_pts)
    if float(np.mean(nrm_w[:, 2])) < 0:
        nrm_w = -nrm_w
    keep = world[:, 2] >= -1e-12                       # step 5: drop z < 0
    if keep.sum() < 3:
        raise ValueError("the arc lies entirely below the ground z = 0 after the pose")
    rng = np.random.default_rng(seed)
    offsets_all = np.zeros(len(world))
    zb, nz = np.maximum(world[keep, 2], 0.0), nrm_w[keep, 2]
    with np.errstate(divide="ignore"):
        lower = np.where(nz > 1e-9, -zb / nz, -np.inf)
        upper = np.where(nz < -1e-9, zb / -nz, np.inf)
    off, records = height_variation(uv[keep], resolution=res, V=V, height_amplitude=H,
                                    sectors=sec, rng=rng, lower=lower, upper=upper)
    offsets_all[keep] = off
    top_all = world + offsets_all[:, None] * nrm_w
    top_all[:, 2] = np.maximum(top_all[:, 2], 0.0)
    points = top_all[keep]
    if H > 0:      # the mesh is the point grid itself
        m_world, m_top, m_nrm, m_faces, m_keep = world, top_all, nrm_w, faces_all, keep
    else:          # straight generatrix: two rows suffice
        m_world, m_nrm, _, m_faces = grid(2)
        if float(np.mean(m_nrm[:, 2])) < 0:
            m_nrm = -m_nrm
        m_top = m_world.copy()
        m_keep = m_world[:, 2] >= -1e-12
    m_faces = m_faces[np.all(m_keep[m_faces], axis=1)]
    if len(m_faces) == 0:
        raise ValueError("the arc lies entirely below the ground z = 0 after the pose")
    m_faces = orient_faces(m_world, m_faces, m_nrm[m_faces].mean(axis=1))  # before offsets
    base = m_world.copy()
    base[:, 2] = np.maximum(base[:, 2], 0.0)
    on_ground = float(base[m_keep][:, 2].max()) <= 1e-9
    mesh = slab_mesh(m_top, m_faces, closed=not on_ground)
    params = {"algorithm": 2, "a": a, "b": b, "length": length, "cut": cut,
              "pose": None if pose is None else X.tolist(), "V": V,
              "height_amplitude": H, "sectors": sec.to_json(), "resolution": res,
              "seed": seed, "rise": rise, "turn_deg": turn,
              "group": None if group is None else list(group),
              "allow_ambiguous": bool(allow_ambiguous)}
    return TerrainPatch(surface_type="arc", group=derived, slope_type=slope,
                        height_type=height, points=points, offsets=offsets_all[keep],
                        mesh=mesh, mesh_kind="surface" if on_ground else "slab", solids=[],
                        params=params, sectors=records)


# ----------------------------------------------------------------------- algorithm 3
#: Default stairs pose: the report's climbing axis y -> +x of the course.
_STAIRS_R = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def stairs(direction: int, width: float, steps: int, step_height: float,
           step_depth: float, *, pose: np.ndarray | None = None,
           landing_depth: float | None = None, resolution: float = 0.02,
           group: Sequence[int] | None = None, allow_ambiguous: bool = False
           ) -> TerrainPatch:
    """Algorithm 3 of report §4: straight stairs, each step a solid box.

    Report frame: treads are ``steps`` rectangles ``width`` x ``step_depth`` in
    XOY (x across, centred), tread k spanning y ∈ [kD, (k+1)D] at
    z = k·d·h + z0; risers are rectangles ``width`` x h in XOZ, riser k at
    y = (k+1)D joining tread k to the level k + 1 (d = ``direction``: +1 up,
    −1 down). The course offset z0 keeps everything at z >= 0: z0 = 0 going up
    (tread 0 is the ground and needs no box; the last riser climbs to n·h onto
    a landing box of depth ``landing_depth`` after the stairs), z0 = n·h going
    down (the stairs start from a landing box of depth ``landing_depth`` at the
    top, n·h, before tread 0, and the last riser descends to the ground).
    ``landing_depth`` defaults to ``step_depth``; 0 omits the landing (then the
    last riser going up is a free edge). Each tread k with height > 0 is a box
    from z = 0 to its tread, so risers are box faces. Then ``pose`` (4x4)
    is applied; the default turns the climbing axis y onto the course's +x.
    Points (``Surf_P_fin``) sample treads, risers and landing every
    ``resolution``. Nothing may end below z = 0 (``ValueError``).

    Ground truth: slope "inclined"; height from h (1-3 cm small, >= 5 cm
    significant). Table 4 allows (1,2), (1,3).
    """
    if isinstance(direction, bool) or direction not in (1, -1):
        raise ValueError(f"direction = {direction!r}: must be +1 (up) or -1 (down)")
    d = int(direction)
    w = value_positive("width", width)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps = {steps!r}: must be an int >= 1")
    n = int(steps)
    h = value_positive("step_height", step_height)
    D = value_positive("step_depth", step_depth)
    landing = D if landing_depth is None else value_non_negative("landing_depth", landing_depth)
    res = value_positive("resolution", resolution)
    default = np.eye(4)
    default[:3, :3] = _STAIRS_R
    X = _pose("pose", pose, default)

    slope = "inclined"
    height = height_from_size(h, "step_height", allow_ambiguous=allow_ambiguous)
    derived = group_of(slope, height)
    check_group(3, "stairs", derived, group)

    z0 = 0.0 if d == 1 else n * h
    tread_z = z0 + d * h * np.arange(n)
    boxes = []                                     # (y0, y1, top) in the report frame
    for k in range(n):
        if tread_z[k] > 1e-12:
            boxes.append((k * D, (k + 1) * D, float(tread_z[k])))
    if landing > 0:
        if d == 1:
            boxes.append((n * D, n * D + landing, n * h))
        else:
            boxes.append((-landing, 0.0, n * h))

    if not boxes:
        raise ValueError("landing_depth = 0 with steps = 1 going up leaves no solid above "
                         "the ground; use steps >= 2 or landing_depth > 0")

    def rect(x0, x1, y0, y1, z0_, z1_, axis):  # sample a rectangle in XOY or XOZ
        nx = max(2, int(np.ceil((x1 - x0) / res)) + 1)
        if axis == "xy":
            ny = max(2, int(np.ceil((y1 - y0) / res)) + 1)
            gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
            return np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z0_)])
        nz = max(2, int(np.ceil(abs(z1_ - z0_) / res)) + 1)
        gx, gz = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(z0_, z1_, nz))
        return np.column_stack([gx.ravel(), np.full(gx.size, y0), gz.ravel()])

    _check_points(int((w / res + 2) * ((n * D + landing) / res + 2 + n * (h / res + 2))))
    parts = []
    for k in range(n):
        parts.append(rect(-w / 2, w / 2, k * D, (k + 1) * D, tread_z[k], 0, "xy"))
        z_next = z0 + d * h * (k + 1)
        parts.append(rect(-w / 2, w / 2, (k + 1) * D, 0, tread_z[k], z_next, "xz"))
    if landing > 0:
        y0, y1 = (n * D, n * D + landing) if d == 1 else (-landing, 0.0)
        parts.append(rect(-w / 2, w / 2, y0, y1, n * h, 0, "xy"))
    local = np.vstack(parts)
    points = local @ X[:3, :3].T + X[:3, 3]
    solids = []
    for y0, y1, top in boxes:
        B = np.eye(4)
        B[:3, 3] = [0.0, 0.5 * (y0 + y1), 0.5 * top]
        solids.append((np.array([w, y1 - y0, top]), X @ B))
    lowest = min([float(points[:, 2].min())]
                 + [float(box_corners(s, p)[:, 2].min()) for s, p in solids])
    if lowest < -1e-9:
        raise ValueError(f"pose: the stairs reach z = {lowest:.4g} m below the ground z = 0")
    points[:, 2] = np.maximum(points[:, 2], 0.0)
    params = {"algorithm": 3, "direction": d, "width": w, "steps": n, "step_height": h,
              "step_depth": D, "landing_depth": landing,
              "pose": None if pose is None else X.tolist(), "resolution": res,
              "z0": z0, "group": None if group is None else list(group),
              "allow_ambiguous": bool(allow_ambiguous)}
    return TerrainPatch(surface_type="stairs", group=derived, slope_type=slope,
                        height_type=height, points=points, offsets=np.zeros(len(points)),
                        mesh=None, mesh_kind=None, solids=solids, params=params)
