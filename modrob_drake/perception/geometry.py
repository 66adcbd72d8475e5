"""Depth image → 3-D points, a D435 depth-noise model, lens undistortion.

SPEC §2 (report §2), stage 1a and the pre-step:

- :func:`points_from_depth` back-projects a z-depth image to world points,
  report eq. (1)–(2) with SPEC corrections (a) (z-depth, not range) and (b)
  (exact pinhole); the report's own model stays available for measuring its
  error.
- :func:`d435_depth_noise` applies a stated RealSense-D435-like noise model to
  an ideal (Drake-rendered) depth image.
- :func:`undistort_depth` / :func:`undistort_image` remove lens distortion
  with OpenCV (the report's pre-step, Devernay–Faugeras); identity for Drake's
  ideal camera.

Pixel convention (Drake ``CameraInfo`` docs, glossary "image frame"): *the
centre of the pixel in the first row and first column is at (u=0, v=0)*, so
``u`` is the column index and ``v`` the row index with no half-pixel offset,
and a centred camera has ``c_x = W/2 − 0.5``, ``c_y = H/2 − 0.5`` (what
``CameraInfo(width, height, fov_y)`` sets). Camera frame C: +z along the
optical axis, +x right, +y down in the image.
"""

from __future__ import annotations

import functools
from typing import Any

import cv2
import numpy as np

__all__ = [
    "MODELS",
    "D435_SIGMA_COEFFS",
    "camera_intrinsics",
    "points_from_depth",
    "d435_depth_sigma",
    "d435_depth_noise",
    "undistort_depth",
    "undistort_image",
]

#: Back-projection models accepted by :func:`points_from_depth`.
MODELS = ("pinhole", "report", "report_range")

#: σ(z) = a + b·(z − c)² [m] — the quadratic axial-noise law of ANYbotics'
#: elevation_mapping ``StructuredLightSensorProcessor`` (normal factors a, b,
#: c), with the D435 coefficients named in the project brief.
D435_SIGMA_COEFFS = (0.000611, 0.003587, 0.3515)


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def _as_depth_array(depth: Any, name: str = "depth") -> np.ndarray:
    """Return ``depth`` as a 2-D float array; accept (H, W) or (H, W, 1)
    (``ImageDepth32F.data``) and Drake image objects with ``.data``."""
    if hasattr(depth, "data") and not isinstance(depth, np.ndarray):
        depth = depth.data
    arr = np.asarray(depth)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"{name}: expected a non-empty (H, W) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"{name}: expected a float array (metres), got dtype {arr.dtype}")
    return arr


def camera_intrinsics(camera_info: Any) -> dict[str, float]:
    """Read width, height, f_x, f_y, c_x, c_y, fov_x, fov_y (radians) from a
    ``pydrake.systems.sensors.CameraInfo``."""
    try:
        return dict(
            width=int(camera_info.width()), height=int(camera_info.height()),
            focal_x=float(camera_info.focal_x()), focal_y=float(camera_info.focal_y()),
            center_x=float(camera_info.center_x()), center_y=float(camera_info.center_y()),
            fov_x=float(camera_info.fov_x()), fov_y=float(camera_info.fov_y()))
    except AttributeError as exc:  # pragma: no cover - message only
        raise ValueError(
            f"camera_info: expected a pydrake CameraInfo, got {type(camera_info).__name__}") from exc


_EYE3 = np.eye(3)
_ORTHO_TOL = 1e-9 + 1e-5 * _EYE3


def _pose_matrix(X_WC: Any) -> tuple[np.ndarray, np.ndarray]:
    """(R_WC, p_WC) from a pydrake ``RigidTransform`` or a (4, 4) array."""
    if hasattr(X_WC, "rotation") and hasattr(X_WC, "translation"):
        R = np.asarray(X_WC.rotation().matrix(), dtype=float)
        p = np.asarray(X_WC.translation(), dtype=float).reshape(3)
        return R, p
    M = np.asarray(X_WC, dtype=float)
    if M.shape != (4, 4):
        raise ValueError(f"X_WC: expected a RigidTransform or a (4, 4) matrix, got shape {M.shape}")
    R = M[:3, :3]
    # np.allclose(R Rᵀ, I, atol=1e-9) (its rtol 1e-5 on the unit diagonal) and
    # det R > 0 by cofactor expansion, written out: the same tests without the two calls
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    if not (np.abs(R @ R.T - _EYE3) <= _ORTHO_TOL).all() \
            or a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) <= 0:
        raise ValueError("X_WC: the rotation block is not a proper rotation matrix")
    return R, M[:3, 3].copy()


# --------------------------------------------------------------------------
# stage 1a: pixel → point
# --------------------------------------------------------------------------

def points_from_depth(depth: Any, camera_info: Any, X_WC: Any, *, model: str = "pinhole",
                      mask: np.ndarray | None = None) -> np.ndarray:
    """Back-project a depth image to world points P = X_WC · p_C (report eq. 1–2).

    Parameters
    ----------
    depth
        (H, W) float z-depth in metres, Drake's ``RgbdSensor`` convention
        (0 = too close / invalid, +inf = too far, NaN = invalid); (H, W, 1) and
        ``ImageDepth32F`` are accepted. Invalid pixels (0, ±inf, NaN, < 0) are
        dropped. For ``model="report_range"`` the values are read as ranges.
    camera_info
        ``pydrake.systems.sensors.CameraInfo`` of the image; its size must
        match ``depth``.
    X_WC
        pose of the camera frame C in the world W (``RigidTransform`` or a
        (4, 4) homogeneous matrix).
    model
        - ``"pinhole"`` (default; SPEC §2 corrections (a)+(b)): exact pinhole
          of ``CameraInfo``, x = (u − c_x)/f_x · z, y = (v − c_y)/f_y · z, with
          u the column and v the row index (Drake: the centre of pixel (0, 0)
          is at (u, v) = (0, 0)).
        - ``"report"``: the report's angle-linear model, eq. (1)–(2), read with
          z-depth (correction (a)): ang_x = (i_x − W/2)·α/W,
          ang_y = (i_y − H/2)·β/H, r = (tan ang_x, tan ang_y, 1), R = r · z,
          with α = ``fov_x``, β = ``fov_y`` and i_x = u + 0.5, i_y = v + 0.5
          (the pixel centre measured from the image's outer corner, so that
          the image centre W/2 is Drake's principal point c_x = W/2 − 0.5 of a
          centred camera and the only error left is the angle-linear law
          itself; the literal integer index would add a half-pixel shift).
        - ``"report_range"``: the literal report, R = r/|r| · D with D the
          pixel value read as a range along the ray.
    mask
        optional (H, W) bool array: only these pixels are used (e.g. a label
        image's surface mask).

    Returns
    -------
    (N, 3) float64 array of world points, in row-major pixel order.

    The report's model vs the pinhole (``CameraInfo(424, 240, fov_y=58°)``,
    fov_x = 88.8°): with α = fov_x both agree at the centre and at the image
    edge and in between the angle-linear law puts points too close to the
    axis, by up to 8.6 % of z laterally (column 82 of 424) and 1.9 % of z
    vertically — 8.8 cm at 1 m.
    Time (2-core development VM, 84 k valid pixels of 424×240): 2–4 ms.
    """
    z_img = _as_depth_array(depth)
    if model not in MODELS:
        raise ValueError(f"model: {model!r} is not one of {MODELS}")
    intr = camera_intrinsics(camera_info)
    H, W = z_img.shape
    if (W, H) != (intr["width"], intr["height"]):
        raise ValueError(
            f"depth: shape (H, W) = {(H, W)} does not match camera_info "
            f"(height, width) = {(intr['height'], intr['width'])}")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != (H, W) or mask.dtype != bool:
            raise ValueError(f"mask: expected a bool array of shape {(H, W)}, "
                             f"got {mask.dtype} {mask.shape}")
        # The mask's pixels first, then their validity (the same pixels, in
        # the same row-major order, without testing the whole image); flat
        # indices: a 2-D np.nonzero and gather cost 4x more.
        flat = np.flatnonzero(mask)
        z = z_img.ravel()[flat]
        ok = np.isfinite(z) & (z > 0)
        flat, z = flat[ok], z[ok].astype(np.float64)
    else:
        flat = np.flatnonzero(np.isfinite(z_img) & (z_img > 0))
        z = z_img.ravel()[flat].astype(np.float64)
    v_idx, u_idx = np.divmod(flat, W)
    if model == "pinhole":
        # x = (u − c_x)·z/f_x, y = (v − c_y)·z/f_y, with (u − c_x) from a per-column table
        p_C = np.empty((len(z), 3))
        np.multiply((np.arange(W) - intr["center_x"])[u_idx], z / intr["focal_x"], out=p_C[:, 0])
        np.multiply((np.arange(H) - intr["center_y"])[v_idx], z / intr["focal_y"], out=p_C[:, 1])
        p_C[:, 2] = z
    else:
        # Report eq. (1): per-column / per-row tables, then gather.
        ang_x = (np.arange(W) + 0.5 - W / 2.0) * (intr["fov_x"] / W)
        ang_y = (np.arange(H) + 0.5 - H / 2.0) * (intr["fov_y"] / H)
        rx = np.tan(ang_x)[u_idx]
        ry = np.tan(ang_y)[v_idx]
        if model == "report":        # eq. (2) with correction (a): R = r · z
            p_C = np.column_stack((rx * z, ry * z, z))
        else:                        # literal eq. (2): R = r/|r| · D
            s = z / np.sqrt(rx * rx + ry * ry + 1.0)
            p_C = np.column_stack((rx * s, ry * s, s))
    R_WC, p_WC = _pose_matrix(X_WC)
    return p_C @ R_WC.T + p_WC


# --------------------------------------------------------------------------
# noise model
# --------------------------------------------------------------------------

def d435_depth_sigma(z: np.ndarray | float, *, sigma_scale: float = 1.0) -> np.ndarray:
    """Standard deviation [m] of the D435 z-depth error at z-depth ``z`` [m].

    σ(z) = sigma_scale · (0.000611 + 0.003587 · (z − 0.3515)²), the quadratic
    structured-light law of ANYbotics' elevation_mapping with D435
    coefficients (SPEC §2: RMS error growing with the square of distance). What it gives: σ(1 m) = 2.1 mm,
    σ(2 m) = 10.4 mm = 0.52 % of 2 m, σ(4 m) = 48 mm. Intel's datasheet bound
    "≤ 2 % at 2 m" is an upper limit, ≈ 3.9× this model; pass
    ``sigma_scale=3.86`` to reproduce it (σ(2 m) = 40 mm).
    """
    if not (np.isfinite(sigma_scale) and sigma_scale >= 0):
        raise ValueError(f"sigma_scale: {sigma_scale!r} must be finite and ≥ 0")
    a, b, c = D435_SIGMA_COEFFS
    z = np.asarray(z, dtype=np.float64)
    return sigma_scale * (a + b * (z - c) ** 2)


def d435_depth_noise(depth: Any, rng: np.random.Generator, *, invalid_fraction: float = 0.01,
                     min_range: float = 0.2, max_range: float = 10.0,
                     sigma_scale: float = 1.0) -> np.ndarray:
    """Turn an ideal z-depth image into a D435-like one (SPEC §2 noise model).

    - Pixels whose *true* depth is invalid (0, inf, NaN) or outside
      [``min_range``, ``max_range``] read 0: the D435 reports 0 for every
      invalid pixel, too close and too far alike (unlike Drake's ``RgbdSensor``,
      which writes +inf for too far).
    - Valid pixels get Gaussian axial noise z + σ(z)·ξ, ξ ~ N(0, 1), with σ from
      :func:`d435_depth_sigma`; a noisy value ≤ 0 reads 0.
    - A random ``invalid_fraction`` of all pixels (independently, uniform over
      the image; default 1 %, the order of the D435's fill-rate loss on
      textured surfaces) reads 0.

    Draws exactly one normal and one uniform number per pixel from ``rng``
    (a ``numpy.random.Generator``), so the same seed gives the same image.
    Returns a float32 (H, W) array.
    """
    z = _as_depth_array(depth).astype(np.float64)
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if not (0.0 <= invalid_fraction <= 1.0):
        raise ValueError(f"invalid_fraction: {invalid_fraction!r} must be in [0, 1]")
    if not (0.0 <= min_range < max_range):
        raise ValueError(f"min_range, max_range: ({min_range!r}, {max_range!r}) must satisfy "
                         "0 ≤ min_range < max_range")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z >= min_range) & (z <= max_range)
    xi = rng.standard_normal(z.shape)
    drop = rng.random(z.shape) < invalid_fraction
    z_safe = np.where(valid, z, 0.0)
    noisy = z_safe + d435_depth_sigma(z_safe, sigma_scale=sigma_scale) * xi
    keep = valid & ~drop & (noisy > 0)
    return np.where(keep, noisy, 0.0).astype(np.float32)


# --------------------------------------------------------------------------
# undistortion (pre-step)
# --------------------------------------------------------------------------

def _intrinsic_matrix(K: Any) -> np.ndarray:
    if hasattr(K, "intrinsic_matrix"):
        K = K.intrinsic_matrix()
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"K: expected a finite 3×3 intrinsic matrix with f_x, f_y > 0, got {K!r}")
    return K


def _dist_coeffs(dist_coeffs: Any) -> np.ndarray:
    d = np.asarray(dist_coeffs, dtype=np.float64).ravel()
    if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
        raise ValueError(f"dist_coeffs: expected 4, 5, 8, 12 or 14 finite OpenCV coefficients "
                         f"(k1, k2, p1, p2[, k3, ...]), got {d!r}")
    return d


@functools.lru_cache(maxsize=8)
def _undistort_maps(K_bytes: bytes, d_bytes: bytes, width: int, height: int):
    K = np.frombuffer(K_bytes, dtype=np.float64).reshape(3, 3)
    d = np.frombuffer(d_bytes, dtype=np.float64)
    return cv2.initUndistortRectifyMap(K, d, None, K, (width, height), cv2.CV_32FC1)


def _remap(img: np.ndarray, K: Any, dist_coeffs: Any, interpolation: int,
           border_value: float) -> np.ndarray:
    K = _intrinsic_matrix(K)
    d = _dist_coeffs(dist_coeffs)
    if not np.any(d):
        return img.copy()
    H, W = img.shape[:2]
    map1, map2 = _undistort_maps(K.tobytes(), d.tobytes(), W, H)
    return cv2.remap(img, map1, map2, interpolation=interpolation,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=border_value)


def undistort_depth(depth: Any, K: Any, dist_coeffs: Any) -> np.ndarray:
    """Remove lens distortion from a depth image (SPEC §2 pre-step).

    ``K``: 3×3 intrinsic matrix (or a ``CameraInfo``); ``dist_coeffs``: OpenCV
    coefficients (k1, k2, p1, p2[, k3, ...]). The output keeps ``K`` (no new
    camera matrix), built with ``cv2.initUndistortRectifyMap`` + ``cv2.remap``
    with **nearest** interpolation, so every output value is a value of the
    input (no fake depths mixed across edges); pixels that map outside the
    input read 0 (invalid). All-zero coefficients (Drake's ideal camera)
    return an exact copy.
    """
    z = _as_depth_array(depth)
    return _remap(z, K, dist_coeffs, cv2.INTER_NEAREST, 0.0)


def undistort_image(image: np.ndarray, K: Any, dist_coeffs: Any, *,
                    interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """Remove lens distortion from a colour / grey / label image (SPEC §2 pre-step).

    Same maps as :func:`undistort_depth`; bilinear by default, pass
    ``interpolation=cv2.INTER_NEAREST`` for label images. Outside pixels read
    0. All-zero coefficients return an exact copy.
    """
    img = np.asarray(image)
    if img.ndim not in (2, 3) or img.size == 0:
        raise ValueError(f"image: expected an (H, W) or (H, W, C) array, got shape {img.shape}")
    return _remap(img, K, dist_coeffs, interpolation, 0)
