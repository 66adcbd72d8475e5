"""Route geometry (SPEC §5): the route's vertices in the world and heights along it.

The route is the polyline the report's score measures against (SPEC §5:
``d_t`` the distance to it, ``s_t`` the arc length along it). The score's own
functions live in :mod:`modrob_drake.metrics`; this module places a
scenario's route in the world and reads the terrain height along a course's
route (its sidecar's ``route`` samples, z = terrain height).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["route_in_world", "highest_point_near", "route_segment_lengths", "route_length"]


def route_segment_lengths(route: np.ndarray) -> np.ndarray:
    """Horizontal length of each segment of the route polyline ``route`` (M, 2|3): (M-1,).

    ``np.hypot`` of the xy steps: the score's own definition (SPEC §5, eq. 18's
    ``L_base`` is their sum), which every route length in the package uses.
    """
    xy = np.asarray(route, dtype=float)[:, :2]
    return np.hypot(*np.diff(xy, axis=0).T)


def route_length(route: np.ndarray) -> float:
    """``L_base``: the horizontal length of the route polyline (SPEC §5, eq. 18) [m]."""
    return float(np.sum(route_segment_lengths(route)))


def route_in_world(route, p_WScm0: np.ndarray, yaw: float) -> np.ndarray:
    """Route vertices (M, 3) in the world of a scenario's ``route`` (``RouteSpec``).

    ``frame: world`` vertices are returned as given (z = 0 when 2-D);
    ``frame: start`` vertices are relative to the start centre of mass
    ``p_WScm0`` and heading ``yaw`` [rad] (rotated by yaw about z, shifted by
    the CoM's xy).
    """
    pts = np.array([list(p) + [0.0] * (3 - len(p)) for p in route.points], dtype=float)
    if route.frame == "world":
        return pts
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = pts @ R.T
    out[:, :2] += p_WScm0[:2]
    return out


def highest_point_near(route, x0: float, half_length: float) -> float:
    """Highest z of the route samples with ``|x − x0| <= half_length`` (0 if none).

    With a course's route (z = terrain height along it): the highest terrain
    under a formation of length ``half_length`` whose root is at ``x0``, where
    a floating formation starts resting.
    """
    route = np.asarray(route, dtype=float)
    near = (route[:, 0] >= x0 - half_length) & (route[:, 0] <= x0 + half_length)
    return float(route[near, 2].max()) if np.any(near) else 0.0
