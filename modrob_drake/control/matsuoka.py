"""Matsuoka neural-oscillator CPG (SPEC §1, "Matsuoka oscillator"; Matsuoka 1985/1987).

Pure numpy: no pydrake import. The Drake wrapper is
:class:`modrob_drake.systems.cpg.MatsuokaCpgSystem`.

Per joint ``i`` two mutually inhibiting neurons ``k ∈ {1, 2}`` with adaptation
(SPEC §1)::

    τ  du_{i,k}/dt = −u_{i,k} − β v_{i,k} − w y_{i,k'} − c Σ_j A_ij y_{j,k'} + s
    τ' dv_{i,k}/dt = −v_{i,k} + y_{i,k},        y = max(0, u)
    o_i = y_{i,1} − y_{i,2},                     θ_i = X_i + g_i · o_i

``k'`` is the other neuron of the pair. Where SPEC §1 is silent:

* **Inter-joint coupling ("Σ coupling")** is *cross inhibition* along the
  adjacency ``A``: neuron k of joint i is inhibited, with weight ``c·A_ij``,
  by the *other* neuron k' of joint j. The default ``A`` is the descending
  chain ``A_{i+1,i} = 1`` (joint i drives joint i+1; nothing drives joint 0),
  so joint 0 runs at the free oscillator's period and every following joint
  phase-locks behind its predecessor with the same lag. The lag emerges from
  the neuron dynamics and is *not* a free parameter: with β = 2.5, w = 2,
  s = 1 and c in [0.2, 1.5] we measured ≈ 0.55–0.62 rad per joint for
  τ'/τ = 2 and ≈ 0.33–0.44 rad for τ'/τ = 5 (4-joint chain, 20 s, RK4 1 ms,
  zero crossings of o); ``c < 0`` adds π (neighbours in near anti-phase).
* The output amplitude of ``o`` is proportional to the tonic input ``s``
  (the equations are homogeneous in u, v, s), ≈ 0.46 s for the defaults; the
  joint amplitude is ``g_i`` times that.
* Oscillation requires ``1 + τ/τ' < w < 1 + β`` (linearisation of the
  symmetric equilibrium, Matsuoka 1985); parameters outside raise ValueError.

Frequency (:meth:`MatsuokaParams.frequency_estimate`): the first-harmonic
(describing-function) estimate of Matsuoka (2011, "Analysis of a neural
oscillator", Biol. Cybern. 104)::

    ω ≈ (1/τ') · sqrt( ((τ + τ') β − τ w) / (τ w) )

We re-derived it: with ``u_2 = −u_1`` and ``y ≈ K u`` on the fundamental, the
imaginary part of the characteristic equation gives ``K = (τ+τ')/(w τ')`` and
the real part the ω above. (The variant ``(1/τ) sqrt(((τ+τ')β − τ'w)/(τ'w))``
swaps τ and τ' and misses the simulated period by ~11 % at τ'/τ = 2.) At
fixed τ'/τ the period is exactly proportional to τ (time scaling). Measured
accuracy of the estimate (single oscillator, β = 2.5): within 3 % for
τ'/τ <= 5 with w = 2; it under-estimates the period by ~26 % at τ'/τ = 12,
w = 2.5.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._checks import finite as _finite
from .._checks import matrix as _matrix
from .._checks import nonnegative as _nonnegative
from .._checks import positive as _positive
from .._checks import state as _state
from .._checks import vector as _vector
from .ijspeert import MAX_SUBSTEP, rk4_integrate, sequence_arguments

__all__ = ["MatsuokaParams", "MatsuokaCore", "descending_chain_adjacency"]


def descending_chain_adjacency(n: int) -> np.ndarray:
    """(n, n) descending chain: ``A_{i+1,i} = 1`` (joint i drives joint i+1), else 0."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    a = np.zeros((int(n), int(n)))
    idx = np.arange(int(n) - 1)
    a[idx + 1, idx] = 1.0
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class MatsuokaParams:
    """Parameters of the Matsuoka CPG of SPEC §1 (one neuron pair per joint).

    Fields:

    * ``gain`` g [rad per unit output], shape (n,); sets n. Any sign.
    * ``offset`` X [rad], shape (n,) or a scalar broadcast to (n,).
    * ``tau`` τ [s] > 0, rise time constant; ``tau_adapt`` τ' [s] > 0,
      adaptation time constant.
    * ``beta`` β >= 0 adaptation weight; ``inhibition`` w > 0 mutual
      inhibition inside a pair; ``1 + τ/τ' < w < 1 + β`` is required.
    * ``tonic`` s > 0, tonic input (scales the output amplitude).
    * ``coupling`` c: weight of the inter-joint cross inhibition (any sign,
      see the module docstring); ``adjacency`` (n, n) with zero diagonal or
      None for the descending chain.

    Defaults (τ = 0.1 s, τ' = 0.2 s, β = 2.5, w = 2, s = 1, c = 0.5) are
    ours; they give a period of ≈ 0.756 s and ``o`` amplitude ≈ 0.46.

    The online-changeable parameters, in the order of the ``parameters``
    input port of the Drake system, are ``[τ, τ', g_1..g_n, X_1..X_n, c]``
    (size 2n+3): see :meth:`to_vector` / :meth:`from_vector`.
    """

    gain: np.ndarray
    offset: np.ndarray | float = 0.0
    tau: float = 0.1
    tau_adapt: float = 0.2
    beta: float = 2.5
    inhibition: float = 2.0
    tonic: float = 1.0
    coupling: float = 0.5
    adjacency: np.ndarray | None = None

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        gain = _vector("gain", self.gain)
        n = gain.size
        set_("gain", gain)
        set_("offset", _vector("offset", self.offset, n, broadcast=True))
        set_("tau", _positive("tau", self.tau))
        set_("tau_adapt", _positive("tau_adapt", self.tau_adapt))
        set_("beta", _nonnegative("beta", self.beta))
        set_("inhibition", _positive("inhibition", self.inhibition))
        set_("tonic", _positive("tonic", self.tonic))
        set_("coupling", _finite("coupling", self.coupling))
        lo, hi = 1.0 + self.tau / self.tau_adapt, 1.0 + self.beta
        if not lo < self.inhibition < hi:
            raise ValueError(
                f"inhibition must satisfy 1 + tau/tau_adapt < inhibition < 1 + beta "
                f"(= {lo:.4g} < w < {hi:.4g}) for the pair to oscillate, "
                f"got {self.inhibition!r}")
        if self.adjacency is None:
            adj = descending_chain_adjacency(n)
            adj.setflags(write=False)
        else:
            adj = _matrix("adjacency", self.adjacency, n)
            if np.any(np.diag(adj) != 0.0):
                raise ValueError(f"adjacency must have a zero diagonal, got {np.diag(adj)!r}")
        set_("adjacency", adj)

    @property
    def num_joints(self) -> int:
        """n, the number of neuron pairs (joints)."""
        return int(self.gain.size)

    @property
    def vector_size(self) -> int:
        """Size 2n+3 of :meth:`to_vector`."""
        return 2 * self.num_joints + 3

    def angular_frequency_estimate(self) -> float:
        """ω ≈ (1/τ') sqrt(((τ+τ')β − τw)/(τw)) [rad/s] (Matsuoka 2011, first harmonic)."""
        tau, tau_a, b, w = self.tau, self.tau_adapt, self.beta, self.inhibition
        return math.sqrt(((tau + tau_a) * b - tau * w) / (tau * w)) / tau_a

    def frequency_estimate(self) -> float:
        """ω/2π [Hz] of the free oscillator (see :meth:`angular_frequency_estimate`)."""
        return self.angular_frequency_estimate() / (2.0 * math.pi)

    def period_estimate(self) -> float:
        """2π/ω [s] of the free oscillator (see :meth:`angular_frequency_estimate`)."""
        return 2.0 * math.pi / self.angular_frequency_estimate()

    def with_period(self, period: float) -> "MatsuokaParams":
        """These parameters with τ and τ' scaled (ratio kept) to the estimated ``period`` [s].

        At fixed τ'/τ the true period scales exactly with τ, so this also
        scales the simulated period by ``period / period_estimate()``.
        """
        k = _positive("period", period) / self.period_estimate()
        return dataclasses.replace(self, tau=self.tau * k, tau_adapt=self.tau_adapt * k)

    def to_vector(self) -> np.ndarray:
        """``[τ, τ', g_1..g_n, X_1..X_n, c]`` (size 2n+3), the ``parameters`` port layout."""
        return np.concatenate([[self.tau, self.tau_adapt], self.gain, self.offset,
                               [self.coupling]])

    @classmethod
    def from_vector(cls, vector, template: "MatsuokaParams | None" = None,
                    **kwargs) -> "MatsuokaParams":
        """Inverse of :meth:`to_vector`.

        The structure (β, w, s, adjacency) comes from ``template``, or the
        defaults overridden by ``kwargs``. ValueError names the field.
        """
        v = np.asarray(vector, dtype=float)
        if v.ndim != 1 or v.size < 5 or v.size % 2 == 0:
            raise ValueError(
                f"parameter vector must be 1-D of odd size 2n+3 >= 5, got shape {v.shape}")
        n = (v.size - 3) // 2
        fields = dict(tau=v[0], tau_adapt=v[1], gain=v[2:2 + n], offset=v[2 + n:2 + 2 * n],
                      coupling=v[-1])
        if template is not None:
            if template.num_joints != n:
                raise ValueError(
                    f"parameter vector must have size {template.vector_size} "
                    f"(2n+3, n={template.num_joints}), got size {v.size}")
            return dataclasses.replace(template, **fields, **kwargs)
        return cls(**fields, **kwargs)

    def with_vector(self, vector) -> "MatsuokaParams":
        """These parameters with ``[τ, τ', g, X, c]`` replaced by ``vector``."""
        return type(self).from_vector(vector, template=self)


class MatsuokaCore:
    """Matsuoka CPG dynamics of SPEC §1 (stateless: state and params are passed in).

    State layout (size 4n): ``[u_1 (n), u_2 (n), v_1 (n), v_2 (n)]``.
    The default initial state (:meth:`default_state`) is ``u = 0``,
    ``v_2 = 0`` and ``v_1 = 0.1 s``: ``u = 0`` makes ``y = 0`` so the set-point
    starts at ``θ = X``, ``θ̇ = 0``; the small adaptation asymmetry breaks the
    (invariant, unstable) symmetric solution ``u_1 = u_2``, which otherwise
    never starts to oscillate in exact arithmetic.
    """

    @staticmethod
    def state_size(n: int) -> int:
        """4n."""
        return 4 * int(n)

    @staticmethod
    def default_state(params: MatsuokaParams) -> np.ndarray:
        """``u = 0``, ``v_1 = 0.1 s``, ``v_2 = 0`` (see the class docstring)."""
        n = params.num_joints
        s = np.zeros(4 * n)
        s[2 * n:3 * n] = 0.1 * params.tonic
        return s

    def _check(self, state, params):
        if not isinstance(params, MatsuokaParams):
            raise ValueError(f"params must be MatsuokaParams, got {type(params).__name__}")
        return _state("state", state, 4 * params.num_joints)

    @staticmethod
    def _rates(state, params):
        n = params.num_joints
        u1, u2, v1, v2 = state[:n], state[n:2 * n], state[2 * n:3 * n], state[3 * n:]
        y1, y2 = np.maximum(u1, 0.0), np.maximum(u2, 0.0)
        cw = params.coupling * params.adjacency
        b, w, s = params.beta, params.inhibition, params.tonic
        du1 = (-u1 - b * v1 - w * y2 - cw @ y2 + s) / params.tau
        du2 = (-u2 - b * v2 - w * y1 - cw @ y1 + s) / params.tau
        dv1 = (-v1 + y1) / params.tau_adapt
        dv2 = (-v2 + y2) / params.tau_adapt
        return du1, du2, dv1, dv2

    def derivatives(self, state, params: MatsuokaParams) -> np.ndarray:
        """d(state)/dt of SPEC §1 (Matsuoka), layout as the state."""
        s = self._check(state, params)
        return np.concatenate(self._rates(s, params))

    def output(self, state, params: MatsuokaParams) -> tuple[np.ndarray, np.ndarray]:
        """``θ = X + g (y_1 − y_2)`` and ``θ̇ = g (ẏ_1 − ẏ_2)``, each (n,).

        ``ẏ_k = u̇_k`` where ``u_k > 0`` and 0 elsewhere (the right derivative
        of max(0, u) except exactly at a switching instant).
        """
        s = self._check(state, params)
        n = params.num_joints
        u1, u2 = s[:n], s[n:2 * n]
        du1, du2, _, _ = self._rates(s, params)
        y1, y2 = np.maximum(u1, 0.0), np.maximum(u2, 0.0)
        dy1, dy2 = np.where(u1 > 0.0, du1, 0.0), np.where(u2 > 0.0, du2, 0.0)
        return params.offset + params.gain * (y1 - y2), params.gain * (dy1 - dy2)

    def step(self, state, params: MatsuokaParams, dt: float) -> np.ndarray:
        """The state after ``dt`` seconds: fixed-step RK4.

        Substeps are at most ``min(MAX_SUBSTEP, min(τ, τ')/10)`` so fast neurons stay
        well inside RK4's stability region.
        """
        s = self._check(state, params)
        h = min(MAX_SUBSTEP, 0.1 * min(params.tau, params.tau_adapt))
        return rk4_integrate(lambda z: np.concatenate(self._rates(z, params)), s, dt, h)

    def output_sequence(self, state, params: MatsuokaParams, dt: float,
                        count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` control periods open loop: the set-points and the state after them.

        Row k of the (count, 2n) result is ``[θ; θ̇]`` of :meth:`output` at
        ``x_k``, with ``x_0 = state`` and ``x_{k+1} =`` :meth:`step` ``(x_k, dt)``
        (SPEC §1): what the Drake system's periodic update writes, period by
        period; the second result is ``x_count``. The same arithmetic as
        ``output`` and ``step`` called in turn, so the same values bit for bit
        (``tests/test_playback.py``), validated once instead of at every
        period, with ``c·A`` formed once and RK4's first stage reused for θ̇
        (``output``'s rates at ``x_k`` are that stage).
        """
        x, dt, count = sequence_arguments(self._check(state, params), dt, count)
        n = params.num_joints
        cw = params.coupling * params.adjacency
        b, w, s = params.beta, params.inhibition, params.tonic
        tau, tau_a, gain, offset = params.tau, params.tau_adapt, params.gain, params.offset
        maximum, where, concat = np.maximum, np.where, np.concatenate

        def rates(z):
            # _rates (SPEC §1), the same expressions; also returns y1, y2.
            u1, u2, v1, v2 = z[:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:]
            y1, y2 = maximum(u1, 0.0), maximum(u2, 0.0)
            du1 = (-u1 - b * v1 - w * y2 - cw @ y2 + s) / tau
            du2 = (-u2 - b * v2 - w * y1 - cw @ y1 + s) / tau
            dv1 = (-v1 + y1) / tau_a
            dv2 = (-v2 + y2) / tau_a
            return concat((du1, du2, dv1, dv2)), y1, y2

        # step's substeps: rk4_integrate with max_substep min(MAX_SUBSTEP, min(τ, τ')/10).
        max_substep = min(MAX_SUBSTEP, 0.1 * min(tau, tau_a))
        m = max(1, int(math.ceil(dt / max_substep - 1e-9)))
        h = dt / m
        out = np.empty((count, 2 * n))
        for k in range(count):
            k1, y1, y2 = rates(x)
            u1, u2 = x[:n], x[n:2 * n]
            dy1, dy2 = where(u1 > 0.0, k1[:n], 0.0), where(u2 > 0.0, k1[n:2 * n], 0.0)
            out[k, :n] = offset + gain * (y1 - y2)
            out[k, n:] = gain * (dy1 - dy2)
            for sub in range(m):
                if sub:
                    k1 = rates(x)[0]
                k2 = rates(x + 0.5 * h * k1)[0]
                k3 = rates(x + 0.5 * h * k2)[0]
                k4 = rates(x + h * k3)[0]
                x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return out, x
