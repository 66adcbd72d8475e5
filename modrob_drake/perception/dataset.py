"""Rendered surface datasets of the generator's own family (SPEC §2).

:func:`make_dataset` draws random terrain patches covering every row of the
SPEC §2 ground-truth table and every group of report Table 4, renders each
one with a D435-like camera through Drake's RenderEngineVtk (depth exact and
with the D435 noise model, RGB, render labels) and writes one ``.npz`` per
surface plus a ``manifest.json``. Reading them is :mod:`.samples`; the
evaluation (report Tables 1–2) and the calibration of the rules are
:mod:`.dataset_eval` (their names are re-exported here); the independent
evaluation family is :mod:`.family`.

Surfaces (ours; ground truth from the generator parameters, never from the
classifier's rules). Sample ``i`` takes category ``CATEGORIES[i % 12]`` — so
any 12 consecutive surfaces cover all of them — and draws everything else
from ``numpy.random.default_rng([seed, i])`` (sample i does not depend on
the others):

===============  ==============  ==========================================
category         group (U;V)     parameters (uniform in the ranges)
===============  ==============  ==========================================
horizontal       (1;1/2/3)       tilt 0–1°, height variation H = 0 /
                                 1–3 cm / 5–8 cm (eq. 14 sectors)
inclined         (1;1/2/3)       tilt 5–30°, H as above
stairs_up        (1;2/3)         h 1–3 cm / 5–10 cm, 2–4 steps
stairs_down      (1;2/3)         the same, seen from a platform at the top
arc              (2;2/3)         rise 1–3 cm / 5–12 cm, turn ≥ 12°
===============  ==============  ==========================================

Planes: width and run 0.6–1.0 m, rising along +x from the ground; height
variation by eq. (14) sectors (20–30 per m², V = 1). Stairs: width 0.6–1.0
m, step depth 0.10–0.30 m with atan(h/D) ≥ 5° (the stairs' mean incline
keeps the same margin to "horizontal" as an inclined plane); going up: 2–4
steps and a landing one step deep at the top, incline ≤ 40°; going down:
3–5 steps, no landing, incline ≤ 18° (steeper stairs going down are hidden
from a horizontal camera: a sight line at the image's lowest 29° passes
over the nosings) and a horizontal platform (its own patch, label 1001; the
stairs are then 1002) at their top that the camera stands above. Arcs (eq.
15): generatrix 0.6–1.0 m, chord 0.3–1.0 m, Cut/a 0.3–0.9, resampled until
the tangent angle turns by ≥ 12° (a 2° margin above the SPEC's 10°).

Camera (the robot's D435, optical axis horizontal): the camera approaches the
patch along its axis (the uphill / climbing direction of planes and stairs,
across the hump of an arc, from either side), at a horizontal distance of
0.5–2.0 m from the patch centre, laterally offset by up to ±0.3 of the patch
width (so it looks at the top face, never at the side walls of a ramp or the
side faces of stair boxes), turned by a yaw of ±20° and at a height of
0.20–0.30 m above the surface it stands on. For stairs going down the camera
stands on the platform near the top edge instead (:func:`_stairs_down_edge`:
close enough that the lower treads are in view). Height choice: with a horizontal
optical axis a horizontal patch at distance d is seen at a depression angle
atan(h/d), and one image row covers ≈ d²/(h·f_y) metres of ground (f_y =
216.5 px): at h = 0.1 m and d = 2 m that is 18 cm per row — a 1 m patch gets
5 rows; at h = 0.25 m it gets ~13 rows at 2 m and ~70 rows at 0.5 m. We
therefore use the upper part of the robot-camera range ~0.1–0.3 m.

Rendering: one small Drake diagram per surface (a MultibodyPlant with the
written course — the patch and a ground box, labels from
:func:`~modrob_drake.terrain.assign_render_labels` — and a SceneGraph with
the RenderEngineVtk), rendered through ``QueryObject.RenderDepthImage`` /
``RenderColorImage`` / ``RenderLabelImage`` with the camera pose set per
sample (the renderer gets :meth:`~.camera.D435Config.render_camera_info`, so
the images follow the recorded ``camera_info()`` exactly — see
:mod:`.camera`). The manifest records the measured time per surface:
measured on the shared 2-core VM, 0.21 s per surface for 600 surfaces at
424×240 (course files 17 ms, diagram 95 ms, first frame 52 ms, the rest
compressing the npz); ``bench/perception.py`` also times a re-render from
a new pose in a built diagram (11 ms for depth + RGB + labels).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from modrob_drake._io import atomic_path, atomic_write_json
from modrob_drake.perception.camera import (RENDERER_NAME, D435Config, R_WC_horizontal,
                                            ensure_renderer, make_render_cameras)
from modrob_drake.perception.geometry import d435_depth_noise
# Storage and evaluation live in their own modules; re-exported for old imports.
from modrob_drake.perception.dataset_eval import calibrate, evaluate_dataset  # noqa: F401
from modrob_drake.perception.samples import (FORMAT, list_samples, load_manifest,  # noqa: F401
                                             load_sample, sample_points)

__all__ = ["CATEGORIES", "FORMAT", "SurfaceSample", "sample_surface", "SceneRenderer",
           "make_dataset", "load_sample", "list_samples", "load_manifest", "sample_points",
           "evaluate_dataset", "calibrate", "GROUND_LABEL"]

#: (surface kind, height class) of sample i is CATEGORIES[i % len(CATEGORIES)].
CATEGORIES: tuple[tuple[str, str], ...] = (
    ("horizontal", "flat"), ("horizontal", "small"), ("horizontal", "significant"),
    ("inclined", "flat"), ("inclined", "small"), ("inclined", "significant"),
    ("stairs_up", "small"), ("stairs_up", "significant"),
    ("stairs_down", "small"), ("stairs_down", "significant"),
    ("arc", "small"), ("arc", "significant"),
)
#: Render label of the ground (Course.label_base); patch i has 1001 + i.
GROUND_LABEL = 1000

#: Parameter ranges of the surfaces (see the module docstring).
SMALL_RANGE = (0.01, 0.03)
SIG_VARIATION_RANGE = (0.05, 0.08)
SIG_STEP_RANGE = (0.05, 0.10)
SIG_RISE_RANGE = (0.05, 0.12)
HORIZONTAL_TILT_RANGE = (0.0, 1.0)
INCLINED_TILT_RANGE = (5.0, 30.0)
STAIRS_MIN_INCLINE_DEG = 5.0
STAIRS_UP_MAX_INCLINE_DEG = 40.0
STAIRS_DOWN_MAX_INCLINE_DEG = 18.0
STAIRS_DOWN_FOV_DEG = 29.0
ARC_MIN_TURN_DEG = 12.0
DISTANCE_RANGE = (0.5, 2.0)
YAW_RANGE_DEG = (-20.0, 20.0)
HEIGHT_RANGE = (0.20, 0.30)
LATERAL_FRACTION = 0.3


def _uniform(rng: np.random.Generator, lo_hi: Sequence[float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


# --------------------------------------------------------------------------
# surfaces and camera poses
# --------------------------------------------------------------------------

@dataclasses.dataclass
class SurfaceSample:
    """One drawn surface: the course to render, the camera pose, the truth.

    ``course``: a :class:`~modrob_drake.terrain.Course` (the patch, for
    "stairs down" also the platform patch, and the ground); ``target_index``:
    index of the patch under study in ``course.patches`` (its render label is
    ``course.label_of(target_index)``); ``X_WC``: (4, 4) camera pose;
    ``truth``: JSON-able ground truth (slope_type, height_type, group,
    slope_deg — NaN written as None for arcs, whose mean slope is not a
    plane's — surface_type, category, params) and the camera draw.
    """

    course: Any
    target_index: int
    X_WC: np.ndarray
    truth: dict[str, Any]


def _plane_patch(rng, height_class: str, tilt_range, seed: int):
    from modrob_drake.terrain import planar_patch
    from modrob_drake.terrain.patch import Sectors

    tilt = _uniform(rng, tilt_range)
    width = _uniform(rng, (0.6, 1.0))
    run = _uniform(rng, (0.6, 1.0))
    H = {"flat": 0.0, "small": _uniform(rng, SMALL_RANGE),
         "significant": _uniform(rng, SIG_VARIATION_RANGE)}[height_class]
    t = math.radians(tilt)
    slope_len = run / math.cos(t)
    # P1 -> P2 along -y puts the surface frame's y up the slope along +x.
    patch = planar_patch((-math.sin(t), 0.0, math.cos(t)), (0.0, width / 2, 0.0),
                         (0.0, -width / 2, 0.0), [(width, slope_len), (0.0, slope_len)],
                         height_amplitude=H, V=1.0, sectors=Sectors(per_m2=(20.0, 30.0)),
                         seed=seed)
    return patch, {"tilt_deg": tilt, "width": width, "run": run, "height_amplitude": H}, tilt


def _stairs_patch(rng, height_class: str, direction: int):
    from modrob_drake.terrain import stairs

    h_range = SMALL_RANGE if height_class == "small" else SIG_STEP_RANGE
    max_incline = STAIRS_UP_MAX_INCLINE_DEG if direction == 1 else STAIRS_DOWN_MAX_INCLINE_DEG
    if direction == -1:   # steep stairs down are invisible from a horizontal camera
        h_range = (h_range[0], min(h_range[1], 0.30 * math.tan(math.radians(max_incline))))
    h = _uniform(rng, h_range)
    d_max = min(0.30, h / math.tan(math.radians(STAIRS_MIN_INCLINE_DEG)))
    d_min = max(0.10, h / math.tan(math.radians(max_incline)))
    D = _uniform(rng, (d_min, d_max))
    width = _uniform(rng, (0.6, 1.0))
    n = int(rng.integers(2, 5)) if direction == 1 else int(rng.integers(3, 6))
    landing = D if direction == 1 else 0.0
    patch = stairs(direction, width, n, h, D, landing_depth=landing)
    return patch, {"step_height": h, "step_depth": D, "width": width, "steps": n,
                   "direction": direction}, math.degrees(math.atan2(h, D))


def _arc_patch(rng, height_class: str):
    from modrob_drake.terrain import arc_patch, arc_turn_deg

    rise = _uniform(rng, SMALL_RANGE if height_class == "small" else SIG_RISE_RANGE)
    length = _uniform(rng, (0.6, 1.0))
    for _ in range(1000):
        half_chord = 0.5 * _uniform(rng, (0.3, 1.0))
        kappa = _uniform(rng, (0.3, 0.9))
        a = rise / (1.0 - kappa)
        b = half_chord / math.sqrt(1.0 - kappa * kappa)
        cut = kappa * a
        if arc_turn_deg(a, b, cut) >= ARC_MIN_TURN_DEG:
            break
    else:  # pragma: no cover - the ranges always allow a turn of 12°
        raise RuntimeError("arc sampling: no arc with a turn ≥ 12° found")
    patch = arc_patch(a, b, length, cut, resolution=0.01)
    return patch, {"a": a, "b": b, "cut": cut, "rise": rise, "length": length,
                   "chord": 2 * half_chord, "turn_deg": arc_turn_deg(a, b, cut)}, float("nan")


def _stairs_down_edge(rng, h_c: float, n: int, h: float, D: float) -> float:
    """Horizontal distance e from a camera at h_c above the top of stairs
    down to their top edge. The lower edge of the image (depression 29°)
    meets the level of the bottom at ≈ (h_c + n·h)/tan 29° ahead, so e is at
    least what leaves ≥ 0.25 m of the stairs beyond it; the sight line over
    a nosing reaches the next tread only while e < D·(h_c/h − 1), so e stays
    below 0.6 of that (and within 0.4 m of its lowest value)."""
    t = math.tan(math.radians(STAIRS_DOWN_FOV_DEG))
    e_lo = max(0.0, (h_c + n * h) / t + 0.25 - n * D)
    e_hi = max(e_lo + 0.05, min(e_lo + 0.4, 0.6 * D * (h_c / h - 1.0)))
    return _uniform(rng, (e_lo, e_hi))


def sample_surface(seed: int, index: int) -> SurfaceSample:
    """Draw surface ``index`` of the dataset with seed ``seed`` (module docstring).

    Deterministic: the same (seed, index) gives the same patch, truth and
    camera pose. The category is ``CATEGORIES[index % 12]``.
    """
    from modrob_drake.terrain import Course, planar_patch

    for name, v in (("seed", seed), ("index", index)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name}: {v!r} must be an int ≥ 0")
    rng = np.random.default_rng([int(seed), int(index)])
    kind, height_class = CATEGORIES[int(index) % len(CATEGORIES)]
    patch_seed = int(rng.integers(0, 2**31 - 1))
    base_z = 0.0
    if kind in ("horizontal", "inclined"):
        tilt_range = HORIZONTAL_TILT_RANGE if kind == "horizontal" else INCLINED_TILT_RANGE
        patch, params, slope_deg = _plane_patch(rng, height_class, tilt_range, patch_seed)
        axis_sign = 1.0
    elif kind.startswith("stairs"):
        direction = 1 if kind == "stairs_up" else -1
        patch, params, slope_deg = _stairs_patch(rng, height_class, direction)
        axis_sign = 1.0
    else:
        patch, params, slope_deg = _arc_patch(rng, height_class)
        axis_sign = 1.0 if rng.random() < 0.5 else -1.0

    lo, hi = patch.bounds
    centre = 0.5 * (lo[:2] + hi[:2])
    width = float(hi[1] - lo[1])
    distance = _uniform(rng, DISTANCE_RANGE)
    lateral = _uniform(rng, (-LATERAL_FRACTION, LATERAL_FRACTION)) * width
    yaw = math.radians(_uniform(rng, YAW_RANGE_DEG))
    cam_height = _uniform(rng, HEIGHT_RANGE)
    if kind == "stairs_down":
        distance = float(centre[0] - lo[0]) + _stairs_down_edge(
            rng, cam_height, params["steps"], params["step_height"], params["step_depth"])
    a = np.array([axis_sign, 0.0])
    p_xy = centre - distance * a + lateral * np.array([-a[1], a[0]])

    patches, target = [patch], 0
    if kind == "stairs_down":
        top = float(params["steps"] * params["step_height"])
        base_z = top
        x0 = float(lo[0])                        # top edge of the stairs
        plat_len = max(0.3, x0 - float(p_xy[0]) + 0.5)
        w = float(params["width"])
        # P1 -> P2 along +y: the surface frame's y is -x, away from the stairs.
        platform = planar_patch((0.0, 0.0, 1.0), (x0, -w / 2, top), (x0, w / 2, top),
                                [(w, plat_len), (0.0, plat_len)])
        patches, target = [platform, patch], 1
    heading = math.atan2(a[1], a[0]) + yaw
    X_WC = np.eye(4)
    X_WC[:3, :3] = R_WC_horizontal(heading).matrix()
    X_WC[:3, 3] = [p_xy[0], p_xy[1], base_z + cam_height]
    course = Course(patches, ground=True, margin=4.0)
    truth = {
        "category": kind, "surface_type": patch.surface_type,
        "slope_type": patch.slope_type, "height_type": patch.height_type,
        "group": list(patch.group), "slope_deg": None if math.isnan(slope_deg) else slope_deg,
        "params": params, "label": course.label_of(target),
        "camera": {"distance": distance, "lateral": lateral, "yaw_deg": math.degrees(yaw),
                   "height": cam_height, "base_z": base_z, "heading_deg": math.degrees(heading)},
    }
    if truth["slope_type"] is None or truth["height_type"] is None:  # pragma: no cover
        raise RuntimeError(f"sample {index}: drew an ambiguous surface {params}")
    return SurfaceSample(course=course, target_index=target, X_WC=X_WC, truth=truth)


# --------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------

class SceneRenderer:
    """A Drake diagram (MultibodyPlant + SceneGraph + RenderEngineVtk) of one
    written course, rendering the D435 from any pose.

    ``course_dir``: a folder written by ``Course.write`` (model.sdf +
    course.json); the patches get their render labels
    (:func:`~modrob_drake.terrain.assign_render_labels`). :meth:`render`
    returns (depth (H, W) float32 z-depth in Drake's convention, rgb (H, W, 3)
    uint8, label (H, W) int16) for a camera pose X_WC.
    """

    def __init__(self, course_dir: str | os.PathLike, config: D435Config | None = None) -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        from modrob_drake.terrain import assign_render_labels, load_sidecar

        self.config = D435Config() if config is None else config
        course_dir = Path(course_dir)
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        ensure_renderer(scene_graph)
        Parser(plant).AddModels(str(course_dir / "model.sdf"))
        assign_render_labels(plant, scene_graph, load_sidecar(course_dir))
        plant.Finalize()
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._sg = scene_graph
        self._sg_context = scene_graph.GetMyContextFromRoot(self._context)
        self._color, self._depth = make_render_cameras(self.config, RENDERER_NAME)
        self.camera_info = self.config.camera_info()

    def render(self, X_WC: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Render depth, RGB and labels from the camera pose ``X_WC``
        (``RigidTransform`` or (4, 4))."""
        from pydrake.math import RigidTransform

        X = X_WC if isinstance(X_WC, RigidTransform) else RigidTransform(np.asarray(X_WC))
        query = self._sg.get_query_output_port().Eval(self._sg_context)
        frame = self._sg.world_frame_id()
        depth = np.array(query.RenderDepthImage(self._depth, frame, X).data)[:, :, 0]
        rgb = np.array(query.RenderColorImage(self._color, frame, X).data)[:, :, :3]
        label = np.array(query.RenderLabelImage(self._color, frame, X).data)[:, :, 0]
        return depth.astype(np.float32), rgb.astype(np.uint8), label.astype(np.int16)


def _intrinsics(config: D435Config) -> np.ndarray:
    info = config.camera_info()
    return np.array([info.width(), info.height(), info.focal_x(), info.focal_y(),
                     info.center_x(), info.center_y()], dtype=np.float64)


def _render_sample(sample: SurfaceSample, config: D435Config, work: Path
                   ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    t0 = time.perf_counter()
    course_dir = work / "course"
    sample.course.write(course_dir)
    t1 = time.perf_counter()
    renderer = SceneRenderer(course_dir, config)
    t2 = time.perf_counter()
    depth, rgb, label = renderer.render(sample.X_WC)
    t3 = time.perf_counter()
    shutil.rmtree(course_dir, ignore_errors=True)
    return ({"depth": depth, "rgb": rgb, "label": label},
            {"write_s": t1 - t0, "build_s": t2 - t1, "render_s": t3 - t2})


def _check_resolution(resolution: Any) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution: {resolution!r} must be (width, height)") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ValueError(f"resolution: {resolution!r} must be (width, height) in [16, 4096]")
    return w, h


def _check_count(name: str, value: Any, minimum: int) -> None:
    """ValueError unless ``value`` is an int (not a bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}: {value!r} must be an int ≥ {minimum}")


def make_dataset(out_dir: str | os.PathLike, *, surfaces: int, seed: int,
                 resolution: Sequence[int] = (424, 240), progress: bool = True,
                 start: int = 0, force: bool = False) -> dict[str, Any]:
    """Render a seeded dataset of ``surfaces`` surfaces into ``out_dir`` (SPEC §2).

    Per surface ``surface_XXXXX.npz`` with ``depth`` (exact z-depth, float32,
    Drake's convention: 0 too close, +inf too far / sky), ``depth_noisy``
    (the D435 noise model of :class:`~.camera.D435Config`, drawn from
    ``default_rng([seed, i, 1])``; every invalid pixel 0), ``rgb`` (uint8),
    ``label`` (int16 render labels: ground 1000, patches 1001+, sky 32766),
    ``intrinsics`` (W, H, f_x, f_y, c_x, c_y), ``X_WC`` (4×4), ``target_label``
    and ``truth`` (JSON text: slope_type, height_type, group, slope_deg, ...,
    see :class:`SurfaceSample`). Sample ``i`` is ``sample_surface(seed,
    start + i)``. ``manifest.json`` lists the surfaces, the configuration
    and the measured rendering times.

    All files are written into a staging folder whose files replace
    ``out_dir``'s only when every surface is done
    (:func:`modrob_drake.outdir.staged_dir`), so an exception (or Ctrl-C)
    leaves ``out_dir`` as it was and no half-written dataset behind; a folder
    holding files modrob did not write is refused unless ``force``.
    Returns the manifest.
    """
    _check_count("surfaces", surfaces, 1)
    _check_count("seed", seed, 0)
    _check_count("start", start, 0)
    w, h = _check_resolution(resolution)
    config = D435Config(width=w, height=h, seed=int(seed))
    from ..outdir import staged_dir

    from .._progress import progress_bar

    entries, times = [], []
    t_all = time.perf_counter()
    with staged_dir(out_dir, own=DATASET_OUTPUTS, force=force,
                    command="perception dataset") as tmp:
        work = tmp / ".work"
        work.mkdir()
        for k in progress_bar(range(int(surfaces)), desc="render", enabled=progress):
            i = int(start) + k
            sample = sample_surface(int(seed), i)
            images, t = _render_sample(sample, config, work)
            rng = np.random.default_rng([int(seed), i, 1])
            noisy = d435_depth_noise(images["depth"], rng, **config.noise_kwargs())
            name = f"surface_{i:05d}.npz"
            label_id = int(sample.truth["label"])
            with atomic_path(tmp / name) as p:
                with open(p, "wb") as f:
                    np.savez_compressed(
                        f, depth=images["depth"], depth_noisy=noisy, rgb=images["rgb"],
                        label=images["label"], intrinsics=_intrinsics(config),
                        X_WC=sample.X_WC, target_label=np.int32(label_id),
                        truth=np.array(json.dumps(sample.truth)))
            times.append(t)
            visible = int(np.sum(images["label"] == label_id))
            entries.append({"file": name, "index": i, "slope_type": sample.truth["slope_type"],
                            "height_type": sample.truth["height_type"],
                            "group": sample.truth["group"],
                            "category": sample.truth["category"],
                            "slope_deg": sample.truth["slope_deg"], "label": label_id,
                            "visible_pixels": visible})
        shutil.rmtree(work, ignore_errors=True)
        render = np.array([t["render_s"] for t in times])
        per_surface = np.array([sum(t.values()) for t in times])
        manifest = {
            "format": FORMAT, "seed": int(seed), "start": int(start),
            "n_surfaces": int(surfaces), "resolution": [w, h],
            "camera": dataclasses.asdict(config), "intrinsics": _intrinsics(config).tolist(),
            "ranges": {"distance_m": DISTANCE_RANGE, "yaw_deg": YAW_RANGE_DEG,
                       "camera_height_m": HEIGHT_RANGE, "lateral_fraction": LATERAL_FRACTION},
            "timing": {
                "total_s": time.perf_counter() - t_all,
                "per_surface_mean_s": float(per_surface.mean()),
                "render_first_frame_mean_s": float(render.mean()),
                "write_course_mean_s": float(np.mean([t["write_s"] for t in times])),
                "build_diagram_mean_s": float(np.mean([t["build_s"] for t in times])),
            },
            "surfaces": entries,
        }
        atomic_write_json(tmp / "manifest.json", manifest)
    return manifest


#: Names a dataset folder holds (its own outputs).
DATASET_OUTPUTS = ("surface_*.npz", "manifest.json")
