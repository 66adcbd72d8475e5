"""Target trajectories for the learned IK (report §3): what the working point follows."""

from __future__ import annotations

import numpy as np

__all__ = ["circle_trajectory"]


def circle_trajectory(center, radius: float, normal, period: float, duration: float):
    """p_target(t): a circle of ``radius`` about ``center`` in the plane normal to ``normal``.

    One turn per ``period`` [s], covering ``[0, duration + period]``, as a
    shape-preserving cubic ``PiecewisePolynomial`` through 50 points per
    turn (the target of a ``!LearnedIk`` scenario, in the m0 frame).
    """
    from pydrake.trajectories import PiecewisePolynomial

    n = np.asarray(normal, dtype=float)
    n /= np.linalg.norm(n)
    a = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    turns = duration / period
    t = np.linspace(0.0, duration + period, int(50 * (turns + 1)) + 2)
    w = 2 * np.pi * t / period
    pts = (np.asarray(center)[:, None] + radius * (np.outer(a, np.cos(w))
                                                   + np.outer(b, np.sin(w))))
    return PiecewisePolynomial.CubicShapePreserving(t, pts, zero_end_point_derivatives=False)
