"""An independent evaluation family of surfaces (issue 15; SPEC §2 ground truth).

The dataset generator (:mod:`.dataset`) renders the project's terrain
generators through Drake's RenderEngineVtk; the rules are calibrated on it.
This module makes surfaces the calibration never sees, by *different code*:
analytic height fields z = f(a, b) over a rectangular footprint, ray-cast in
numpy through the same pinhole camera (:class:`~.camera.D435Config`
intrinsics) and given the same D435 noise model
(:func:`~.geometry.d435_depth_noise`). Its files have the format of
:func:`~.dataset.make_dataset` (``rgb`` is black: the family is for the
label-mask evaluation, not for the segmentation net), so
:func:`~.dataset_eval.evaluate_dataset` and :func:`~.dataset_eval.calibrate`
read it unchanged.

Sample ``i`` takes category ``FAMILY_CATEGORIES[i % 12]`` and draws the rest
from ``numpy.random.default_rng([seed, i, 15])``. Ground truth from the SPEC
§2 table, with margins inside each class (heights: small 1.2–2.8 cm,
significant ≥ 5.5 cm; tilts: horizontal ≤ 1°, inclined 6°–30°; arcs turn
≥ 12°):

=================  =========  ==================================================
category           truth      surface
=================  =========  ==================================================
far_horizontal     (1;1)      plane, tilt ≤ 1°, 1–2 m footprint, 1.5–3 m away
far_inclined       (1;1)      plane, tilt 6–30°, same
blocks_horizontal  (1;2/3)    floor with 2–6 raised *and* lowered rectangular
                              blocks (peak |offset| H along the normal; one
                              block at exactly ±H, the others 0.6–1 H), the
                              blocks covering ≤ 35 % of the floor
blocks_inclined    (1;2/3)    the same on a ramp of 6–30°
bumps_inclined     (1;2/3)    ramp of 6–30° carrying smooth Gaussian bumps and
                              dips normalised to peak |offset| H
stairs_angle       (1;2/3)    3–6 steps of h, step depth with incline 6–35°,
                              seen at a yaw of 20–45° to their axis
arc                (2;2/3)    a circular hump of rise 1.2–2.8 / 5.5–12 cm
=================  =========  ==================================================

(blocks and arcs: one entry per height class; 12 categories in all.) Views:
the camera stands 0.3–2.5 m (far planes 1.5–3 m) from the footprint's centre
horizontally, 0.18–0.35 m above the surface's base, laterally offset by up to
±0.3 of the width, yawed by ±20° (stairs 20–45°), and rolled by ±8° and
pitched by −12°…+4° (the robot's motion); a quarter of the views have a
vertical post between camera and patch (partly occluded); near views see
only part of the patch (clipped). A view that does not show what its truth
describes (:func:`view_ok`) is redrawn, at most 50 times.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from typing import Any, Callable

import numpy as np

from modrob_drake._io import atomic_path, atomic_write_json
from modrob_drake.perception.camera import D435Config, R_WC_horizontal
from modrob_drake.perception.geometry import d435_depth_noise
from modrob_drake.perception.samples import FORMAT

__all__ = ["FAMILY_CATEGORIES", "FAMILIES", "FamilySurface", "draw_family_surface",
           "cast_depth", "view_ok", "make_family_dataset", "issue_cases"]

#: ``modrob perception dataset --family NAME``: the generator's own family
#: (:func:`~.dataset.make_dataset`) or this module's.
FAMILIES = ("dataset", "independent")
FAMILY_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("far_horizontal", "flat"), ("far_inclined", "flat"),
    ("blocks_horizontal", "small"), ("blocks_horizontal", "significant"),
    ("blocks_inclined", "small"), ("blocks_inclined", "significant"),
    ("bumps_inclined", "small"), ("bumps_inclined", "significant"),
    ("stairs_angle", "small"), ("stairs_angle", "significant"),
    ("arc", "small"), ("arc", "significant"),
)
SMALL = (0.012, 0.028)
SIGNIFICANT = (0.055, 0.09)
TARGET_LABEL = 1001
OTHER_LABEL = 1000
MIN_VISIBLE = 300


@dataclasses.dataclass
class FamilySurface:
    """One drawn surface: height field ``f(a, b)`` [m, world z] over the
    footprint a ∈ [0, length], |b| ≤ width/2 of a frame at ``origin`` (x, y)
    turned by ``heading`` about z, the bounds of f, an optional post
    (x, y, half-size), the camera pose ``X_WC`` (4×4) and the ``truth``."""

    f: Callable[[np.ndarray, np.ndarray], np.ndarray]
    length: float
    width: float
    origin: np.ndarray
    heading: float
    z_range: tuple[float, float]
    post: tuple[float, float, float] | None
    X_WC: np.ndarray
    truth: dict[str, Any]
    relief: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _plane(tilt_deg: float) -> Callable:
    g = math.tan(math.radians(tilt_deg))
    return lambda a, b: g * a


def _blocks(rng, base: Callable, tilt_deg: float, H: float, length: float, width: float):
    """2–6 rectangular blocks, raised and lowered, covering ≤ 35 % (perpendicular
    offsets; one at exactly H)."""
    for _ in range(200):
        k = int(rng.integers(2, 7))
        rects = []
        for _ in range(k):
            sa, sb = _u(rng, (0.08, 0.3)) * length, _u(rng, (0.08, 0.3)) * width
            a0, b0 = _u(rng, (0.0, length - sa)), _u(rng, (-width / 2, width / 2 - sb))
            rects.append((a0, a0 + sa, b0, b0 + sb))
        if sum((r[1] - r[0]) * (r[3] - r[2]) for r in rects) <= 0.35 * length * width:
            break
    signs = np.resize([1.0, -1.0], k)
    rng.shuffle(signs)
    amps = signs * np.concatenate(([1.0], rng.uniform(0.6, 1.0, k - 1)))
    return (_block_field(base, rects, amps * H, tilt_deg),
            {"blocks": [list(r) for r in rects], "amplitudes": (amps * H).tolist()})


def _block_field(base: Callable, rects, offsets, tilt_deg: float) -> Callable:
    """base + rectangular blocks (a0, a1, b0, b1) offset by ``offsets`` [m]
    along the normal of a plane tilted by ``tilt_deg`` (overlaps: the larger)."""
    vert = 1.0 / math.cos(math.radians(tilt_deg))

    def f(a, b):
        z = base(a, b)
        off = np.zeros_like(z)
        for (a0, a1, b0, b1), o in zip(rects, offsets):
            inside = (a >= a0) & (a < a1) & (b >= b0) & (b < b1)
            off = np.where(inside & (abs(o) > np.abs(off)), o, off)
        return z + off * vert
    return f


def _bumps(rng, base: Callable, tilt_deg: float, H: float, length: float, width: float):
    """4–10 Gaussian bumps and dips (σ 5–15 cm), normalised to peak |offset| H."""
    k = int(rng.integers(4, 11))
    c = np.column_stack((rng.uniform(0, length, k), rng.uniform(-width / 2, width / 2, k)))
    sig = rng.uniform(0.05, 0.15, k)
    sgn = rng.choice([-1.0, 1.0], k)

    def raw(a, b):
        out = np.zeros(np.broadcast(a, b).shape)
        for (ca, cb), s, g in zip(c, sig, sgn):
            out = out + g * np.exp(-((a - ca) ** 2 + (b - cb) ** 2) / (2 * s * s))
        return out
    ga, gb = np.meshgrid(np.linspace(0, length, 200), np.linspace(-width / 2, width / 2, 200))
    scale = H / float(np.abs(raw(ga, gb)).max()) / math.cos(math.radians(tilt_deg))
    return (lambda a, b: base(a, b) + scale * raw(a, b)), {"bumps": int(k)}


def _stairs(rng, height_class: str):
    h = _u(rng, SMALL if height_class == "small" else (0.055, 0.10))
    d_hi = min(0.35, h / math.tan(math.radians(6.0)))
    d_lo = min(max(0.08, h / math.tan(math.radians(35.0))), d_hi)
    D = _u(rng, (d_lo, d_hi))
    n = int(rng.integers(3, 7))
    f = (lambda a, b: h * np.minimum(np.floor(a / D), n - 1))
    return f, n * D, {"step_height": h, "step_depth": D, "steps": n}, \
        math.degrees(math.atan2(h, D)), (0.0, (n - 1) * h)


def _arc(rng, height_class: str):
    rise = _u(rng, SMALL if height_class == "small" else (0.055, 0.12))
    for _ in range(1000):
        chord = _u(rng, (0.25, 1.0))
        R = (chord * chord / 4 + rise * rise) / (2 * rise)
        turn = 2 * math.degrees(math.asin(min(1.0, chord / (2 * R))))
        if turn >= 12.0:
            break
    f = (lambda a, b: np.sqrt(np.maximum(R * R - (a - chord / 2) ** 2, 0.0)) - (R - rise))
    return f, chord, {"rise": rise, "chord": chord, "radius": R, "turn_deg": turn}


def _camera(centre: np.ndarray, axis_heading: float, distance: float, lateral: float,
            yaw: float, height: float, roll: float, pitch: float) -> np.ndarray:
    a = np.array([math.cos(axis_heading), math.sin(axis_heading)])
    p = centre - distance * a + lateral * np.array([-a[1], a[0]])
    R_WC = R_WC_horizontal(axis_heading + yaw).matrix()
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    R_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1.0]])        # about the optical axis
    R_pitch = np.array([[1.0, 0, 0], [0, cp, -sp], [0, sp, cp]])       # about C_x: > 0 looks down
    X = np.eye(4)
    X[:3, :3] = R_WC @ R_pitch @ R_roll
    X[:3, 3] = [p[0], p[1], height]
    return X


def draw_family_surface(seed: int, index: int, *, view_attempt: int = 0) -> FamilySurface:
    """Surface ``index`` of the independent family with seed ``seed`` (module
    docstring); deterministic. ``view_attempt`` k > 0 redraws only the view."""
    for name, v in (("seed", seed), ("index", index)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name}: {v!r} must be an int ≥ 0")
    rng = np.random.default_rng([int(seed), int(index), 15])
    kind, height_class = FAMILY_CATEGORIES[int(index) % len(FAMILY_CATEGORIES)]
    H = {"flat": 0.0, "small": _u(rng, SMALL), "significant": _u(rng, SIGNIFICANT)}[height_class]
    far = kind.startswith("far_")
    length = _u(rng, (1.0, 2.0) if far else (0.6, 1.0))
    width = _u(rng, (1.0, 2.0) if far else (0.6, 1.0))
    params: dict[str, Any] = {"height_amplitude": H}
    if kind.startswith("stairs"):
        f, length, extra, slope, zr = _stairs(rng, height_class)
        slope_type = "inclined"
        params.update(extra)
        H = extra["step_height"]
    elif kind == "arc":
        f, length, extra = _arc(rng, height_class)
        slope, slope_type, zr = float("nan"), "variable", (0.0, extra["rise"])
        params.update(extra)
        H = extra["rise"]
    else:
        horizontal = kind.endswith("horizontal")
        slope = _u(rng, (0.0, 1.0) if horizontal else (6.0, 30.0))
        slope_type = "horizontal" if horizontal else "inclined"
        base = _plane(slope)
        f = base
        if kind.startswith("blocks"):
            f, extra = _blocks(rng, base, slope, H, length, width)
            params.update(extra)
        elif kind.startswith("bumps"):
            f, extra = _bumps(rng, base, slope, H, length, width)
            params.update(extra)
        top = math.tan(math.radians(slope)) * length
        zr = (-H / math.cos(math.radians(slope)), top + H / math.cos(math.radians(slope)))
        params["tilt_deg"] = slope
    relief = None
    if kind.startswith(("blocks", "bumps")):
        relief = (lambda a, b, f=f, base=base: f(a, b) - base(a, b))
    params.update({"length": length, "width": width})
    heading = _u(rng, (-math.pi, math.pi))
    view = np.random.default_rng([int(seed), int(index), 15, int(view_attempt)])
    origin = np.array([0.0, 0.0])
    e_a = np.array([math.cos(heading), math.sin(heading)])
    centre = origin + 0.5 * length * e_a
    distance = _u(view, (1.5, 3.0) if far else (0.3, 2.5))
    yaw_deg = (_u(view, (20.0, 45.0)) * (1 if view.random() < 0.5 else -1)
               if kind.startswith("stairs") else _u(view, (-20.0, 20.0)))
    cam = {"distance": distance, "lateral": _u(view, (-0.3, 0.3)) * width, "yaw_deg": yaw_deg,
           "height": _u(view, (0.18, 0.35)), "roll_deg": _u(view, (-8.0, 8.0)),
           "pitch_deg": _u(view, (-4.0, 12.0))}
    # The arc's and the plane's base is at z = 0; the camera stands on it.
    X_WC = _camera(centre, heading, cam["distance"], cam["lateral"],
                   math.radians(cam["yaw_deg"]), cam["height"], math.radians(cam["roll_deg"]),
                   math.radians(cam["pitch_deg"]))
    post = None
    if view.random() < 0.25:
        s = _u(view, (0.4, 0.7))
        p = X_WC[:2, 3] + s * (centre - X_WC[:2, 3])
        post = (float(p[0] + _u(view, (-0.15, 0.15))), float(p[1] + _u(view, (-0.15, 0.15))),
                _u(view, (0.025, 0.075)))
    cam["occluded"] = post is not None
    height_type = ("flat" if H == 0.0 else "small" if H <= 0.03 else "significant")
    truth = {"category": kind, "family": "independent", "surface_type": kind,
             "slope_type": slope_type, "height_type": height_type,
             "group": [2 if slope_type == "variable" else 1,
                       ("flat", "small", "significant").index(height_type) + 1],
             "slope_deg": None if math.isnan(slope) else slope, "params": params,
             "label": TARGET_LABEL, "camera": cam}
    return FamilySurface(f=f, length=length, width=width, origin=origin, heading=heading,
                         z_range=(float(zr[0]), float(zr[1])), post=post, X_WC=X_WC,
                         truth=truth, relief=relief)


def issue_cases(yaws_deg=(-15.0, 0.0, 15.0)) -> list[tuple[str, FamilySurface]]:
    """The 24 surfaces of issue 15 (8 surfaces × 3 view yaws), exact geometry:
    a 1 × 1 m floor; ramps of 14° and of 25° (the latter 1.2 m long and seen
    from 1.8 m: its points lie 1.2–2.4 m from the camera); stairs of 2 cm and
    12 cm; an arc hump of 12 cm; floors with raised and lowered blocks of
    ±2 cm and ±8 cm. Camera 0.25 m high, level, on the surface's axis."""
    rects = [(0.15, 0.40, -0.35, -0.10), (0.55, 0.80, -0.30, -0.05),
             (0.20, 0.45, 0.10, 0.35), (0.60, 0.85, 0.05, 0.30)]
    flat = _plane(0.0)
    specs = {
        "floor": (flat, 1.0, 1.0, 1.0, ("horizontal", "flat"), 0.0, (0.0, 0.0), {}),
        "ramp_14": (_plane(14.0), 1.0, 1.0, 1.2, ("inclined", "flat"), 14.0,
                    (0.0, math.tan(math.radians(14.0))), {}),
        "ramp_25_far": (_plane(25.0), 1.2, 1.0, 1.8, ("inclined", "flat"), 25.0,
                        (0.0, 1.2 * math.tan(math.radians(25.0))), {}),
        "stairs_2cm": (lambda a, b: 0.02 * np.minimum(np.floor(a / 0.2), 4), 1.0, 1.0, 1.0,
                       ("inclined", "small"), math.degrees(math.atan2(0.02, 0.2)), (0.0, 0.08),
                       {"step_height": 0.02}),
        "stairs_12cm": (lambda a, b: 0.12 * np.minimum(np.floor(a / 0.3), 3), 1.2, 1.0, 1.3,
                        ("inclined", "significant"), math.degrees(math.atan2(0.12, 0.3)),
                        (0.0, 0.36), {"step_height": 0.12}),
        "arc_12cm": (lambda a, b: np.sqrt(np.maximum(0.7267 ** 2 - (a - 0.4) ** 2, 0)) - 0.6067,
                     0.8, 1.0, 1.0, ("variable", "significant"), float("nan"), (0.0, 0.12),
                     {"rise": 0.12}),
        "blocks_2cm": (_block_field(flat, rects, [0.02, -0.02, -0.02, 0.02], 0.0), 1.0, 1.0, 1.0,
                       ("horizontal", "small"), 0.0, (-0.02, 0.02), {"height_amplitude": 0.02}),
        "blocks_8cm": (_block_field(flat, rects, [0.08, -0.08, -0.08, 0.08], 0.0), 1.0, 1.0, 1.0,
                       ("horizontal", "significant"), 0.0, (-0.08, 0.08),
                       {"height_amplitude": 0.08}),
    }
    out = []
    for name, (f, length, width, dist, (sl, he), slope, zr, params) in specs.items():
        for yaw in yaws_deg:
            centre = np.array([0.5 * length, 0.0])
            X_WC = _camera(centre, 0.0, dist, 0.0, math.radians(yaw), 0.25, 0.0, 0.0)
            truth = {"category": name, "slope_type": sl, "height_type": he,
                     "slope_deg": None if math.isnan(slope) else slope, "params": params,
                     "camera": {"yaw_deg": yaw, "distance": dist}}
            out.append((f"{name}@{yaw:+.0f}", FamilySurface(
                f=f, length=length, width=width, origin=np.zeros(2), heading=0.0,
                z_range=zr, post=None, X_WC=X_WC, truth=truth)))
    return out


def _slab(o: np.ndarray, d: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameters [t0, t1] where o + t d lies in [lo, hi] (per ray)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_a, t_b = (lo - o) / d, (hi - o) / d
    t0, t1 = np.minimum(t_a, t_b), np.maximum(t_a, t_b)
    inside = (o >= lo) & (o <= hi)
    flat = d == 0
    t0 = np.where(flat, np.where(inside, -np.inf, np.inf), t0)
    t1 = np.where(flat, np.where(inside, np.inf, -np.inf), t1)
    return t0, t1


def cast_depth(surface: FamilySurface, config: D435Config, *, samples: int = 160,
               bisections: int = 22, rows_per_chunk: int = 24
               ) -> tuple[np.ndarray, np.ndarray]:
    """Exact z-depth (+inf where nothing is hit) and labels (TARGET_LABEL on
    the height field's top, OTHER_LABEL on its side walls and the post, 0
    elsewhere) of ``surface`` seen by ``config``'s pinhole camera.

    Each pixel's ray p(t) = c + t·R_WC·((u − c_x)/f_x, (v − c_y)/f_y, 1) (t is
    the z-depth) is clipped to the footprint's box and the height range,
    sampled at ``samples`` points, and the first crossing below f is refined
    by ``bisections`` halvings (to < 0.1 mm); a ray that enters the box below
    the surface hits a side wall."""
    info = config.camera_info()
    W, Hh = info.width(), info.height()
    fx, fy, cx, cy = info.focal_x(), info.focal_y(), info.center_x(), info.center_y()
    R, c = surface.X_WC[:3, :3], surface.X_WC[:3, 3]
    ch, sh = math.cos(surface.heading), math.sin(surface.heading)
    to_local = np.array([[ch, sh], [-sh, ch]])
    c_ab = to_local @ (c[:2] - surface.origin)
    depth = np.full((Hh, W), np.inf)
    label = np.zeros((Hh, W), dtype=np.int16)
    u = np.arange(W)
    z_lo, z_hi = surface.z_range[0] - 1e-3, surface.z_range[1] + 1e-3
    for r0 in range(0, Hh, rows_per_chunk):
        v = np.arange(r0, min(Hh, r0 + rows_per_chunk))
        uu, vv = np.meshgrid(u, v)
        d_C = np.stack(((uu - cx) / fx, (vv - cy) / fy, np.ones_like(uu, dtype=float)), -1)
        d_W = d_C.reshape(-1, 3) @ R.T
        d_ab = d_W[:, :2] @ to_local.T
        ta0, ta1 = _slab(np.full(len(d_W), c_ab[0]), d_ab[:, 0], 0.0, surface.length)
        tb0, tb1 = _slab(np.full(len(d_W), c_ab[1]), d_ab[:, 1], -surface.width / 2,
                         surface.width / 2)
        tz0, tz1 = _slab(np.full(len(d_W), c[2]), d_W[:, 2], z_lo, z_hi)
        t0 = np.maximum.reduce([ta0, tb0, tz0, np.full(len(d_W), config.z_near)])
        t1 = np.minimum.reduce([ta1, tb1, tz1, np.full(len(d_W), 8.0)])
        ok = t1 > t0
        idx = np.flatnonzero(ok)
        hit_t = np.full(len(d_W), np.inf)
        lab = np.zeros(len(d_W), dtype=np.int16)
        if idx.size:
            T = t0[idx, None] + (t1[idx] - t0[idx])[:, None] * np.linspace(0, 1, samples)[None]
            A = c_ab[0] + T * d_ab[idx, 0, None]
            B = c_ab[1] + T * d_ab[idx, 1, None]
            Z = c[2] + T * d_W[idx, 2, None]
            below = Z <= surface.f(A, B)
            any_hit = below.any(axis=1)
            k = np.argmax(below, axis=1)
            wall = any_hit & (k == 0)
            good = any_hit & (k > 0)
            gi = np.flatnonzero(good)
            lo, hi = T[gi, k[gi] - 1], T[gi, k[gi]]
            rows = idx[gi]
            for _ in range(bisections):
                mid = 0.5 * (lo + hi)
                a = c_ab[0] + mid * d_ab[rows, 0]
                b = c_ab[1] + mid * d_ab[rows, 1]
                zb = c[2] + mid * d_W[rows, 2] <= surface.f(a, b)
                hi = np.where(zb, mid, hi)
                lo = np.where(zb, lo, mid)
            hit_t[rows] = hi
            lab[rows] = TARGET_LABEL
            wi = idx[np.flatnonzero(wall)]
            hit_t[wi] = t0[wi]
            lab[wi] = OTHER_LABEL
        if surface.post is not None:
            px, py, hs = surface.post
            p0, p1 = _slab(np.full(len(d_W), c[0]), d_W[:, 0], px - hs, px + hs)
            q0, q1 = _slab(np.full(len(d_W), c[1]), d_W[:, 1], py - hs, py + hs)
            w0, w1 = _slab(np.full(len(d_W), c[2]), d_W[:, 2], -1.0, 1.0)
            tp0, tp1 = np.maximum.reduce([p0, q0, w0]), np.minimum.reduce([p1, q1, w1])
            front = (tp1 > tp0) & (tp0 > 0) & (tp0 < hit_t)
            hit_t[front] = tp0[front]
            lab[front] = OTHER_LABEL
        depth[v[0]:v[-1] + 1] = hit_t.reshape(len(v), W)
        label[v[0]:v[-1] + 1] = lab.reshape(len(v), W)
    return depth.astype(np.float32), label


def view_ok(surface: FamilySurface, depth: np.ndarray, label: np.ndarray, config: D435Config
            ) -> bool:
    """Whether a view shows what its ground truth describes: at least
    MIN_VISIBLE patch pixels spanning ≥ 60 % of the footprint's length (an
    arc's turn, the steps of a staircase) and, for relief, ≥ 30 of them
    within 90 % of its peak |offset| (the block or bump that decides the
    class)."""
    from modrob_drake.perception.geometry import points_from_depth

    mask = label == TARGET_LABEL
    if int(mask.sum()) < MIN_VISIBLE:
        return False
    P = points_from_depth(depth, config.camera_info(), surface.X_WC, mask=mask)
    ch, sh = math.cos(surface.heading), math.sin(surface.heading)
    a = (P[:, 0] - surface.origin[0]) * ch + (P[:, 1] - surface.origin[1]) * sh
    b = -(P[:, 0] - surface.origin[0]) * sh + (P[:, 1] - surface.origin[1]) * ch
    if float(np.ptp(a)) < 0.6 * surface.length:
        return False
    if surface.relief is not None:
        H = float(surface.truth["params"]["height_amplitude"])
        tilt = math.radians(surface.truth["params"]["tilt_deg"])
        peak = np.abs(surface.relief(a, b)) * math.cos(tilt) >= 0.9 * H
        return int(peak.sum()) >= 30
    return True


def make_family_dataset(out_dir: str | os.PathLike, *, surfaces: int, seed: int,
                        resolution: tuple[int, int] = (424, 240), progress: bool = True,
                        force: bool = False) -> dict[str, Any]:
    """Write ``surfaces`` surfaces of the independent family into ``out_dir``
    in the format of :func:`~.dataset.make_dataset` (``rgb`` black), via a
    staging folder whose files replace ``out_dir``'s when all are done
    (:func:`modrob_drake.outdir.staged_dir`: a folder holding files modrob did
    not write is refused unless ``force``, and such files are never removed).
    The noise of sample i is drawn from ``default_rng([seed, i, 1])``.
    Returns the manifest (``family`` = "independent")."""
    from modrob_drake._progress import progress_bar

    from modrob_drake.outdir import staged_dir
    from modrob_drake.perception.dataset import (DATASET_OUTPUTS, _check_count,
                                                 _check_resolution, _intrinsics)

    _check_count("surfaces", surfaces, 1)
    _check_count("seed", seed, 0)
    w, h = _check_resolution(resolution)
    config = D435Config(width=w, height=h, seed=int(seed))
    entries, t_all = [], time.perf_counter()
    with staged_dir(out_dir, own=DATASET_OUTPUTS, force=force,
                    command="perception dataset") as tmp:
        for i in progress_bar(range(int(surfaces)), desc="cast", enabled=progress):
            for attempt in range(50):
                surf = draw_family_surface(int(seed), i, view_attempt=attempt)
                depth, label = cast_depth(surf, config)
                visible = int(np.sum(label == TARGET_LABEL))
                if view_ok(surf, depth, label, config):
                    break
            surf.truth["camera"]["view_attempt"] = attempt
            rng = np.random.default_rng([int(seed), i, 1])
            noisy = d435_depth_noise(depth, rng, **config.noise_kwargs())
            name = f"surface_{i:05d}.npz"
            with atomic_path(tmp / name) as p:
                with open(p, "wb") as fh:
                    np.savez_compressed(
                        fh, depth=depth, depth_noisy=noisy,
                        rgb=np.zeros((h, w, 3), dtype=np.uint8), label=label,
                        intrinsics=_intrinsics(config), X_WC=surf.X_WC,
                        target_label=np.int32(TARGET_LABEL), truth=np.array(json.dumps(surf.truth)))
            t = surf.truth
            entries.append({"file": name, "index": i, "slope_type": t["slope_type"],
                            "height_type": t["height_type"], "group": t["group"],
                            "category": t["category"], "slope_deg": t["slope_deg"],
                            "label": TARGET_LABEL, "visible_pixels": visible})
        manifest = {"format": FORMAT, "family": "independent", "seed": int(seed), "start": 0,
                    "n_surfaces": int(surfaces), "resolution": [w, h],
                    "camera": dataclasses.asdict(config), "intrinsics": _intrinsics(config).tolist(),
                    "timing": {"total_s": time.perf_counter() - t_all}, "surfaces": entries}
        atomic_write_json(tmp / "manifest.json", manifest)
    return manifest
