"""Centralised gait table, the open-loop baseline of SPEC §1 (Yim/PolyBot, Bongard).

Pure numpy/scipy: no pydrake import. The Drake wrapper is
:class:`modrob_drake.systems.gait_table.GaitTableSystem`.

A gait table is a finite sequence of joint-angle keyframes ``q_k`` (K, n)
at times ``t_k`` in one period ``T``, played periodically and interpolated.
SPEC §1 does not say how to interpolate; we offer piecewise ``"linear"`` and
periodic ``"cubic"`` (``scipy.interpolate.CubicSpline(bc_type="periodic")``,
C² across the wrap) interpolation. With no explicit times the keyframes sit
at equally spaced phases ``t_k = k T / K``.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline

from .._checks import positive as _positive

__all__ = ["GaitTableCore"]

_INTERPOLATIONS = ("linear", "cubic")


class GaitTableCore:
    """Periodic, interpolated joint-angle keyframes (SPEC §1 gait-table baseline).

    Args:
        keyframes: (K, n) joint angles [rad], K >= 2 keyframes, n >= 1 joints.
        period: T [s] > 0, duration of one cycle.
        times: optional (K,) keyframe times [s], strictly increasing in
            ``[0, T)``; default ``k T / K``. After ``t_{K−1}`` the table
            returns to ``q_0`` at ``T``.
        interpolation: ``"cubic"`` (default; periodic cubic spline) or
            ``"linear"``.

    ``position(t)`` / ``velocity(t)`` accept a scalar (-> (n,)) or an array of
    times (-> (len(t), n)); any real t, the table repeats with period T.
    """

    def __init__(self, keyframes, period: float, *, times=None, interpolation: str = "cubic"):
        q = np.array(keyframes, dtype=float)
        if q.ndim != 2 or q.shape[0] < 2 or q.shape[1] < 1:
            raise ValueError(
                f"keyframes must have shape (K, n) with K >= 2, n >= 1, got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"keyframes must be finite, got {q!r}")
        self._period = _positive("period", period)
        k = q.shape[0]
        if times is None:
            t = np.arange(k) * (self._period / k)
        else:
            t = np.array(times, dtype=float)
            if t.shape != (k,):
                raise ValueError(f"times must have shape ({k},), got {t.shape}")
            if not np.all(np.isfinite(t)) or t[0] < 0.0 or t[-1] >= self._period:
                raise ValueError(
                    f"times must lie in [0, period={self._period}), got {t!r}")
            if np.any(np.diff(t) <= 0.0):
                raise ValueError(f"times must be strictly increasing, got {t!r}")
        if interpolation not in _INTERPOLATIONS:
            raise ValueError(
                f"interpolation must be one of {_INTERPOLATIONS}, got {interpolation!r}")
        self._interpolation = interpolation
        q.setflags(write=False)
        t.setflags(write=False)
        self._keyframes, self._times = q, t
        # One period [t_0, t_0 + T] with q_0 repeated at the end closes the loop.
        t_ext = np.append(t, t[0] + self._period)
        q_ext = np.vstack([q, q[:1]])
        self._t0 = float(t[0])
        if interpolation == "cubic":
            self._pos = CubicSpline(t_ext, q_ext, axis=0, bc_type="periodic")
        else:
            self._pos = make_interp_spline(t_ext, q_ext, k=1, axis=0)
        self._vel = self._pos.derivative()

    # -- properties ----------------------------------------------------------
    @property
    def keyframes(self) -> np.ndarray:
        """(K, n) keyframes [rad] (read-only)."""
        return self._keyframes

    @property
    def times(self) -> np.ndarray:
        """(K,) keyframe times [s] in [0, T) (read-only)."""
        return self._times

    @property
    def period(self) -> float:
        """T [s]."""
        return self._period

    @property
    def interpolation(self) -> str:
        """``"linear"`` or ``"cubic"``."""
        return self._interpolation

    @property
    def num_joints(self) -> int:
        """n."""
        return int(self._keyframes.shape[1])

    # -- parameter vector (optimisation, SPEC §1) ----------------------------
    @property
    def vector_size(self) -> int:
        """Size of :meth:`to_vector`: 1 + K·n."""
        return 1 + self._keyframes.size

    def to_vector(self) -> np.ndarray:
        """``[T, q_00 .. q_0(n-1), q_10 .. q_(K-1)(n-1)]``: period and keyframes, row by row."""
        return np.concatenate([[self._period], self._keyframes.ravel()])

    def with_vector(self, vector) -> "GaitTableCore":
        """A table of the same shape from a :meth:`to_vector` layout (validated).

        The keyframe times keep their share of the period (they scale with T).
        """
        v = np.asarray(vector, dtype=float)
        if v.shape != (self.vector_size,):
            raise ValueError(f"gait table vector must have size {self.vector_size}, "
                             f"got shape {v.shape}")
        T = _positive("period", v[0])
        return GaitTableCore(v[1:].reshape(self._keyframes.shape), T,
                         times=self._times * (T / self._period),
                         interpolation=self._interpolation)

    # -- evaluation ----------------------------------------------------------
    def _wrap(self, t):
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError(f"t must be finite, got {t!r}")
        return self._t0 + np.mod(t - self._t0, self._period)

    def position(self, t) -> np.ndarray:
        """Joint angles at time(s) ``t`` [rad]: the keyframe at a keyframe time."""
        return np.asarray(self._pos(self._wrap(t)))

    def velocity(self, t) -> np.ndarray:
        """Joint rates at time(s) ``t`` [rad/s].

        Linear: the slope of the segment ``t`` lies in (right-continuous at
        keyframes).
        """
        return np.asarray(self._vel(self._wrap(t)))

    def desired_state(self, t: float) -> np.ndarray:
        """``[θ(t); θ̇(t)]`` (2n,), the ``desired_state`` port layout."""
        return np.concatenate([self.position(float(t)), self.velocity(float(t))])
