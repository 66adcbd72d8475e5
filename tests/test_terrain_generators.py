"""Properties of the three terrain generators (report §4, SPEC §2 table, Table 4)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from matplotlib.path import Path as MplPath

from modrob_drake.terrain import Sectors, arc_patch, arc_turn_deg, planar_patch, stairs
from modrob_drake.terrain.generators import _ARC_R

SETTINGS = dict(max_examples=40, deadline=None)
finite = dict(allow_nan=False, allow_infinity=False)


# ----------------------------------------------------------------------- helpers
def plane_case(tilt_deg, azimuth, z1, heading, L, w, x3, bump):
    t, az = math.radians(tilt_deg), math.radians(azimuth)
    normal = (math.sin(t) * math.cos(az), math.sin(t) * math.sin(az), math.cos(t))
    p1 = np.array([0.3, -0.2, z1])
    h = math.radians(heading)
    p2 = p1 + L * np.array([math.cos(h), math.sin(h), 0.0])
    outline = [(L, w), (x3 * L, w + bump), (0.0, w)]
    return normal, p1, p2, outline


def polygon(normal, p1, p2, outline):
    """P1, P2, P3..PN in the surface frame; P2 is P1P2 projected into the plane."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    d = np.asarray(p2) - np.asarray(p1)
    L = np.linalg.norm(d - (d @ n) * n)
    return np.array([(0.0, 0.0), (L, 0.0), *outline])


def frame(normal, p1, p2):
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    d = np.asarray(p2) - np.asarray(p1)
    x = d - (d @ n) * n
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(n, x), n])


def top_faces(mesh, up):
    n = mesh.face_normals
    return n @ up > 1e-6


plane_args = dict(
    tilt_deg=st.floats(0.0, 30.0), azimuth=st.floats(0.0, 360.0),
    z1=st.floats(-0.3, 0.4), heading=st.floats(0.0, 360.0), L=st.floats(0.2, 1.0),
    w=st.floats(0.2, 0.8), x3=st.floats(0.1, 0.9), bump=st.floats(-0.15, 0.4))


# ----------------------------------------------------------------------- algorithm 1
@settings(**SETTINGS)
@given(**plane_args)
def test_flat_plane_points_on_plane_inside_polygon_above_ground(tilt_deg, azimuth, z1, heading,
                                                                L, w, x3, bump):
    normal, p1, p2, outline = plane_case(tilt_deg, azimuth, z1, heading, L, w, x3, bump)
    poly = polygon(normal, p1, p2, outline)
    R = frame(normal, p1, p2)
    corners_z = (p1 + np.column_stack([poly, np.zeros(len(poly))]) @ R.T)[:, 2]
    assume(corners_z.max() > 0.05)          # something stays above the ground
    patch = planar_patch(normal, p1, p2, outline, resolution=0.05, allow_ambiguous=True)
    n = R[:, 2]
    assert patch.points[:, 2].min() >= -1e-9
    # On the requested plane A x + B y + C z + D = 0 (D from P1).
    assert np.abs((patch.points - p1) @ n).max() <= 1e-9
    assert np.abs((np.asarray(patch.mesh.vertices) - p1) @ n)[
        np.asarray(patch.mesh.vertices)[:, 2] > 1e-9].max(initial=0) <= 1e-9
    # Inside the polygon (surface frame) — with z >= 0 that is the clipped polygon.
    uv = (patch.points - p1) @ R[:, :2]
    assert MplPath(poly).contains_points(uv, radius=1e-7).all() or \
        MplPath(poly[::-1]).contains_points(uv, radius=1e-7).all()
    # Consistent upward normals: no face of the mesh off the ground faces down.
    tri_z = patch.mesh.triangles[:, :, 2]
    off_ground = tri_z.max(axis=1) > 1e-9
    assert (patch.mesh.face_normals[off_ground, 2] >= -1e-9).all()
    assert patch.surface_type == ("horizontal" if tilt_deg <= 1.0 else "inclined")


@settings(**SETTINGS)
@given(**plane_args)
def test_unclipped_mesh_covers_exactly_the_polygon(tilt_deg, azimuth, z1, heading, L, w, x3,
                                                   bump):
    normal, p1, p2, outline = plane_case(tilt_deg, azimuth, 2.0, heading, L, w, x3, bump)
    poly = polygon(normal, p1, p2, outline)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * abs(x @ np.roll(y, -1) - np.roll(x, -1) @ y)
    for amplitude in (0.0, 0.02):
        patch = planar_patch(normal, p1, p2, outline, height_amplitude=amplitude,
                             resolution=0.05, allow_ambiguous=True)
        n = frame(normal, p1, p2)[:, 2]
        top = top_faces(patch.mesh, n) & (patch.mesh.triangles[:, :, 2].min(axis=1) > 1.0)
        # Area of the top faces projected onto the plane = polygon area.
        cross = np.cross(patch.mesh.triangles[top, 1] - patch.mesh.triangles[top, 0],
                         patch.mesh.triangles[top, 2] - patch.mesh.triangles[top, 0])
        assert 0.5 * (cross @ n).sum() == pytest.approx(area, rel=1e-9)
        assert patch.mesh.is_watertight


@settings(**SETTINGS)
@given(z1=st.floats(0.0, 0.3), amp=st.floats(0.001, 0.08), seed=st.integers(0, 2**31))
def test_height_variation_peak_equals_amplitude_and_grows(z1, amp, seed):
    normal = (0.1, -0.05, 1.0)
    args = (normal, (0, 0, z1), (1, 0, z1), [(1, 0.8), (0, 0.8)])
    small = planar_patch(*args, height_amplitude=amp, seed=seed, allow_ambiguous=True,
                         resolution=0.04)
    large = planar_patch(*args, height_amplitude=2 * amp, seed=seed, allow_ambiguous=True,
                         resolution=0.04)
    for patch, a in ((small, amp), (large, 2 * amp)):
        assert np.abs(patch.offsets).max() <= a * (1 + 1e-12)
        assert np.abs(patch.offsets).max() == pytest.approx(a, rel=1e-9)
        assert patch.points[:, 2].min() >= -1e-9
        assert patch.mesh.vertices[:, 2].min() >= -1e-9
        assert len(patch.sectors) >= 1
    assert np.abs(large.offsets).max() > np.abs(small.offsets).max()
    # Same sectors (same seed): every offset scales up or stays bounded by the ground.
    strip = lambda recs: [{k: v for k, v in r.items() if k != "c"} for r in recs]  # noqa
    if strip(large.sectors) == strip(small.sectors):
        assert (np.abs(large.offsets) >= np.abs(small.offsets) - 1e-12).all()


def test_no_sectors_without_amplitude_and_seed_determinism():
    args = ((0, 0, 1), (0, 0, 0.1), (1, 0, 0.1), [(1, 1), (0, 1)])
    flat = planar_patch(*args)
    assert flat.sectors == [] and not flat.offsets.any()
    a = planar_patch(*args, height_amplitude=0.02, seed=7)
    b = planar_patch(*args, height_amplitude=0.02, seed=7)
    c = planar_patch(*args, height_amplitude=0.02, seed=8)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert a.sectors == b.sectors
    assert a.sectors != c.sectors
    assert not np.array_equal(a.points, c.points)
    arcs = [arc_patch(0.1, 0.4, 1.0, 0.08, height_amplitude=0.02, seed=s) for s in (5, 5, 6)]
    assert np.array_equal(arcs[0].mesh.vertices, arcs[1].mesh.vertices)
    assert np.array_equal(arcs[0].mesh.faces, arcs[1].mesh.faces)
    assert arcs[0].sectors == arcs[1].sectors != arcs[2].sectors


def test_V_is_validated_and_cancels_in_the_normalised_peak():
    args = ((0, 0, 1), (0, 0, 0.1), (1, 0, 0.1), [(1, 1), (0, 1)])
    a = planar_patch(*args, height_amplitude=0.02, V=0.0, seed=3)
    b = planar_patch(*args, height_amplitude=0.02, V=3.0, seed=3)
    assert np.allclose(a.points, b.points, atol=1e-12)
    assert b.sectors[0]["xi"] == pytest.approx(2.0 * a.sectors[0]["xi"])
    with pytest.raises(ValueError, match="V"):
        planar_patch(*args, V=-1.0)


def test_plane_classes():
    p = planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)])
    assert (p.surface_type, p.slope_type, p.height_type, p.group) == \
        ("horizontal", "horizontal", "flat", (1, 1))
    t = math.radians(10)
    p = planar_patch((-math.sin(t), 0, math.cos(t)), (0, 0.5, 0), (0, -0.5, 0),
                     [(1, 1), (0, 1)], height_amplitude=0.06, group=(1, 3))
    assert (p.surface_type, p.slope_type, p.height_type, p.group) == \
        ("inclined", "inclined", "significant", (1, 3))
    assert p.mesh_kind == "slab"
    # Upward normal even when (A, B, C) is given pointing down.
    q = planar_patch((0, 0, -1), (0, 0, 0.2), (1, 0, 0.2), [(1, 1), (0, 1)])
    assert q.params["normal"][2] > 0 and q.points[:, 2].min() == pytest.approx(0.2)


# ----------------------------------------------------------------------- algorithm 2
@settings(**SETTINGS)
@given(a=st.floats(0.03, 0.4), b=st.floats(0.05, 0.8), frac=st.floats(0.0, 0.9),
       length=st.floats(0.1, 1.2))
def test_arc_crown_and_ellipse(a, b, frac, length):
    cut = frac * a
    patch = arc_patch(a, b, length, cut, resolution=0.03, allow_ambiguous=True)
    assert patch.points[:, 2].min() >= -1e-9
    assert patch.points[:, 2].max() == pytest.approx(a - cut, abs=1e-12)
    # Default pose: local (x, y, z) = (z_w + cut, x_w, y_w); points on eq. (15).
    local = np.column_stack([patch.points[:, 2] + cut, patch.points[:, 0], patch.points[:, 1]])
    assert np.allclose(local[:, 0] ** 2 / a**2 + local[:, 1] ** 2 / b**2, 1.0, atol=1e-9)
    assert local[:, 0].min() >= cut - 1e-12
    assert np.abs(patch.points[:, 1]).max() == pytest.approx(length / 2)
    assert patch.params["rise"] == pytest.approx(a - cut)
    if patch.group is not None:
        assert patch.group[0] == 2 and patch.group[1] in (2, 3)
    off = patch.mesh.triangles[:, :, 2].max(axis=1) > 1e-9
    assert (patch.mesh.face_normals[off, 2] >= -1e-9).all()


def test_arc_classes_and_pose():
    small = arc_patch(0.1, 0.4, 1.0, 0.08)
    assert (small.slope_type, small.height_type, small.group) == ("variable", "small", (2, 2))
    assert arc_turn_deg(0.1, 0.4, 0.08) >= 10
    large = arc_patch(0.2, 0.5, 1.0, 0.14, group=(2, 3))
    assert large.group == (2, 3)
    # Small rise but significant height variation: the larger class wins.
    rough = arc_patch(0.1, 0.4, 1.0, 0.08, height_amplitude=0.06, seed=1)
    assert rough.group == (2, 3)
    # A custom pose (default lifted by 0.1 m) moves the crown.
    X = np.eye(4)
    X[:3, :3] = _ARC_R
    X[2, 3] = 0.1 - 0.08
    lifted = arc_patch(0.1, 0.4, 1.0, 0.08, pose=X)
    assert lifted.points[:, 2].max() == pytest.approx(0.12)
    # Rotated half under the ground: the part with z < 0 is dropped.
    X[2, 3] = -0.095
    clipped = arc_patch(0.1, 0.4, 1.0, 0.08, pose=X)
    assert clipped.points[:, 2].min() >= 0 and len(clipped.points) < len(small.points)


# ----------------------------------------------------------------------- algorithm 3
heights = st.one_of(st.floats(0.01, 0.03), st.floats(0.05, 0.2))


@settings(**SETTINGS)
@given(d=st.sampled_from([1, -1]), w=st.floats(0.2, 2.0), n=st.integers(1, 6), h=heights,
       D=st.floats(0.1, 0.5), landing=st.one_of(st.just(0.0), st.floats(0.05, 1.0)))
def test_stairs_treads(d, w, n, h, D, landing):
    if d == 1 and n == 1 and landing == 0:
        with pytest.raises(ValueError, match="no solid"):
            stairs(d, w, n, h, D, landing_depth=landing)
        return
    patch = stairs(d, w, n, h, D, landing_depth=landing)
    z0 = 0.0 if d == 1 else n * h
    assert patch.points[:, 2].min() >= -1e-9
    boxes = []
    for size, X in patch.solids:
        corners = np.array([[sx, sy, sz] for sx in (-.5, .5) for sy in (-.5, .5)
                            for sz in (-.5, .5)]) * size @ X[:3, :3].T + X[:3, 3]
        assert corners[:, 2].min() >= -1e-9
        boxes.append((corners[:, 0].min(), corners[:, 0].max(), corners[:, 2].max(),
                      corners[:, 1].max() - corners[:, 1].min()))
    for k in range(n):
        z = k * h * d + z0
        if z <= 1e-12:
            continue           # tread 0 going up is the ground itself
        match = [bx for bx in boxes if abs(bx[0] - k * D) < 1e-9]
        assert len(match) == 1
        x0, x1, top, width = match[0]
        assert top == pytest.approx(z) and x1 - x0 == pytest.approx(D)
        assert width == pytest.approx(w)
    tops = sorted(b[2] for b in boxes)
    if landing > 0:
        assert tops[-1] == pytest.approx(n * h)
    assert patch.group == (1, 2 if h <= 0.03 else 3)
    assert patch.slope_type == "inclined"


# ----------------------------------------------------------------------- Table 4
def test_table4_violations():
    with pytest.raises(ValueError, match=r"\(1,1\), \(1,2\), \(1,3\)"):
        planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)], group=(2, 2))
    with pytest.raises(ValueError, match=r"\(2,2\), \(2,3\)"):
        arc_patch(0.1, 0.4, 1.0, 0.08, group=(1, 1))
    with pytest.raises(ValueError, match=r"\(2,2\), \(2,3\)"):
        arc_patch(0.1, 0.4, 1.0, 0.08, group=(2, 1))
    with pytest.raises(ValueError, match=r"\(1,2\), \(1,3\)"):
        stairs(1, 1.0, 3, 0.02, 0.2, group=(1, 1))
    with pytest.raises(ValueError, match=r"\(1,2\), \(1,3\)"):
        stairs(1, 1.0, 3, 0.02, 0.2, group=(2, 3))
    # Inside Table 4 but not what the parameters give.
    with pytest.raises(ValueError, match="parameters give group"):
        planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)], group=(1, 2))
    with pytest.raises(ValueError, match="parameters give group"):
        stairs(1, 1.0, 3, 0.06, 0.2, group=(1, 2))
    with pytest.raises(ValueError, match="parameters give group"):
        arc_patch(0.2, 0.5, 1.0, 0.14, group=(2, 2))
    with pytest.raises(ValueError, match="group"):
        stairs(1, 1.0, 3, 0.02, 0.2, group=(1,))


def test_ambiguous_classes():
    t = math.radians(3)
    args = ((math.sin(t), 0, math.cos(t)), (0, 0, 0.2), (0, 1, 0.2), [(1, 1), (0, 1)])
    with pytest.raises(ValueError, match="ambiguous"):
        planar_patch(*args)
    p = planar_patch(*args, allow_ambiguous=True)
    assert p.slope_type is None and p.group is None and p.surface_type == "inclined"
    with pytest.raises(ValueError, match="ambiguous"):
        planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)], height_amplitude=0.04)
    with pytest.raises(ValueError, match="ambiguous"):
        planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0, 1)], height_amplitude=0.005)
    with pytest.raises(ValueError, match="ambiguous"):
        stairs(1, 1.0, 3, 0.04, 0.2)
    assert stairs(1, 1.0, 3, 0.04, 0.2, allow_ambiguous=True).height_type is None
    with pytest.raises(ValueError, match="ambiguous"):
        arc_patch(0.1, 0.4, 1.0, 0.06)          # rise 4 cm
    with pytest.raises(ValueError, match="ambiguous"):
        arc_patch(0.05, 3.0, 1.0, 0.03)         # turns by < 10 deg
    with pytest.raises(ValueError, match="ambiguous"):
        planar_patch((math.sin(math.radians(40)), 0, math.cos(math.radians(40))),
                     (0, 0, 0.5), (0, 1, 0.5), [(1, 0.5), (0, 0.5)])


# ----------------------------------------------------------------------- bad input
SQUARE = [(1, 1), (0, 1)]


@pytest.mark.parametrize("call, field", [
    (lambda: stairs(1, 0.0, 3, 0.02, 0.2), "width"),
    (lambda: stairs(1, -1.0, 3, 0.02, 0.2), "width"),
    (lambda: stairs(1, 1.0, 0, 0.02, 0.2), "steps"),
    (lambda: stairs(1, 1.0, 2.5, 0.02, 0.2), "steps"),
    (lambda: stairs(1, 1.0, 3, 0.0, 0.2), "step_height"),
    (lambda: stairs(1, 1.0, 3, 0.02, -0.2), "step_depth"),
    (lambda: stairs(0, 1.0, 3, 0.02, 0.2), "direction"),
    (lambda: stairs(1, 1.0, 3, 0.02, 0.2, landing_depth=-1), "landing_depth"),
    (lambda: stairs(1, 1.0, 3, 0.02, 0.2, pose=np.diag([1, 1, -1, 1.0])), "pose"),
    (lambda: stairs(1, 1.0, 3, 0.02, 0.2, pose=_tilted(0.5)), "below the ground"),
    (lambda: arc_patch(0.1, 0.4, 1.0, 0.1), "cut"),
    (lambda: arc_patch(0.1, 0.4, 1.0, -0.01), "cut"),
    (lambda: arc_patch(0.0, 0.4, 1.0, 0.0), "a = "),
    (lambda: arc_patch(0.1, 0.4, 0.0, 0.08), "length"),
    (lambda: arc_patch(0.1, float("nan"), 1.0, 0.08), "b = "),
    (lambda: arc_patch(0.1, 0.4, 1.0, 0.08, resolution=0), "resolution"),
    (lambda: planar_patch((0, 0, 0), (0, 0, 0), (1, 0, 0), SQUARE), "normal"),
    (lambda: planar_patch((1, 0, 0), (0, 0, 0), (0, 1, 0), SQUARE), "vertical"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (0, 0, 0), SQUARE), "p2"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), np.zeros((0, 2))), "outline"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(2, 0)]), "outline"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(0.5, 0)]), "outline"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(0, 1), (1, 1)]),
     "self-intersecting"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (0.5, -0.5), (0, 1)]),
     "self-intersecting"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), [(1, 1), (1, 1), (0, 1)]),
     "outline"),
    (lambda: planar_patch((0, 0, 1), (0, 0, -0.1), (1, 0, -0.1), SQUARE), "below the ground"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), SQUARE, height_amplitude=-0.01),
     "height_amplitude"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), SQUARE, seed=-1), "seed"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), SQUARE,
                          sectors={"n": (0, 3)}), "Sectors.n"),
    (lambda: planar_patch((0, 0, 1), (0, 0, 0), (1, 0, 0), SQUARE, resolution=-0.02),
     "resolution"),
])
def test_bad_input_raises(call, field):
    with pytest.raises(ValueError, match=field):
        call()


def _tilted(angle):
    c, s = math.cos(angle), math.sin(angle)
    X = np.eye(4)
    X[:3, :3] = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.array(
        [[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    return X


def test_sectors_validation():
    assert Sectors(count=(2, 2)).draw_count(10.0, np.random.default_rng(0)) == 2
    with pytest.raises(ValueError, match="per_m2"):
        Sectors(per_m2=(0.0, 1.0))
    with pytest.raises(ValueError, match="count"):
        Sectors(count=(3, 2))
