"""A 0.1 m module dropped onto every preset rests on the surface, not through it.

The module is a free 0.3 kg box with compliant hydroelastic contact (the
course is rigid hydroelastic), simulated 1 s with SAP at dt = 2 ms.
"""

import math
import time

import numpy as np
import pytest
from scipy.ndimage import maximum_filter, minimum_filter, uniform_filter

from modrob_drake.terrain import PRESETS, preset
from modrob_drake.terrain.preview import height_map

from pydrake.geometry import (AddCompliantHydroelasticProperties,  # noqa: E402
                              AddContactMaterial, Box, ProximityProperties)
from pydrake.math import RigidTransform  # noqa: E402
from pydrake.multibody.parsing import Parser  # noqa: E402
from pydrake.multibody.plant import (AddMultibodyPlant, CoulombFriction,  # noqa: E402
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import SpatialInertia  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

SIZE = 0.1


def spots(name, course):
    """[(x, y, expected surface height or None)] where the box lands.

    Expected heights are known from the generator parameters, not from the
    course's own height query. For the rough presets: a level spot (footprint
    flat within 2 mm; with point contact the box would stand on the mesh's
    convex hull instead, ~H higher) and the highest peak (expected None: the
    box tilts on a bump; it must end between the lowest and highest surface
    under it).
    """
    p = course.patches
    lo = [q.bounds[0, 0] for q in p]
    if name == "flat":
        return [(2.0, 0.0, 0.0)]
    if name == "incline_10":
        return [(lo[1] + 0.75, 0.0, 1.0 * math.tan(math.radians(10)))]
    if name == "incline_20":
        return [(lo[1] + 0.75, 0.0, 0.8 * math.tan(math.radians(20)))]
    if name == "arc_hump_small":
        return [(0.5 * (lo[0] + p[0].bounds[1, 0]), 0.0, 0.1 - 0.08)]
    if name == "arc_hump_large":
        return [(0.5 * (lo[0] + p[0].bounds[1, 0]), 0.0, 0.2 - 0.14)]
    if name == "stairs_up_small":
        return [(lo[0] + 2.5 * 0.2, 0.0, 2 * 0.02)]       # on tread 2
    if name == "stairs_up_large":
        return [(lo[0] + 2.5 * 0.2, 0.0, 2 * 0.06)]
    if name == "stairs_down":
        return [(lo[0] + 1.0 + 1.5 * 0.2, 0.0, 2 * 0.06)]  # tread 1 after the top landing
    if name == "mixed":
        return [(lo[2] + 3 * 0.2 + 0.2, 0.0, 3 * 0.02)]    # landing between the stairs
    if name == "mixed_large":
        return [(lo[0] + 0.5, 0.0, 3 * 0.06),               # the top landing
                (lo[0] + 1.0 + 1.5 * 0.2, 0.0, 2 * 0.06)]   # tread 1 of the 6 cm stairs
    xs, ys, Z = height_map(course, 0.01)
    k = int(SIZE / 0.01) + 1
    level = (maximum_filter(Z, k) - minimum_filter(Z, k)) < 0.002
    inner = (xs[None, :] > lo[0] + 0.1) & (xs[None, :] < p[0].bounds[1, 0] - 0.1) & \
        (np.abs(ys[:, None]) < 0.4)
    mean = np.where(level & inner, uniform_filter(Z, k), -1.0)
    iy, ix = np.unravel_index(np.argmax(mean), mean.shape)
    jy, jx = np.unravel_index(np.argmax(np.where(inner, Z, -1.0)), Z.shape)
    return [(float(xs[ix]), float(ys[iy]), float(mean[iy, ix])),
            (float(xs[jx]), float(ys[jy]), None)]


def drop(sdf, x, y, z_surface):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.002, discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback"), builder)
    Parser(plant).AddModels(str(sdf))
    body = plant.AddRigidBody("module", plant.AddModelInstance("module"),
                              SpatialInertia.SolidBoxWithMass(0.3, SIZE, SIZE, SIZE))
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(0.05, 2e6, props)
    AddContactMaterial(dissipation=5.0, friction=CoulombFriction(0.8, 0.8), properties=props)
    plant.RegisterCollisionGeometry(body, RigidTransform(), Box(SIZE, SIZE, SIZE), "module",
                                    props)
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.SetFreeBodyPose(context, body, RigidTransform([x, y, z_surface + 0.05 + SIZE / 2]))
    simulator.AdvanceTo(1.0)
    X = plant.EvalBodyPoseInWorld(context, body)
    v = plant.EvalBodySpatialVelocityInWorld(context, body).translational()
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)]) * SIZE / 2
    world = corners @ X.rotation().matrix().T + X.translation()
    return world, np.linalg.norm(v)


@pytest.mark.parametrize("name", PRESETS)
def test_module_rests_on_surface(name, tmp_path):
    t0 = time.perf_counter()
    course = preset(name)
    t_gen = time.perf_counter() - t0
    sdf = course.write(tmp_path / name)
    print(f"\n{name}: generated in {t_gen * 1e3:.1f} ms, triangles per patch "
          f"{[p.triangle_count for p in course.patches]}")
    for x, y, expected in spots(name, course):
        if expected is not None and not name.startswith("rough"):
            assert course.height_at(x, y)[0] == pytest.approx(expected, abs=1e-9)
        start = expected if expected is not None else float(course.height_at(x, y)[0])
        corners, speed = drop(sdf, x, y, start)
        bottom = np.sort(corners[:, 2])[:4]
        assert speed < 1e-2, f"still moving at {speed:.3g} m/s"
        # Not through the surface anywhere under the box.
        under = course.height_at(corners[:, 0], corners[:, 1])
        assert (corners[:, 2] >= under - 3e-3).all()
        if expected is not None:
            assert np.abs(bottom - expected).max() < 3e-3, (bottom, expected)
        else:
            lo, hi = corners[:, :2].min(axis=0), corners[:, :2].max(axis=0)
            gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 11), np.linspace(lo[1], hi[1], 11))
            foot = course.height_at(gx.ravel(), gy.ravel())
            assert foot.min() - 3e-3 <= bottom.min() <= foot.max() + 3e-3
