"""A RealSense-D435-like depth camera on Drake's ``RgbdSensor`` (SPEC §2, report §2).

- :class:`D435Config` — image size, fields of view, depth range and the noise
  switches of the simulated D435;
- :func:`make_render_cameras` — its ``ColorRenderCamera`` / ``DepthRenderCamera``
  on a RenderEngineVtk registered once per ``SceneGraph`` under
  :data:`RENDERER_NAME` (:func:`ensure_renderer`; VTK renders headless here);
- :func:`add_d435` — an ``RgbdSensor`` mounted on a frame;
- :func:`X_BC_horizontal` — the mounting pose of a camera whose optical axis is
  horizontal and points along the body's +x;
- :class:`DepthNoise` — a ``LeafSystem`` applying the D435 noise model of
  :func:`modrob_drake.perception.geometry.d435_depth_noise` to a rendered
  depth image, seeded and a pure function of (seed, time).

Intrinsics (where the SPEC is silent). ``CameraInfo(width, height, fov_y)``
derives one focal length from fov_y; at 424×240 with fov_y = 58° it gives
fov_x = 88.8°, not the D435's 87°. We set the two focal lengths separately,
``f_x = (W/2)/tan(fov_x/2)``, ``f_y = (H/2)/tan(fov_y/2)`` (424×240, 87°×58°:
f_x = 223.4 px, f_y = 216.5 px, non-square pixels like the D435's depth
stream at 87°×58°), so both fields of view hold exactly. The principal point
is Drake's centred one, ``c_x = W/2 − 0.5``, ``c_y = H/2 − 0.5`` (Drake's
documented convention: the centre of pixel (0, 0) is at (u, v) = (0, 0)).

Pixel-centre convention of the renderer (measured, Drake 1.51): RenderEngineVtk
does *not* follow that documentation — a camera given principal point
(c_x, c_y) renders pixel (u, v) along the ray through (u + 0.5, v + 0.5),
i.e. its images are half a pixel off in both axes (the OpenGL convention of
pixel centres at i + 0.5 with the principal point measured from the image
corner). On a grazing ground plane that is a 0.5/(v − c_y) relative depth
error: −2.5 % ten rows below the horizon. We therefore hand the renderer
:meth:`D435Config.render_camera_info` (principal point + 0.5 px) so that the
images follow :meth:`D435Config.camera_info` exactly, and every consumer
(:func:`~modrob_drake.perception.geometry.points_from_depth`, the dataset's
recorded intrinsics, :class:`~modrob_drake.systems.surface_classifier.SurfaceClassifier`)
uses ``camera_info()``. tests/test_perception_render.py renders planes and
checks both: the back-projection with ``camera_info()`` lies on the plane
(< 0.3 mm median), the uncorrected renderer is measurably off.

Camera frame C (Drake): +z along the optical axis, +x right, +y down.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                              LightParameter, MakeRenderEngineVtk, RenderCameraCore,
                              RenderEngineVtkParams)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, RgbdSensor

from modrob_drake.perception.geometry import d435_depth_noise

__all__ = ["RENDERER_NAME", "D435Config", "renderer_params", "ensure_renderer",
           "make_render_cameras", "add_d435", "X_BC_horizontal", "R_WC_horizontal",
           "DepthNoise"]

#: Name of the RenderEngineVtk every D435 of this package renders with.
RENDERER_NAME = "modrob_vtk"
#: Half-pixel offset of Drake's RenderEngineVtk (measured with Drake 1.51, see
#: the module docstring): a camera whose CameraInfo has principal point
#: (c_x, c_y) renders pixel (u, v) along the ray through (u + 0.5, v + 0.5).
RENDER_PIXEL_OFFSET = 0.5

#: Rotation from a level "forward" frame F (x forward, y left, z up) to the
#: Drake camera frame C (z forward, x right, y down): columns are C's axes in F.
_R_FC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _check_real(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: {value!r} must be a number in {'(' if lo_open else '['}"
                         f"{lo}, {hi}]")
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        raise ValueError(f"{name}: {value!r} must lie in {'(' if lo_open else '['}{lo}, {hi}]")
    return v


@dataclasses.dataclass
class D435Config:
    """A simulated RealSense D435 depth camera (SPEC §2).

    Fields: ``width`` × ``height`` pixels (default 424×240, a scaled copy of
    the D435's 848×480 depth stream); ``fov_x_deg`` = 87, ``fov_y_deg`` = 58
    (both hold exactly: separate focal lengths, see the module docstring);
    depth range [``z_near``, ``z_far``] = [0.2, 10] m (Drake writes 0 below
    and +inf above it, the noise model turns both into 0 as the D435 does);
    ``noise``: apply the D435 noise model (:func:`~.geometry.d435_depth_noise`:
    σ(z) = 0.000611 + 0.003587·(z − 0.3515)² m times ``sigma_scale``, and a
    random ``invalid_fraction`` of pixels reading 0); ``seed``: the noise
    seed. ``clipping_near`` / ``clipping_far``: the renderer's clipping planes
    (must contain the depth range).
    """

    width: int = 424
    height: int = 240
    fov_x_deg: float = 87.0
    fov_y_deg: float = 58.0
    z_near: float = 0.2
    z_far: float = 10.0
    noise: bool = True
    invalid_fraction: float = 0.01
    sigma_scale: float = 1.0
    seed: int = 0
    clipping_near: float = 0.05
    clipping_far: float = 20.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 8 <= v <= 4096:
                raise ValueError(f"D435Config.{name}: {v!r} must be an int in [8, 4096]")
            setattr(self, name, int(v))
        self.fov_x_deg = _check_real("D435Config.fov_x_deg", self.fov_x_deg, 0.0, 170.0,
                                     lo_open=True)
        self.fov_y_deg = _check_real("D435Config.fov_y_deg", self.fov_y_deg, 0.0, 170.0,
                                     lo_open=True)
        self.z_near = _check_real("D435Config.z_near", self.z_near, 0.0, 1e3, lo_open=True)
        self.z_far = _check_real("D435Config.z_far", self.z_far, 0.0, 1e3, lo_open=True)
        if not self.z_near < self.z_far:
            raise ValueError(f"D435Config.z_near, z_far: ({self.z_near}, {self.z_far}) must "
                             "satisfy z_near < z_far")
        self.clipping_near = _check_real("D435Config.clipping_near", self.clipping_near, 0.0,
                                         self.z_near, lo_open=True)
        self.clipping_far = _check_real("D435Config.clipping_far", self.clipping_far,
                                        self.z_far, 1e4)
        if not isinstance(self.noise, bool):
            raise ValueError(f"D435Config.noise: {self.noise!r} must be True or False")
        self.invalid_fraction = _check_real("D435Config.invalid_fraction",
                                            self.invalid_fraction, 0.0, 1.0)
        self.sigma_scale = _check_real("D435Config.sigma_scale", self.sigma_scale, 0.0, 1e3)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValueError(f"D435Config.seed: {self.seed!r} must be an int ≥ 0")
        self.seed = int(self.seed)

    @property
    def focal_x(self) -> float:
        """f_x = (W/2)/tan(fov_x/2) [px]."""
        return 0.5 * self.width / math.tan(0.5 * math.radians(self.fov_x_deg))

    @property
    def focal_y(self) -> float:
        """f_y = (H/2)/tan(fov_y/2) [px]."""
        return 0.5 * self.height / math.tan(0.5 * math.radians(self.fov_y_deg))

    def camera_info(self) -> CameraInfo:
        """``CameraInfo(W, H, f_x, f_y, W/2 − 0.5, H/2 − 0.5)``: both FOVs hold."""
        return CameraInfo(self.width, self.height, self.focal_x, self.focal_y,
                          0.5 * self.width - 0.5, 0.5 * self.height - 0.5)

    def render_camera_info(self) -> CameraInfo:
        """The intrinsics handed to the renderer: :meth:`camera_info` with the
        principal point moved by +0.5 px in u and v (:data:`RENDER_PIXEL_OFFSET`),
        so that the rendered images follow :meth:`camera_info` exactly (see
        the module docstring)."""
        d = RENDER_PIXEL_OFFSET
        return CameraInfo(self.width, self.height, self.focal_x, self.focal_y,
                          0.5 * self.width - 0.5 + d, 0.5 * self.height - 0.5 + d)

    def noise_kwargs(self) -> dict[str, float]:
        """Keyword arguments of :func:`~.geometry.d435_depth_noise` for this camera."""
        return {"invalid_fraction": self.invalid_fraction, "min_range": self.z_near,
                "max_range": self.z_far, "sigma_scale": self.sigma_scale}


def renderer_params() -> RenderEngineVtkParams:
    """RenderEngineVtk parameters of this package: a white sky-coloured
    background, a sun from above (world frame, so slopes shade by their
    inclination, which the segmentation net can use) and a weak head light
    (camera frame) so that faces in the sun's shadow are not black."""
    params = RenderEngineVtkParams()
    params.default_clear_color = [0.80, 0.90, 1.00]
    params.lights = [
        LightParameter(type="directional", frame="world", direction=[0.35, 0.25, -1.0],
                       intensity=0.85),
        LightParameter(type="directional", frame="camera", direction=[0.0, 0.0, 1.0],
                       intensity=0.35),
    ]
    return params


def ensure_renderer(scene_graph: Any, name: str = RENDERER_NAME) -> str:
    """Register a RenderEngineVtk (:func:`renderer_params`) under ``name`` in
    ``scene_graph`` unless one is there already; return ``name``. Call before
    geometries are registered (e.g. before parsing models), so that they get
    perception roles in it (SceneGraph also adds later geometries to it)."""
    if not scene_graph.HasRenderer(name):
        scene_graph.AddRenderer(name, MakeRenderEngineVtk(renderer_params()))
    return name


def make_render_cameras(config: D435Config, renderer_name: str = RENDERER_NAME
                        ) -> tuple[ColorRenderCamera, DepthRenderCamera]:
    """(color/label camera, depth camera) of ``config`` on ``renderer_name``,
    sharing one ``RenderCameraCore`` (the sensor frame is the camera frame)."""
    if not isinstance(config, D435Config):
        raise ValueError(f"config: expected a D435Config, got {type(config).__name__}")
    core = RenderCameraCore(renderer_name, config.render_camera_info(),
                            ClippingRange(config.clipping_near, config.clipping_far),
                            RigidTransform())
    return (ColorRenderCamera(core, False),
            DepthRenderCamera(core, DepthRange(config.z_near, config.z_far)))


def R_WC_horizontal(yaw: float) -> RotationMatrix:
    """Orientation of a level camera looking along heading ``yaw`` [rad] (about
    world +z, 0 = world +x): optical axis C_z horizontal, C_x right, C_y down."""
    c, s = math.cos(yaw), math.sin(yaw)
    R_WF = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return RotationMatrix(R_WF @ _R_FC)


def X_BC_horizontal(p_BC: Any = (0.0, 0.0, 0.0), yaw: float = 0.0) -> RigidTransform:
    """Pose in a body frame B (x forward, z up) of a camera whose optical axis
    is horizontal (when B is level) and points along B's +x turned by ``yaw``
    about B's z; ``p_BC`` [m] is the camera origin in B."""
    p = np.asarray(p_BC, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"p_BC: {p_BC!r} must be 3 finite numbers [m]")
    if not math.isfinite(float(yaw)):
        raise ValueError(f"yaw: {yaw!r} must be finite [rad]")
    return RigidTransform(R_WC_horizontal(float(yaw)), p)


def add_d435(builder: Any, scene_graph: Any, parent_frame_id: Any, X_PC: RigidTransform,
             config: D435Config | None = None, *, name: str = "d435") -> RgbdSensor:
    """Add a D435-like ``RgbdSensor`` to ``builder`` (SPEC §2).

    The sensor frame is the camera frame C (Drake: +z forward, +x right, +y
    down) at ``X_PC`` in the geometry frame ``parent_frame_id`` (e.g.
    ``plant.GetBodyFrameIdOrThrow(body.index())``; :func:`X_BC_horizontal`
    mounts it with a horizontal optical axis). The renderer is registered
    once (:func:`ensure_renderer`) and the sensor's ``geometry_query`` input
    is connected to ``scene_graph``. Outputs: ``color_image``,
    ``depth_image_32f`` (ideal: add :class:`DepthNoise` for the noise model),
    ``label_image``, ``body_pose_in_world`` (X_WC).
    """
    config = D435Config() if config is None else config
    ensure_renderer(scene_graph)
    color, depth = make_render_cameras(config)
    sensor = builder.AddSystem(RgbdSensor(parent_frame_id, X_PC, color, depth))
    sensor.set_name(name)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor


class DepthNoise(LeafSystem):
    """Applies the D435 depth-noise model (SPEC §2) to a rendered depth image.

    Input ``depth_image`` (``ImageDepth32F``, Drake's convention: 0 too close,
    +inf too far); output ``depth_image`` (``ImageDepth32F``, D435
    convention: every invalid pixel reads 0) =
    :func:`~.geometry.d435_depth_noise` with the parameters of ``config``.

    Seeding: the noise of the image at time t is drawn from
    ``numpy.random.default_rng([seed, round(t·1e6)])`` — a pure function of
    the seed and the time, so a re-evaluated output (Drake may evaluate an
    output port several times per step) is the same image, and the same seed
    gives the same simulation. With ``config.noise = False`` the output is a
    copy of the input with invalid pixels set to 0.
    """

    def __init__(self, config: D435Config | None = None) -> None:
        super().__init__()
        self._config = D435Config() if config is None else config
        if not isinstance(self._config, D435Config):
            raise ValueError(f"config: expected a D435Config, got {type(config).__name__}")
        w, h = self._config.width, self._config.height
        self._in = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(w, h)))
        self._out = self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F(w, h)), self._CalcNoisy)

    def get_input_port_depth(self):
        """The ``depth_image`` input port."""
        return self._in

    def get_output_port_depth(self):
        """The ``depth_image`` output port."""
        return self._out

    def _CalcNoisy(self, context, output) -> None:
        img = self._in.Eval(context)
        z = np.asarray(img.data)[:, :, 0]
        cfg = self._config
        if cfg.noise:
            rng = np.random.default_rng([cfg.seed, max(0, int(round(context.get_time() * 1e6)))])
            noisy = d435_depth_noise(z, rng, **cfg.noise_kwargs())
        else:
            with np.errstate(invalid="ignore"):
                ok = np.isfinite(z) & (z >= cfg.z_near) & (z <= cfg.z_far)
            noisy = np.where(ok, z, 0.0).astype(np.float32)
        out = output.get_mutable_value()
        if out.width() != img.width() or out.height() != img.height():
            out.resize(img.width(), img.height())
        out.mutable_data[:, :, 0] = noisy
