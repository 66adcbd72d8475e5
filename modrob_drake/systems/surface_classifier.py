"""The depth-camera surface classifier as a Drake system (SPEC §2, report §2).

``SurfaceClassifier`` is the thin Drake side of :mod:`modrob_drake.perception`:
at a fixed rate it takes the D435's depth image (and the label or colour
image for the mask), back-projects the surface's pixels to world points
(report eq. 1–2) and runs :func:`~modrob_drake.perception.estimate_surface`
(eq. 3–9 and the stage-3 rules). :func:`add_camera_and_classifier` adds a
D435 (``RgbdSensor``), the noise model and the classifier to a diagram;
:func:`draw_estimate` shows an estimate in Meshcat.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from typing import Any, Mapping

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from modrob_drake.perception.camera import D435Config, DepthNoise, add_d435
from modrob_drake.perception.geometry import (MODELS, camera_intrinsics, d435_depth_noise,
                                              points_from_depth)
from modrob_drake.perception.surface import (HEIGHT_TYPES, SLOPE_TYPES, SurfaceEstimate,
                                             estimate_surface, load_rules)

__all__ = ["SurfaceClassifier", "ClassifierState", "add_camera_and_classifier",
           "draw_estimate", "select_target_label", "fuse_group", "fuse_place",
           "lookahead_point", "MASK_SOURCES", "GROUND_LABEL", "SLOPE_DEG", "U", "V", "PLANE"]

MASK_SOURCES = ("label", "net", "none")
#: Render label of the course's ground (``Course.label_base``); patch i has 1001 + i.
GROUND_LABEL = 1000
#: Labels at or above this are Drake's reserved ones (empty, don't care, ...).
_RESERVED_LABEL = 32763
#: Size of the ``surface`` output vector: (slope_deg, U, V, A, B, C, D).
VECTOR_SIZE = 7


class ClassifierState:
    """Abstract state of :class:`SurfaceClassifier`: the latest valid
    ``estimate`` (or None), the number of ``updates`` and ``failures``
    (degenerate frames: too few points, no target, a wall, ...), the
    ``last_error`` text and ``time`` of the latest valid estimate."""

    __slots__ = ("estimate", "updates", "failures", "last_error", "time", "history", "fused",
                 "target", "place", "poses")

    def __init__(self, estimate: SurfaceEstimate | None = None, updates: int = 0,
                 failures: int = 0, last_error: str = "", time: float = float("nan"),
                 history: tuple = (), fused: tuple[int, int] | None = None,
                 target: int | None = None, place: SurfaceEstimate | None = None,
                 poses: tuple = ()) -> None:
        self.estimate = estimate
        self.updates = updates
        self.failures = failures
        self.last_error = last_error
        self.time = time
        #: the latest estimates' (xy box of P1..P4, group), oldest first
        self.history = history
        #: the group fused over the estimates of the same patch (:func:`fuse_group`)
        self.fused = fused
        #: the label chosen by :func:`select_target_label` at the latest update (or None)
        self.target = target
        #: the estimate whose place the fused group is of (its box is ``extent``)
        self.place = place
        #: the camera's (x, y, heading x, heading y) at the latest updates, oldest first
        self.poses = poses

    def __deepcopy__(self, memo):   # estimates and history tuples are immutable: share them
        return ClassifierState(self.estimate, self.updates, self.failures, self.last_error,
                               self.time, self.history, self.fused, self.target, self.place,
                               self.poses)

    def __repr__(self) -> str:
        cls = None if self.estimate is None else self.estimate.group
        return (f"ClassifierState(group={cls}, updates={self.updates}, "
                f"failures={self.failures})")


def select_target_label(label: np.ndarray, *, ground_label: int = GROUND_LABEL,
                        min_pixels: int = 50, depth: np.ndarray | None = None,
                        lookahead_m: float | None = None, band_m: float = 0.15,
                        previous: int | None = None, keep_ratio: float = 2.0) -> int | None:
    """The patch label the classifier looks at (SPEC §2 stage 1: the surface ahead).

    Region: the lower half of the rows and the central half of the columns
    (where a horizontal camera sees the surface ahead of the robot). Labels
    considered: above ``ground_label`` (patches 1001, 1002, ...) and below
    Drake's reserved labels (sky/empty 32766 etc.) with at least
    ``min_pixels`` pixels there; the ground (1000) and the robot's own
    geometries (labels < 1000: MultibodyPlant's default label is the body
    index) are excluded. None when no label qualifies.

    Without ``lookahead_m`` (or ``depth``): the label covering most of the
    region. With them (issue 15: a consistent look-ahead patch): the label
    with most region pixels whose depth (the z-depth image, m) lies within
    ``band_m`` of ``lookahead_m`` — the patch at a fixed distance ahead, so
    a camera that pitches with the gait does not alternate between a near
    and a far patch whose pixel counts are close; when no candidate pixel
    lies in that band, the label whose pixels come nearest to it. With
    ``previous`` (the label chosen at the last update) that label is kept
    until another one has more than ``keep_ratio`` times its pixels in the
    band (hysteresis: the look-ahead depth crossing a patch boundary switches
    the target once, not at every pitch of the camera).
    """
    lab = np.asarray(label)
    if lab.ndim == 3:
        lab = lab[:, :, 0]
    H, W = lab.shape
    rows, cols = slice(H // 2, None), slice(W // 4, W - W // 4)
    region = lab[rows, cols].ravel().astype(np.int64)
    keep = (region > ground_label) & (region < _RESERVED_LABEL)
    region = region[keep] - (ground_label + 1)
    if region.size == 0:
        return None
    counts = np.bincount(region)
    cand = counts >= min_pixels
    if not cand.any():
        return None
    if lookahead_m is None or depth is None:
        return int(np.argmax(counts)) + ground_label + 1
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim == 3:
        d = d[:, :, 0]
    if d.shape != (H, W):
        raise ValueError(f"depth: shape {d.shape} does not match the label image's {(H, W)}")
    off = np.abs(d[rows, cols].ravel()[keep] - float(lookahead_m))
    off[~np.isfinite(off)] = np.inf
    in_band = np.bincount(region, weights=off <= band_m, minlength=len(counts))
    in_band[~cand] = -1.0
    if in_band.max() > 0:
        best = int(np.argmax(in_band))
        k = -1 if previous is None else int(previous) - (ground_label + 1)
        if 0 <= k < len(in_band) and in_band[k] > 0 and in_band[best] <= keep_ratio * in_band[k]:
            best = k
        return best + ground_label + 1
    nearest = np.full(len(counts), np.inf)
    np.minimum.at(nearest, region, off)
    nearest[~cand] = np.inf
    return int(np.argmin(nearest)) + ground_label + 1 if np.isfinite(nearest.min()) else None


#: Named entries of the ``surface`` output vector.
SLOPE_DEG, U, V, PLANE = 0, 1, 2, slice(3, 7)


def _estimate_vector(est: SurfaceEstimate | None,
                     group: tuple[int, int] | None = None) -> np.ndarray:
    if est is None:
        return np.full(VECTOR_SIZE, np.nan)
    g = est.group if group is None else group
    out = np.empty(VECTOR_SIZE)
    out[SLOPE_DEG], out[U], out[V], out[PLANE] = est.slope_deg, g[0], g[1], est.plane
    return out


def _box(est: SurfaceEstimate) -> np.ndarray:
    xy = np.asarray(est.edge_points)[:, :2]
    return np.concatenate([xy.min(axis=0), xy.max(axis=0)])


def _overlaps(boxes: np.ndarray, box: np.ndarray, min_overlap: float) -> np.ndarray:
    """Which ``boxes`` overlap ``box`` by at least ``min_overlap`` of the smaller's area."""
    w = np.clip(np.minimum(boxes[:, 2], box[2]) - np.maximum(boxes[:, 0], box[0]), 0, None)
    h = np.clip(np.minimum(boxes[:, 3], box[3]) - np.maximum(boxes[:, 1], box[1]), 0, None)
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    small = np.maximum(np.minimum(area, (box[2] - box[0]) * (box[3] - box[1])), 1e-12)
    return (w * h) / small >= min_overlap


def fuse_place(history: Any, previous: tuple[int, int] | None = None, *,
               point_xy: Any = None, previous_box: Any = None,
               min_overlap: float = 0.5) -> tuple[tuple[int, int], int]:
    """The group of one place on the course, fused over the estimates of
    that place (issue 15: a vote over the estimates of the same patch,
    knowing where each lies); returns (group, index of the place's latest
    estimate in ``history``).

    ``history``: (box, group, ...) entries, oldest first, box = the world xy
    box (x_min, y_min, x_max, y_max) of an estimate's edge points P1..P4 —
    where on the course the estimate lies. Two estimates are of the *same
    place* when their boxes overlap by at least ``min_overlap`` of the
    smaller box's area. The place reported:

    - with ``point_xy`` (the look-ahead point) held by some boxes: that of
      the latest of them — of the latest of them of the place reported last
      time (``previous_box``) while there is one (the place changes once
      the look-ahead point has left it, not at every sway of the camera);
    - otherwise the place reported last time while it has estimates, else
      the latest estimate's.

    Only the estimates of that place vote: a new surface is reported from
    its first estimate on, and the vote only removes the flicker between
    frames of one place. Their plurality vote is the group; a tie keeps
    ``previous`` (the fused group of the last update) if it is among the
    tied, else the place's latest estimate's group."""
    entries = list(history)
    if not entries:
        raise ValueError("history: at least one (box, group) pair is needed")
    boxes = np.array([e[0] for e in entries], dtype=float).reshape(-1, 4)
    groups = [tuple(int(x) for x in e[1]) for e in entries]
    last = (np.zeros(len(boxes), dtype=bool) if previous_box is None
            else _overlaps(boxes, np.asarray(previous_box, dtype=float).reshape(4), min_overlap))
    holds = np.zeros(len(boxes), dtype=bool)
    if point_xy is not None:
        px, py = (float(v) for v in np.asarray(point_xy, dtype=float).reshape(2))
        holds = ((boxes[:, 0] <= px) & (px <= boxes[:, 2])
                 & (boxes[:, 1] <= py) & (py <= boxes[:, 3]))
    for cand in (holds & last, holds, last):
        if cand.any():
            a = int(np.flatnonzero(cand)[-1])
            break
    else:
        a = len(groups) - 1
    same = _overlaps(boxes, boxes[a], min_overlap)
    same[a] = True
    votes = Counter(g for g, s in zip(groups, same) if s)
    top = max(votes.values())
    best = [g for g, n in votes.items() if n == top]
    if previous is not None and tuple(previous) in best:
        return tuple(previous), a
    return (groups[a] if groups[a] in best else best[0]), a


def fuse_group(history: Any, previous: tuple[int, int] | None = None, *,
               point_xy: Any = None, min_overlap: float = 0.5) -> tuple[int, int]:
    """The fused group of :func:`fuse_place` (without the place's index)."""
    return fuse_place(history, previous, point_xy=point_xy, min_overlap=min_overlap)[0]


def lookahead_point(poses: Any, distance: float) -> np.ndarray:
    """The look-ahead point of the camera poses (x, y, heading x, heading y):
    their mean position plus ``distance`` along their mean horizontal
    heading (averaged over the gait's sway of the camera; issue 15)."""
    p = np.asarray(poses, dtype=float).reshape(-1, 4).mean(axis=0)
    h = p[2:] / max(float(np.hypot(p[2], p[3])), 1e-12)
    return p[:2] + distance * h


class SurfaceClassifier(LeafSystem):
    """Periodic surface classification from a depth camera (SPEC §2, report eq. 1–9).

    Ports (W×H from ``camera_info``):

    - input ``depth_image`` (``ImageDepth32F``): z-depth, Drake's or the
      D435's convention (0, ±inf, NaN are invalid);
    - input ``label_image`` (``ImageLabel16I``), only with
      ``mask_source="label"``;
    - input ``color_image`` (``ImageRgba8U``), only with ``mask_source="net"``;
    - input ``X_WC`` (abstract ``RigidTransform``): the camera pose in the
      world, e.g. ``RgbdSensor.body_pose_in_world_output_port()`` (the
      sensor's body frame is the camera frame in :func:`~modrob_drake.perception.camera.add_d435`).
      Chosen over a ``body_poses`` port + body index so the system needs no
      plant and works for any camera source;
    - output ``estimate`` (abstract): the latest valid
      :class:`~modrob_drake.perception.SurfaceEstimate`, or None before the first;
    - output ``surface`` (vector 7): (slope_deg, U, V, A, B, C, D) of the
      estimate of the place reported — NaN before the first valid one —
      where (U, V) is the group fused over those of the last ``fusion`` (10:
      2 s at the default period) estimates that lie on that place
      (:func:`fuse_place`; ``fusion=1``: the latest estimate's own group).
      The place: without ``lookahead_m`` the latest estimate's; with it, the
      one holding the look-ahead point — the camera's mean position over the
      last second plus ``lookahead_m`` along its mean horizontal heading
      (:func:`lookahead_point`) — kept until that point has left it (issue
      15: fusion keyed by where each estimate lies). Entries named by
      ``SLOPE_DEG``, ``U``, ``V``, ``PLANE``;
    - output ``status`` (vector 3): (updates, failures, num_points of the
      latest estimate or 0);
    - output ``extent`` (vector 4): (x_min, y_min, x_max, y_max) of that
      place's latest estimate's edge points P1..P4 (eq. 5–8) in the world
      frame — where the classified surface is, for
      :class:`~modrob_drake.systems.supervisor.GaitSupervisor`'s surface
      memory — NaN before the first.

    Update: a periodic unrestricted update every ``period`` s (default 0.2 s
    = 5 Hz, offset 0) reads the inputs, builds the mask, back-projects with
    ``model`` ("pinhole" exact, or the report's "report"), optionally applies
    the D435 noise model (``noise``: a :class:`~modrob_drake.perception.camera.D435Config`
    whose ``noise`` is True, seeded per update time as in
    :class:`~modrob_drake.perception.camera.DepthNoise`; leave None when the
    depth comes through a ``DepthNoise`` already) and runs
    :func:`~modrob_drake.perception.estimate_surface` with ``K``, ``rules``
    (loaded once) and the camera's position (the noise expected at each
    point's range). A degenerate frame — no target in view, fewer than 50
    points, a wall, sky only, an unexpected numerical error — keeps the
    previous estimate, counts a failure and never stops the simulation.

    Mask (``mask_source``): "label" — pixels of ``target_label``, or, when
    None, of the patch label covering most of the lower-central region, or
    with ``lookahead_m`` [m] the patch seen at that depth ahead there
    (:func:`select_target_label`); "net" — the segmentation net ``segnet`` (a
    :class:`~modrob_drake.perception.segnet.SegNet` or a weights path) on
    RGB + depth; "none" — every valid pixel (the scene must be the surface).

    ``meshcat``: if given, every update is drawn with :func:`draw_estimate`
    under ``meshcat_path`` (recorded when Meshcat is recording).
    """

    def __init__(self, camera_info: Any, *, period: float = 0.2, K: int = 10, rules: Any = None,
                 model: str = "pinhole", mask_source: str = "label",
                 target_label: int | None = None, noise: D435Config | None = None,
                 segnet: Any = None, ground_label: int = GROUND_LABEL,
                 meshcat: Any = None, meshcat_path: str = "surface_estimate",
                 fusion: int = 10, lookahead_m: float | None = None) -> None:
        super().__init__()
        if lookahead_m is not None and (isinstance(lookahead_m, bool)
                                        or not isinstance(lookahead_m, numbers.Real)
                                        or not math.isfinite(lookahead_m) or not lookahead_m > 0):
            raise ValueError(f"lookahead_m: {lookahead_m!r} must be None or a finite number "
                             "> 0 [m]")
        self._lookahead = None if lookahead_m is None else float(lookahead_m)
        # The look-ahead point averages the camera's poses over the last second
        # (the gait's sway; a longer mean would lag behind the robot).
        if isinstance(fusion, bool) or not isinstance(fusion, (int, np.integer)) or fusion < 1:
            raise ValueError(f"fusion: {fusion!r} must be an int ≥ 1 (1 = no fusion)")
        self._fusion = int(fusion)
        intr = camera_intrinsics(camera_info)
        self._info = camera_info
        W, H = intr["width"], intr["height"]
        if isinstance(period, bool) or not isinstance(period, numbers.Real) \
                or not math.isfinite(period) or not period > 0:
            raise ValueError(f"period: {period!r} must be a finite number > 0 [s]")
        if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or not 1 <= K <= 1000:
            raise ValueError(f"K: {K!r} must be an int in [1, 1000]")
        if model not in MODELS:
            raise ValueError(f"model: {model!r} is not one of {MODELS}")
        if mask_source not in MASK_SOURCES:
            raise ValueError(f"mask_source: {mask_source!r} is not one of {MASK_SOURCES}")
        if target_label is not None and (isinstance(target_label, bool)
                                         or not isinstance(target_label, (int, np.integer))
                                         or not 0 <= target_label < _RESERVED_LABEL):
            raise ValueError(f"target_label: {target_label!r} must be None or an int in "
                             f"[0, {_RESERVED_LABEL})")
        if noise is not None and not isinstance(noise, D435Config):
            raise ValueError(f"noise: expected None or a D435Config, got {type(noise).__name__}")
        self._period = float(period)
        self._pose_window = max(1, int(round(1.0 / self._period)))
        self._K = int(K)
        self._rules = load_rules(rules)
        self._model = model
        self._mask_source = mask_source
        self._target = None if target_label is None else int(target_label)
        self._noise = noise if (noise is not None and noise.noise) else None
        self._ground = int(ground_label)
        self._net = None
        if mask_source == "net":
            from modrob_drake.perception import segnet as sn
            if segnet is None:
                raise ValueError("segnet: mask_source='net' needs a SegNet or a weights path")
            self._net = segnet if isinstance(segnet, sn.SegNet) else sn.load_segnet(segnet)

        self._depth_port = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(W, H)))
        self._label_port = (self.DeclareAbstractInputPort(
            "label_image", AbstractValue.Make(ImageLabel16I(W, H)))
            if mask_source == "label" else None)
        self._color_port = (self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(W, H)))
            if mask_source == "net" else None)
        self._pose_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform()))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(ClassifierState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._Update)
        self._meshcat, self._meshcat_path = meshcat, str(meshcat_path)
        if meshcat is not None:
            # Publishes run after the updates of the same time: the new estimate is drawn.
            self.DeclarePeriodicPublishEvent(period_sec=self._period, offset_sec=0.0,
                                             publish=self._Draw)
        self._estimate_port = self.DeclareAbstractOutputPort(
            "estimate", lambda: AbstractValue.Make(None), self._CalcEstimate,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        self._vector_port = self.DeclareVectorOutputPort(
            "surface", VECTOR_SIZE, self._CalcVector,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        self._status_port = self.DeclareVectorOutputPort(
            "status", 3, self._CalcStatus,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        self._extent_port = self.DeclareVectorOutputPort(
            "extent", 4, self._CalcExtent,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})

    # ------------------------------------------------------------------ ports
    def get_depth_input_port(self):
        """Input ``depth_image`` (ImageDepth32F)."""
        return self._depth_port

    def get_label_input_port(self):
        """Input ``label_image`` (ImageLabel16I); None unless mask_source='label'."""
        return self._label_port

    def get_color_input_port(self):
        """Input ``color_image`` (ImageRgba8U); None unless mask_source='net'."""
        return self._color_port

    def get_pose_input_port(self):
        """Input ``X_WC`` (abstract RigidTransform)."""
        return self._pose_port

    def get_estimate_output_port(self):
        """Output ``estimate``: SurfaceEstimate or None."""
        return self._estimate_port

    def get_vector_output_port(self):
        """Output ``surface``: (slope_deg, U, V, A, B, C, D), NaN before an estimate."""
        return self._vector_port

    def get_status_output_port(self):
        """Output ``status``: (updates, failures, num_points)."""
        return self._status_port

    def get_extent_output_port(self):
        """Output ``extent``: the world xy box of the latest estimate's P1..P4, NaN before one."""
        return self._extent_port

    @property
    def period(self) -> float:
        """Update period [s]."""
        return self._period

    def get_state(self, context) -> ClassifierState:
        """The :class:`ClassifierState` in ``context`` (this system's context)."""
        return context.get_abstract_state(self._state_index).get_value()

    # ------------------------------------------------------------------ core
    def _mask(self, context, depth: np.ndarray, previous: int | None
              ) -> tuple[np.ndarray | None, int | None]:
        """The mask of the surface's pixels and the label it is of (None if not by label)."""
        if self._mask_source == "none":
            return None, None
        if self._mask_source == "label":
            lab = np.asarray(self._label_port.Eval(context).data)[:, :, 0]
            target = self._target if self._target is not None else select_target_label(
                lab, ground_label=self._ground, depth=depth, lookahead_m=self._lookahead,
                previous=previous)
            if target is None:
                raise ValueError("no surface label in the lower-central image region")
            return lab == target, target
        from modrob_drake.perception import segnet as sn
        rgb = np.asarray(self._color_port.Eval(context).data)[:, :, :3]
        return sn.segment(self._net, rgb, depth), None

    def _estimate(self, context, previous: int | None, chosen: list) -> SurfaceEstimate:
        depth = np.asarray(self._depth_port.Eval(context).data)[:, :, 0]
        if self._noise is not None:
            rng = np.random.default_rng(
                [self._noise.seed, max(0, int(round(context.get_time() * 1e6)))])
            depth = d435_depth_noise(depth, rng, **self._noise.noise_kwargs())
        mask, target = self._mask(context, depth, previous)
        chosen.append(target)
        X_WC = self._pose_port.Eval(context)
        P = points_from_depth(depth, self._info, X_WC, model=self._model, mask=mask)
        return estimate_surface(P, K=self._K, rules=self._rules,
                                camera_position_W=X_WC.translation())

    def estimate_frame(self, context) -> SurfaceEstimate:
        """Run the pipeline on the current inputs (no state change; the
        target label's hysteresis starts from the state's latest target);
        raises ValueError on a degenerate frame."""
        return self._estimate(context, self.get_state(context).target, [])

    def _Update(self, context, state) -> EventStatus:
        old = context.get_abstract_state(self._state_index).get_value()
        new = ClassifierState(old.estimate, old.updates + 1, old.failures, old.last_error,
                              old.time, old.history, old.fused, old.target, old.place,
                              old.poses)
        X_WC = self._pose_port.Eval(context)
        axis = X_WC.rotation().matrix()[:, 2]                # optical axis in the world
        new.poses = (old.poses + ((*X_WC.translation()[:2], axis[0], axis[1]),))[
            -self._pose_window:]
        chosen: list = []
        try:
            new.estimate = self._estimate(context, old.target, chosen)
            new.time = float(context.get_time())
            new.history = (old.history + ((_box(new.estimate), new.estimate.group,
                                           new.estimate),))[-self._fusion:]
            point = (None if self._lookahead is None
                     else lookahead_point(new.poses, self._lookahead))
            new.fused, k = fuse_place(
                new.history, old.fused, point_xy=point,
                previous_box=None if point is None or old.place is None else _box(old.place))
            new.place = new.history[k][2]
        except Exception as exc:  # noqa: BLE001 - a bad frame must never stop the simulation
            new.failures += 1
            new.last_error = f"{type(exc).__name__}: {exc}"
        if chosen and chosen[0] is not None:
            new.target = chosen[0]
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        return EventStatus.Succeeded()

    def _Draw(self, context) -> EventStatus:
        draw_estimate(self._meshcat, self.get_state(context).estimate, self._meshcat_path,
                      time=float(context.get_time()))
        return EventStatus.Succeeded()

    def _CalcEstimate(self, context, output) -> None:
        output.set_value(self.get_state(context).estimate)

    def _CalcVector(self, context, output) -> None:
        st = self.get_state(context)
        output.SetFromVector(_estimate_vector(st.place or st.estimate, st.fused))

    def _CalcExtent(self, context, output) -> None:
        st = self.get_state(context)
        est = st.place or st.estimate
        output.SetFromVector(np.full(4, np.nan) if est is None else _box(est))

    def _CalcStatus(self, context, output) -> None:
        s = self.get_state(context)
        output.SetFromVector([s.updates, s.failures,
                              0 if s.estimate is None else s.estimate.num_points])


# --------------------------------------------------------------------------
# wiring
# --------------------------------------------------------------------------

def add_camera_and_classifier(builder: Any, plant: Any, scene_graph: Any, *, parent_body: Any,
                              X_BC: RigidTransform, config: D435Config | None = None,
                              classifier_kwargs: Mapping[str, Any] | None = None,
                              name: str = "d435") -> dict[str, Any]:
    """Add a D435 on ``parent_body`` and a :class:`SurfaceClassifier` (SPEC §2).

    ``parent_body``: a plant body (or its name); ``X_BC``: the camera frame in
    the body frame (:func:`~modrob_drake.perception.camera.X_BC_horizontal`
    for a horizontal optical axis); ``config``: the camera (default
    :class:`~modrob_drake.perception.camera.D435Config`); with
    ``config.noise`` a :class:`~modrob_drake.perception.camera.DepthNoise`
    sits between the sensor's depth and the classifier. ``classifier_kwargs``
    go to :class:`SurfaceClassifier` (``camera_info`` comes from ``config``;
    ``noise`` is not allowed there). Works before or after
    ``plant.Finalize()``; a RenderEngineVtk is registered once under
    :data:`~modrob_drake.perception.camera.RENDERER_NAME` (geometries
    registered before it are added to it).

    Returns {"sensor", "noise" (or None), "classifier", "camera_info",
    "config", "depth_port" (the depth the classifier sees), "estimate_port",
    "vector_port"}.
    """
    config = D435Config() if config is None else config
    if not isinstance(config, D435Config):
        raise ValueError(f"config: expected a D435Config, got {type(config).__name__}")
    kwargs = dict(classifier_kwargs or {})
    if "noise" in kwargs:
        raise ValueError("classifier_kwargs.noise: the noise is set by config.noise here")
    body = plant.GetBodyByName(parent_body) if isinstance(parent_body, str) else parent_body
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    sensor = add_d435(builder, scene_graph, frame_id, X_BC, config, name=name)
    info = config.camera_info()
    noise_sys = None
    depth_port = sensor.depth_image_32F_output_port()
    if config.noise:
        noise_sys = builder.AddSystem(DepthNoise(config))
        noise_sys.set_name(f"{name}_noise")
        builder.Connect(depth_port, noise_sys.get_input_port_depth())
        depth_port = noise_sys.get_output_port_depth()
    clf = builder.AddSystem(SurfaceClassifier(info, **kwargs))
    clf.set_name(f"{name}_surface_classifier")
    builder.Connect(depth_port, clf.get_depth_input_port())
    builder.Connect(sensor.body_pose_in_world_output_port(), clf.get_pose_input_port())
    if clf.get_label_input_port() is not None:
        builder.Connect(sensor.label_image_output_port(), clf.get_label_input_port())
    if clf.get_color_input_port() is not None:
        builder.Connect(sensor.color_image_output_port(), clf.get_color_input_port())
    return {"sensor": sensor, "noise": noise_sys, "classifier": clf, "camera_info": info,
            "config": config, "depth_port": depth_port,
            "estimate_port": clf.get_estimate_output_port(),
            "vector_port": clf.get_vector_output_port()}


# --------------------------------------------------------------------------
# Meshcat
# --------------------------------------------------------------------------

#: Colour of the drawn plane per (slope type, height type).
CLASS_COLORS = {
    ("horizontal", "flat"): (0.20, 0.75, 0.25), ("horizontal", "small"): (0.55, 0.80, 0.20),
    ("horizontal", "significant"): (0.85, 0.75, 0.15),
    ("inclined", "flat"): (0.20, 0.45, 0.90), ("inclined", "small"): (0.45, 0.35, 0.90),
    ("inclined", "significant"): (0.70, 0.25, 0.85),
    ("variable", "flat"): (0.95, 0.55, 0.20), ("variable", "small"): (0.95, 0.40, 0.20),
    ("variable", "significant"): (0.90, 0.15, 0.15),
}


def _class_key(slope: str, height: str) -> str:
    return f"{slope}-{height}"


def draw_estimate(meshcat: Any, estimate: SurfaceEstimate | None,
                  path: str = "surface_estimate", *, time: float | None = None) -> None:
    """Draw an estimate in Meshcat (for the recording of a run).

    Under ``path``: ``plane/<slope>-<height>`` — the fitted plane patch (a
    thin box spanning P1..P4 in the plane, coloured by class; the class name
    is the object's name in the Meshcat tree, Meshcat has no text objects);
    ``P1``..``P4`` — the edge points of eq. (5)–(8) (small spheres);
    ``center`` — P_c. The objects are created once; each call only sets
    transforms, the patch's ``scale`` and which class is ``visible``, passing
    ``time`` (seconds in the recording) so a Meshcat recording replays the
    estimates over time. ``None`` hides everything.
    """
    if estimate is not None and not isinstance(estimate, SurfaceEstimate):
        raise ValueError(f"estimate: expected a SurfaceEstimate or None, got "
                         f"{type(estimate).__name__}")
    if not meshcat.HasPath(f"{path}/center"):
        for (slope, height), c in CLASS_COLORS.items():
            meshcat.SetObject(f"{path}/plane/{_class_key(slope, height)}", Box(1.0, 1.0, 0.004),
                              Rgba(*c, 0.55))
        for k in range(1, 5):
            meshcat.SetObject(f"{path}/P{k}", Sphere(0.015), Rgba(0.1, 0.1, 0.1, 1.0))
        meshcat.SetObject(f"{path}/center", Sphere(0.02), Rgba(1.0, 1.0, 1.0, 1.0))
    if estimate is None:
        meshcat.SetProperty(path, "visible", False, time)
        return
    meshcat.SetProperty(path, "visible", True, time)
    n = np.asarray(estimate.plane[:3], dtype=float)
    e = np.asarray(estimate.edge_points, dtype=float)
    c = np.asarray(estimate.center, dtype=float)
    # Patch frame: z = plane normal, x = direction P3→P1 (the patch's a-axis) in the plane.
    a = e[0] - e[2] + e[1] - e[3]
    a = a - (a @ n) * n
    if np.linalg.norm(a) < 1e-9:
        a = np.cross(n, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    R = RotationMatrix(np.column_stack((a, b, n)))
    rel = e - c
    size_a = max(float(np.ptp(rel @ a)), 1e-3)
    size_b = max(float(np.ptp(rel @ b)), 1e-3)
    mid = c + a * float((rel @ a).max() + (rel @ a).min()) / 2 \
        + b * float((rel @ b).max() + (rel @ b).min()) / 2
    meshcat.SetTransform(f"{path}/plane", RigidTransform(R, mid), time)
    key = _class_key(estimate.slope_type, estimate.height_type)
    for slope in SLOPE_TYPES:
        for height in HEIGHT_TYPES:
            k = _class_key(slope, height)
            sub = f"{path}/plane/{k}"
            meshcat.SetProperty(sub, "visible", k == key, time)
            if k == key:
                meshcat.SetProperty(sub, "scale", [size_a, size_b, 1.0], time)
    for k in range(4):
        meshcat.SetTransform(f"{path}/P{k + 1}", RigidTransform(e[k]), time)
    meshcat.SetTransform(f"{path}/center", RigidTransform(c), time)
