"""Rendered surface datasets, their evaluation and the calibration of the rules (SPEC §2).

:func:`make_dataset` draws random terrain patches covering every row of the
SPEC §2 ground-truth table and every group of report Table 4, renders each
one with a D435-like camera through Drake's RenderEngineVtk (depth exact and
with the D435 noise model, RGB, render labels) and writes one ``.npz`` per
surface plus a ``manifest.json``. :func:`evaluate_dataset` runs the
classifier on a dataset and scores it as report Tables 1–2 do
(:func:`~.evaluation.evaluate`); :func:`calibrate` fits the decision
thresholds on a calibration set (generated with a seed other than the
evaluation set's, SPEC §2: never on the evaluation set).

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
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from modrob_drake._io import atomic_path, atomic_write_json
from modrob_drake.perception.camera import (RENDERER_NAME, D435Config, R_WC_horizontal,
                                            ensure_renderer, make_render_cameras)
from modrob_drake.perception.geometry import d435_depth_noise, points_from_depth
from modrob_drake.perception.surface import (HEIGHT_TYPES, SLOPE_TYPES, calibrate_rules,
                                             estimate_surface, load_rules, save_rules,
                                             surface_features)

__all__ = ["CATEGORIES", "FORMAT", "SurfaceSample", "sample_surface", "SceneRenderer",
           "make_dataset", "load_sample", "list_samples", "load_manifest", "sample_points",
           "evaluate_dataset", "calibrate", "GROUND_LABEL"]

FORMAT = "modrob_drake.perception.dataset/1"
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


def make_dataset(out_dir: str | os.PathLike, *, surfaces: int, seed: int,
                 resolution: Sequence[int] = (424, 240), progress: bool = True,
                 start: int = 0) -> dict[str, Any]:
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

    All files are written into a temporary sibling folder that replaces
    ``out_dir`` only when every surface is done, so an exception (or Ctrl-C)
    leaves ``out_dir`` as it was and no half-written dataset behind.
    Returns the manifest.
    """
    if isinstance(surfaces, bool) or not isinstance(surfaces, (int, np.integer)) or surfaces < 1:
        raise ValueError(f"surfaces: {surfaces!r} must be an int ≥ 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: {seed!r} must be an int ≥ 0")
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or start < 0:
        raise ValueError(f"start: {start!r} must be an int ≥ 0")
    w, h = _check_resolution(resolution)
    config = D435Config(width=w, height=h, seed=int(seed))
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    os.chmod(tmp, 0o755)
    from tqdm.auto import tqdm

    entries, times = [], []
    t_all = time.perf_counter()
    try:
        work = tmp / ".work"
        work.mkdir()
        for k in tqdm(range(int(surfaces)), desc="render", disable=not progress):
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
        _replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def _replace_dir(tmp: Path, target: Path) -> None:
    """Move ``tmp`` to ``target``; an existing ``target`` is moved aside first
    and deleted after the swap (put back if the swap fails)."""
    try:
        os.replace(tmp, target)
        return
    except OSError:
        if not target.exists():
            raise
    trash = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
    os.replace(target, trash / "old")
    try:
        os.replace(tmp, target)
    except BaseException:
        os.replace(trash / "old", target)
        shutil.rmtree(trash, ignore_errors=True)
        raise
    shutil.rmtree(trash, ignore_errors=True)


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------

def load_manifest(data_dir: str | os.PathLike) -> dict[str, Any]:
    """The ``manifest.json`` of a dataset (ValueError if it is missing)."""
    path = Path(data_dir) / "manifest.json"
    if not path.is_file():
        raise ValueError(f"data_dir: {str(data_dir)!r} holds no manifest.json (not a dataset "
                         "written by make_dataset)")
    return json.loads(path.read_text(encoding="utf-8"))


def list_samples(data_dir: str | os.PathLike) -> list[Path]:
    """The surface files of a dataset, in manifest order."""
    m = load_manifest(data_dir)
    return [Path(data_dir) / e["file"] for e in m["surfaces"]]


def load_sample(path: str | os.PathLike) -> dict[str, Any]:
    """One surface: arrays, ``truth`` (dict), ``camera_info`` (CameraInfo) and
    ``X_WC`` (4×4)."""
    from pydrake.systems.sensors import CameraInfo

    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    out["truth"] = json.loads(str(out["truth"]))
    w, h, fx, fy, cx, cy = out["intrinsics"]
    out["camera_info"] = CameraInfo(int(w), int(h), fx, fy, cx, cy)
    out["target_label"] = int(out["target_label"])
    return out


def sample_points(sample: Mapping[str, Any], *, model: str = "pinhole", noisy: bool = True,
                  mask: np.ndarray | None = None) -> np.ndarray:
    """World points of the surface under study (report eq. 1–2): the depth
    image (noisy or exact) back-projected through ``mask`` (default: the
    label image's target patch)."""
    depth = sample["depth_noisy"] if noisy else sample["depth"]
    if mask is None:
        mask = sample["label"] == sample["target_label"]
    return points_from_depth(depth, sample["camera_info"], sample["X_WC"], model=model,
                             mask=mask)


# --------------------------------------------------------------------------
# evaluation and calibration
# --------------------------------------------------------------------------

_MODELS = ("pinhole", "report")
_MASKS = ("label", "net")


def _wrong(true: str, classes: Sequence[str]) -> str:
    return classes[(classes.index(true) + 1) % len(classes)]


def evaluate_dataset(data_dir: str | os.PathLike, *, model: str = "pinhole",
                     mask: str = "label", noisy: bool = True, rules: Any = None,
                     json_out: str | os.PathLike | None = None,
                     plots_dir: str | os.PathLike | None = None,
                     segnet: Any = None, K: int = 10, progress: bool = False) -> dict:
    """Classify every surface of a dataset and score it (report Tables 1–2, eq. 10–12).

    ``model``: back-projection, "pinhole" (exact, SPEC §2 default) or
    "report" (eq. 1–2 angle-linear, with z-depth); ``mask``: "label" (the
    label image's target patch) or "net" (the segmentation net, ``segnet`` =
    a model or a weights path, default ``out/perception/segnet.pt``);
    ``noisy``: use the D435-noise depth; ``rules``: as
    :func:`~.surface.load_rules`.

    A frame the classifier cannot handle (too few points, degenerate) is
    scored wrong in both groupings (its prediction is the class after the
    true one) and counted in ``n_failed``. Returns the dict of
    :func:`~.evaluation.evaluate` (``both_correct``, ``slope_only``,
    ``height_only``, ``neither``, ``slope``, ``height``, ``slope_error_deg``,
    ``n_surfaces``) plus ``n_failed``, ``slope_error_by_category``,
    ``by_category`` (both-correct share per category), ``timing_ms``
    (geometric pipeline per frame: median, p95) and ``config``; written as
    JSON to ``json_out`` and as PNG plots (confusion matrices, the Fig. 2-like
    bars beside the report's) into ``plots_dir`` when given.
    """
    from modrob_drake.perception.evaluation import evaluate, plot_confusion, plot_table2_bars

    if model not in _MODELS:
        raise ValueError(f"model: {model!r} is not one of {_MODELS}")
    if mask not in _MASKS:
        raise ValueError(f"mask: {mask!r} is not one of {_MASKS}")
    r = load_rules(rules)
    files = list_samples(data_dir)
    if not files:
        raise ValueError(f"data_dir: {str(data_dir)!r} holds no surfaces")
    net = None
    if mask == "net":
        from modrob_drake.perception import segnet as sn
        net = sn.load_segnet(segnet if segnet is not None else sn.DEFAULT_WEIGHTS) \
            if not isinstance(segnet, sn.SegNet) else segnet
    from tqdm.auto import tqdm

    ts, ps, th, ph, err, cats, times, failed, ious = [], [], [], [], [], [], [], 0, []
    for f in tqdm(files, desc="eval", disable=not progress):
        s = load_sample(f)
        t = s["truth"]
        m = None
        if net is not None:
            from modrob_drake.perception import segnet as sn
            m = sn.segment(net, s["rgb"], s["depth_noisy"] if noisy else s["depth"])
            gt = s["label"] == s["target_label"]
            union = int(np.sum(m | gt))
            ious.append(float(np.sum(m & gt)) / union if union else 1.0)
        t0 = time.perf_counter()
        try:
            P = sample_points(s, model=model, noisy=noisy, mask=m)
            est = estimate_surface(P, K=K, rules=r)
            pred = (est.slope_type, est.height_type)
            e = (est.slope_deg - t["slope_deg"]) if t["slope_deg"] is not None else float("nan")
        except ValueError:
            failed += 1
            pred = (_wrong(t["slope_type"], SLOPE_TYPES), _wrong(t["height_type"], HEIGHT_TYPES))
            e = float("nan")
        times.append(time.perf_counter() - t0)
        ts.append(t["slope_type"])
        th.append(t["height_type"])
        ps.append(pred[0])
        ph.append(pred[1])
        err.append(e)
        cats.append(t["category"])
    res = evaluate(ts, ps, th, ph, slope_err_deg=err)
    cats_a, err_a = np.array(cats), np.abs(np.array(err, dtype=float))
    ok = (np.array(ts) == np.array(ps)) & (np.array(th) == np.array(ph))
    res["n_failed"] = failed
    res["by_category"] = {c: {"n": int(np.sum(cats_a == c)),
                              "both_correct": float(np.mean(ok[cats_a == c]))}
                          for c in dict.fromkeys(cats)}
    res["slope_error_by_category"] = {
        c: ({"median": float(np.median(e)), "p95": float(np.percentile(e, 95))}
            if (e := err_a[(cats_a == c) & np.isfinite(err_a)]).size else None)
        for c in dict.fromkeys(cats)}
    ms = 1e3 * np.array(times)
    res["timing_ms"] = {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95))}
    if ious:
        res["segnet_iou"] = {"mean": float(np.mean(ious)), "median": float(np.median(ious))}
    res["config"] = {"data_dir": str(data_dir), "model": model, "mask": mask, "noisy": noisy,
                     "K": K, "rules_calibration": r.get("calibration")}
    if json_out is not None:
        atomic_write_json(json_out, res)
    if plots_dir is not None:
        plots_dir = Path(plots_dir)
        tag = f"{model}_{mask}{'_noisy' if noisy else ''}"
        plot_confusion(res, plots_dir / f"confusion_slope_{tag}.png", grouping="slope")
        plot_confusion(res, plots_dir / f"confusion_height_{tag}.png", grouping="height")
        plot_table2_bars(res, plots_dir / f"table2_{tag}.png")
    return res


def calibrate(data_dir: str | os.PathLike, out_rules: str | os.PathLike | None = None, *,
              model: str = "pinhole", noisy: bool = True, base_rules: Any = None,
              K: int = 10, progress: bool = False) -> dict:
    """Fit the thresholds of :func:`~.surface.classify` on a calibration set
    (SPEC §2: generated with a seed other than the evaluation set's).

    Features come from the noisy depth (``noisy``) through the label masks;
    frames the features cannot be computed for are skipped (counted).
    The result (:func:`~.surface.calibrate_rules`) records in its
    ``calibration`` entry the dataset's seed, size and folder name, and is
    written to ``out_rules`` (default: the package's ``rules_default.json``).
    """
    if model not in _MODELS:
        raise ValueError(f"model: {model!r} is not one of {_MODELS}")
    base = load_rules(base_rules)
    man = load_manifest(data_dir)
    from tqdm.auto import tqdm

    feats, labels, skipped = [], [], 0
    for f in tqdm(list_samples(data_dir), desc="features", disable=not progress):
        s = load_sample(f)
        try:
            fe, _ = surface_features(sample_points(s, model=model, noisy=noisy), K, rules=base)
        except ValueError:
            skipped += 1
            continue
        feats.append(fe)
        labels.append((s["truth"]["slope_type"], s["truth"]["height_type"]))
    if not feats:
        raise ValueError(f"data_dir: no usable surface in {str(data_dir)!r}")
    rules = calibrate_rules(feats, labels, base_rules=base)
    rules["description"] = (
        "Decision thresholds of modrob_drake.perception.surface.classify (SPEC section 2, "
        "stage 3), fitted by modrob_drake.perception.dataset.calibrate on a rendered "
        "calibration set (D435 noise model, label masks); never on an evaluation set.")
    rules["calibration"].update({"seed": man["seed"], "set_size": man["n_surfaces"],
                                 "skipped": skipped, "model": model, "noisy": noisy,
                                 "resolution": man["resolution"],
                                 "dataset": Path(data_dir).name})
    if out_rules is None:
        out_rules = Path(__file__).with_name("rules_default.json")
    save_rules(rules, out_rules)
    from modrob_drake.perception import rules as _rules
    _rules._default_rules_text.cache_clear()     # load_rules(None) sees the new file
    return rules
