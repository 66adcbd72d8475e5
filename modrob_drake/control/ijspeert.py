"""Ijspeert phase-oscillator CPG (SPEC §1, "CPG"; Ijspeert 2007, Sproewitz 2008).

Pure numpy: no pydrake import. The Drake wrapper is
:class:`modrob_drake.systems.cpg.IjspeertCpgSystem`.

For oscillator ``i`` of ``n`` (SPEC §1)::

    dφ_i/dt   = 2π ν + Σ_j w_ij r_j sin(φ_j − φ_i − ϕ_ij)
    d²r_i/dt² = a_r ( a_r/4 (R_i − r_i) − dr_i/dt )
    d²x_i/dt² = a_x ( a_x/4 (X_i − x_i) − dx_i/dt )
    θ_i       = x_i + r_i cos φ_i                       (joint set-point)

Where SPEC §1 is silent we do as follows (and say so in the docstrings):

* one frequency ν for all oscillators (SPEC writes ν_i);
* ``w_ij = coupling · A_ij`` with ``A`` the adjacency (a chain by default:
  nearest neighbours, both directions);
* the phase-bias matrix is ``ϕ_ij = phase_lag · P_ij`` with ``P`` a fixed
  antisymmetric *pattern*. The chain pattern is ``P_{i+1,i} = +1``,
  ``P_{i,i+1} = −1``, so in the locked state ``φ_i − φ_{i+1} = phase_lag``:
  joint ``i+1`` lags joint ``i`` by ``phase_lag`` and, for ``phase_lag > 0``,
  the wave travels from joint 0 towards joint n−1. An explicit matrix
  (:meth:`IjspeertParams.from_phase_bias`) is stored as the pattern with
  ``phase_lag = 1``, so the scalar ϕ of the parameter vector scales it;
* the phase is not wrapped (only differences and cos/sin of it matter).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from .._checks import finite as _finite
from .._checks import matrix as _matrix
from .._checks import nonnegative as _nonnegative
from .._checks import positive as _positive
from .._checks import state as _state
from .._checks import vector as _vector

__all__ = [
    "IjspeertParams",
    "IjspeertCore",
    "rk4_integrate",
    "chain_adjacency",
    "MAX_SUBSTEP",
    "sequence_arguments",
]

#: Largest RK4 substep [s] used by the ``step`` methods of the CPG cores.
# RK4 substep bound. 20 ms: one RK4 step per 50 Hz control update. For the
# default gains (a_r = a_x = 20 1/s, eigenvalues -10 1/s: h·λ = -0.2) the
# set-points after 5 s match 2 ms substeps to 3e-11 rad, at a tenth of the
# cost; `tests/test_cpg.py` checks the accuracy against a DOP853 solution.
MAX_SUBSTEP = 0.02


def chain_adjacency(n: int) -> np.ndarray:
    """(n, n) adjacency of a chain: ``A_ij = 1`` for ``|i − j| = 1``, else 0."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    n = int(n)
    a = np.zeros((n, n))
    idx = np.arange(n - 1)
    a[idx, idx + 1] = 1.0
    a[idx + 1, idx] = 1.0
    return a


def _chain_pattern(n: int) -> np.ndarray:
    """Chain phase-bias pattern: ``P_{i+1,i} = +1``, ``P_{i,i+1} = −1``."""
    p = np.zeros((n, n))
    idx = np.arange(n - 1)
    p[idx + 1, idx] = 1.0
    p[idx, idx + 1] = -1.0
    return p


def rk4_integrate(fun: Callable[[np.ndarray], np.ndarray], y0: np.ndarray, dt: float,
                  max_substep: float = MAX_SUBSTEP) -> np.ndarray:
    """Integrate the autonomous ODE ``dy/dt = fun(y)`` over ``dt`` with classic RK4.

    ``dt`` is split into ``ceil(dt / max_substep)`` equal substeps, so each
    substep is at most ``max_substep`` (20 ms by default). ``dt = 0`` returns a
    copy of ``y0``. Fixed step, so the result is a deterministic function of
    its inputs (what the discrete-time Drake systems need).
    """
    dt = _nonnegative("dt", dt)
    max_substep = _positive("max_substep", max_substep)
    y = np.array(y0, dtype=float)
    if dt == 0.0:
        return y
    m = max(1, int(math.ceil(dt / max_substep - 1e-9)))
    h = dt / m
    for _ in range(m):
        k1 = fun(y)
        k2 = fun(y + 0.5 * h * k1)
        k3 = fun(y + 0.5 * h * k2)
        k4 = fun(y + h * k3)
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


def rk4_increment(k1, k2, k3, k4, k_mid, two, sixth, out) -> None:
    """``out = (h / 6) (k1 + 2 k2 + 2 k3 + k4)``, :func:`rk4_integrate`'s increment, in buffers.

    The same operations in the same order as the expression there (so the
    same values bit for bit); ``k_mid`` is the (2, m) view holding ``k2``
    and ``k3`` (doubled in place), ``two`` a (2, m) array of 2.0 and
    ``sixth`` an (m,) array of ``h / 6`` (array operands make cheaper numpy
    calls than Python floats).
    """
    mul, add = np.multiply, np.add
    mul(k_mid, two, k_mid)
    add(k1, k2, out)
    add(out, k3, out)
    add(out, k4, out)
    mul(out, sixth, out)


def sequence_arguments(state: np.ndarray, dt: float, count: int) -> tuple[np.ndarray, float, int]:
    """``(copy of state, dt, count)`` of the cores' ``output_sequence``, checked (ValueError names them)."""
    dt = _positive("dt", dt)
    count = int(count)
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    return np.array(state, dtype=float), dt, count


# ----------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class IjspeertParams:
    """Parameters of the Ijspeert CPG of SPEC §1 (one oscillator per joint).

    Fields (units as SPEC §1):

    * ``frequency`` ν [Hz], > 0, shared by all oscillators.
    * ``amplitude`` R [rad], shape (n,), >= 0. Sets n.
    * ``offset`` X [rad], shape (n,) or a scalar broadcast to (n,).
    * ``phase_lag`` ϕ [rad]: scales the phase-bias pattern, ``ϕ_ij =
      phase_lag · P_ij``. With the default chain pattern joint i+1 lags joint i
      by ``phase_lag`` in the locked state (``φ_i − φ_{i+1} = ϕ``).
    * ``coupling`` w >= 0: ``w_ij = coupling · adjacency_ij``. The default 5.0
      is ours (SPEC gives none): a chain of 6 with R = 0.5 rad locks to
      within 0.01 rad in about 10 s from arbitrary phases.
    * ``a_r``, ``a_x`` > 0: convergence gains of amplitude and offset
      (critically damped, time constant 2/a). Default 20 (1/s).
    * ``adjacency`` (n, n) >= 0 with zero diagonal, or None for a chain
      (nearest neighbours, both directions).
    * ``bias_pattern`` (n, n) or None for the chain pattern; antisymmetric on
      every pair coupled both ways (``P_ij = −P_ji`` where ``A_ij, A_ji > 0``).

    The online-changeable parameters, in the order of the ``parameters`` input
    port of the Drake system, are ``[ν, R_1..R_n, X_1..X_n, ϕ]`` (size 2n+2):
    see :meth:`to_vector` / :meth:`from_vector`. The coupling structure
    (``coupling``, ``adjacency``, ``bias_pattern``, ``a_r``, ``a_x``) is fixed.
    """

    frequency: float
    amplitude: np.ndarray
    offset: np.ndarray | float = 0.0
    phase_lag: float = 0.0
    coupling: float = 5.0
    a_r: float = 20.0
    a_x: float = 20.0
    adjacency: np.ndarray | None = None
    bias_pattern: np.ndarray | None = None

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        set_("frequency", _positive("frequency", self.frequency))
        amp = _vector("amplitude", self.amplitude, nonnegative=True)
        n = amp.size
        set_("amplitude", amp)
        set_("offset", _vector("offset", self.offset, n, broadcast=True))
        set_("phase_lag", _finite("phase_lag", self.phase_lag))
        set_("coupling", _nonnegative("coupling", self.coupling))
        set_("a_r", _positive("a_r", self.a_r))
        set_("a_x", _positive("a_x", self.a_x))
        if self.adjacency is None:
            adj = chain_adjacency(n)
            adj.setflags(write=False)
        else:
            adj = _matrix("adjacency", self.adjacency, n)
            if np.any(adj < 0.0):
                raise ValueError(f"adjacency must be >= 0 everywhere, got {adj!r}")
            if np.any(np.diag(adj) != 0.0):
                raise ValueError(f"adjacency must have a zero diagonal, got {np.diag(adj)!r}")
        set_("adjacency", adj)
        if self.bias_pattern is None:
            pat = _chain_pattern(n)
            pat.setflags(write=False)
        else:
            pat = _matrix("bias_pattern", self.bias_pattern, n)
            both = (adj > 0) & (adj.T > 0)
            if np.any(np.abs(pat + pat.T)[both] > 1e-9):
                raise ValueError(
                    "bias_pattern must be antisymmetric (P_ij = -P_ji) on pairs "
                    f"coupled both ways, got {pat!r}")
        set_("bias_pattern", pat)

    # -- derived quantities ------------------------------------------------
    @property
    def num_joints(self) -> int:
        """n, the number of oscillators (joints)."""
        return int(self.amplitude.size)

    @property
    def weights(self) -> np.ndarray:
        """(n, n) coupling weights ``w_ij = coupling · adjacency_ij``."""
        return self.coupling * self.adjacency

    @property
    def phase_bias(self) -> np.ndarray:
        """(n, n) phase biases ``ϕ_ij = phase_lag · bias_pattern_ij`` [rad]."""
        return self.phase_lag * self.bias_pattern

    @property
    def vector_size(self) -> int:
        """Size 2n+2 of :meth:`to_vector`."""
        return 2 * self.num_joints + 2

    # -- constructors --------------------------------------------------------
    @classmethod
    def travelling_wave(cls, n: int, frequency: float, amplitude, phase_lag: float,
                        offset=0.0, **kwargs) -> "IjspeertParams":
        """A chain of ``n`` with one wave travelling from joint 0 to joint n−1.

        ``amplitude`` and ``offset`` are scalars (broadcast) or (n,) arrays;
        ``phase_lag`` is the lag of joint i+1 behind joint i [rad]; ``kwargs``
        go to the dataclass (``coupling``, ``a_r``, ``a_x``).
        """
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        amp = np.array(amplitude, dtype=float)
        if amp.ndim == 0:
            amp = np.full(int(n), float(amp))
        return cls(frequency=frequency, amplitude=_vector("amplitude", amp, int(n)),
                   offset=offset, phase_lag=phase_lag, **kwargs)

    @classmethod
    def from_phase_bias(cls, frequency: float, amplitude, phase_bias, offset=0.0, *,
                        adjacency=None, **kwargs) -> "IjspeertParams":
        """Parameters with an explicit (n, n) phase-bias matrix ``ϕ_ij`` [rad].

        The matrix is stored as ``bias_pattern`` with ``phase_lag = 1``, so the
        ϕ entry of the parameter vector scales the whole matrix (1 reproduces
        it). ``adjacency`` None means a chain; use e.g. ``1 − eye(n)`` for
        all-to-all coupling.
        """
        return cls(frequency=frequency, amplitude=amplitude, offset=offset, phase_lag=1.0,
                   adjacency=adjacency, bias_pattern=phase_bias, **kwargs)

    # -- vector form ---------------------------------------------------------
    def to_vector(self) -> np.ndarray:
        """``[ν, R_1..R_n, X_1..X_n, ϕ]`` (size 2n+2), the ``parameters`` port layout."""
        return np.concatenate([[self.frequency], self.amplitude, self.offset, [self.phase_lag]])

    @classmethod
    def from_vector(cls, vector, template: "IjspeertParams | None" = None,
                    **kwargs) -> "IjspeertParams":
        """Inverse of :meth:`to_vector`.

        The structure (coupling, adjacency, bias pattern, gains) is copied from
        ``template``; with no template it is the default chain, overridden by
        ``kwargs``. Raises ValueError naming the field for a wrong size or an
        out-of-range value (e.g. ``frequency`` <= 0).
        """
        v = np.asarray(vector, dtype=float)
        if v.ndim != 1 or v.size < 4 or v.size % 2:
            raise ValueError(
                f"parameter vector must be 1-D of even size 2n+2 >= 4, got shape {v.shape}")
        n = (v.size - 2) // 2
        fields = dict(frequency=v[0], amplitude=v[1:1 + n], offset=v[1 + n:1 + 2 * n],
                      phase_lag=v[-1])
        if template is not None:
            if template.num_joints != n:
                raise ValueError(
                    f"parameter vector must have size {template.vector_size} "
                    f"(2n+2, n={template.num_joints}), got size {v.size}")
            return dataclasses.replace(template, **fields, **kwargs)
        return cls(**fields, **kwargs)

    def with_vector(self, vector) -> "IjspeertParams":
        """These parameters with ``[ν, R, X, ϕ]`` replaced by ``vector``.

        See :meth:`from_vector`; the structure is kept.
        """
        return type(self).from_vector(vector, template=self)


# ----------------------------------------------------------------------------
# Core
# ----------------------------------------------------------------------------

class IjspeertCore:
    """Ijspeert CPG dynamics of SPEC §1 (stateless: state and params are passed in).

    State layout (size 5n): ``[φ (n), r (n), ṙ (n), x (n), ẋ (n)]``.
    The default initial state (:meth:`default_state`) is all zeros: φ = 0,
    r = ṙ = 0, x = ẋ = 0, so the set-point starts at θ = 0, θ̇ = 0 and
    amplitude and offset then converge smoothly (critically damped) to R and X.
    """

    #: ``(params, (rhs, phase_rate, rhs_into, phase_into))`` of the last parameter object seen (``_compiled``).
    _cache = None

    @staticmethod
    def state_size(n: int) -> int:
        """5n."""
        return 5 * int(n)

    @staticmethod
    def default_state(params: IjspeertParams) -> np.ndarray:
        """All zeros (φ = r = ṙ = x = ẋ = 0): θ(0) = 0 and θ̇(0) = 0."""
        return np.zeros(5 * params.num_joints)

    @staticmethod
    def _split(state, n):
        return state[:n], state[n:2 * n], state[2 * n:3 * n], state[3 * n:4 * n], state[4 * n:]

    def _check(self, state, params):
        if not isinstance(params, IjspeertParams):
            raise ValueError(f"params must be IjspeertParams, got {type(params).__name__}")
        return _state("state", state, 5 * params.num_joints)

    @staticmethod
    def _phase_rate(phi, r, nu, weights, bias):
        # dφ_i/dt = 2πν + Σ_j w_ij r_j sin(φ_j − φ_i − ϕ_ij)   (reference form)
        diff = phi[None, :] - phi[:, None] - bias
        return 2.0 * np.pi * nu + (weights * np.sin(diff)) @ r

    @staticmethod
    def _phase_part(params: IjspeertParams) -> tuple[np.ndarray, float]:
        """``(coupling, ω)``: the (2n × 2n) ``[[Wc, −Ws], [Ws, Wc]]`` and 2πν (see :meth:`_compiled`)."""
        w, bias = params.weights, params.phase_bias
        wc, ws = w * np.cos(bias), w * np.sin(bias)
        return np.block([[wc, -ws], [ws, wc]]), 2.0 * np.pi * params.frequency

    @staticmethod
    def _linear_part(params: IjspeertParams) -> tuple[np.ndarray, np.ndarray]:
        """``(lin, const)`` with d/dt [r, ṙ, x, ẋ] = lin @ [r, ṙ, x, ẋ] + const (SPEC §1)."""
        n = params.num_joints
        lin = np.zeros((4 * n, 4 * n))
        const = np.zeros(4 * n)
        eye = np.eye(n)
        for k, (a, target) in enumerate(((params.a_r, params.amplitude),
                                         (params.a_x, params.offset))):
            o = 2 * k * n
            lin[o:o + n, o + n:o + 2 * n] = eye
            lin[o + n:o + 2 * n, o:o + n] = -0.25 * a * a * eye
            lin[o + n:o + 2 * n, o + n:o + 2 * n] = -a * eye
            const[o + n:o + 2 * n] = 0.25 * a * a * target
        return lin, const

    def _compiled(self, params: IjspeertParams):
        """``(rhs, phase_rate)`` for ``params``, built once per parameter object.

        The same equations as :meth:`_phase_rate` (SPEC §1), arranged for few
        numpy calls: with ``s = sin φ``, ``c = cos φ``, ``u = r s``, ``v = r c``
        and the constant matrices ``Wc = w ∘ cos ϕ``, ``Ws = w ∘ sin ϕ``,
        ``Σ_j w_ij r_j sin(φ_j − φ_i − ϕ_ij) = c_i (Wc u − Ws v)_i − s_i (Wc v + Ws u)_i``
        (angle-difference identities), i.e. one (2n × 2n) product instead of an
        (n × n) sine table; the amplitude and offset equations are linear, one
        (4n × 4n) product. The control loop calls this 50 times per simulated
        second, so it is worth the algebra.
        """
        cached = self._cache
        if cached is not None and cached[0] is params:
            return cached[1]
        n = params.num_joints
        coupling, omega = self._phase_part(params)
        lin, const = self._linear_part(params)
        sin, cos, concat, matvec, mul = np.sin, np.cos, np.concatenate, np.dot, np.multiply
        rs = np.empty(2 * n)

        def rhs_into(y, out):
            phi, r = y[:n], y[n:2 * n]
            s, c = sin(phi), cos(phi)
            mul(r, s, out=rs[:n])
            mul(r, c, out=rs[n:])
            pq = matvec(coupling, rs)
            out[:n] = omega + c * pq[:n] - s * pq[n:]
            out[n:] = matvec(lin, y[n:]) + const

        def phase_rate(phi, r):
            s, c = sin(phi), cos(phi)
            pq = matvec(coupling, concat((r * s, r * c)))
            return omega + c * pq[:n] - s * pq[n:]

        def rhs(y):
            return concat((phase_rate(y[:n], y[n:2 * n]), matvec(lin, y[n:]) + const))

        # One buffer [sin φ; cos φ; r sin φ; r cos φ; φ̇] of the last phase_into
        # call writing its φ̇ into ``stage[4n:]``: _phase_only keeps it per row.
        stage = np.empty(5 * n)
        sc, rs2 = stage[:2 * n], stage[2 * n:4 * n]
        pq = np.empty(2 * n)
        pq_a, pq_b, s_, c_ = pq[:n], pq[n:], sc[:n], sc[n:]
        tmp = np.empty(n)
        add, sub, coupling_dot = np.add, np.subtract, coupling.dot
        omega_n = np.full(n, omega)       # an array operand: cheaper than a Python float

        def phase_into(phi, r2, out):
            # rhs_into's phase part with r2 = [r; r]: the same operations on
            # the same operands elementwise (so the same values bit for bit),
            # in preallocated buffers, the two products r sin φ, r cos φ in
            # one call; leaves [sin φ; cos φ] in phase_into.sc and
            # [r sin φ; r cos φ] in phase_into.rs.
            sin(phi, s_)
            cos(phi, c_)
            mul(r2, sc, rs2)
            coupling_dot(rs2, pq)
            mul(c_, pq_a, out)
            add(omega_n, out, out)
            mul(s_, pq_b, tmp)
            sub(out, tmp, out)

        phase_into.sc, phase_into.rs, phase_into.stage = sc, rs2, stage
        phase_into.lin, phase_into.const = lin, const
        self._cache = (params, (rhs, phase_rate, rhs_into, phase_into))
        return rhs, phase_rate, rhs_into, phase_into

    def _rhs_fn(self, params: IjspeertParams) -> Callable[[np.ndarray], np.ndarray]:
        return self._compiled(params)[0]

    def _rhs_into(self, params: IjspeertParams) -> Callable[[np.ndarray, np.ndarray], None]:
        """``rhs(y, out)``: :meth:`_compiled`'s right-hand side written into ``out``.

        The same operations on the same operands (so the same values bit for
        bit), without the temporaries of ``concatenate`` — for the open-loop
        :meth:`output_sequence`, which calls it four times per period.
        """
        return self._compiled(params)[2]

    def derivatives(self, state, params: IjspeertParams) -> np.ndarray:
        """d(state)/dt of SPEC §1 (Ijspeert 2007 / Sproewitz 2008), layout as the state."""
        s = self._check(state, params)
        return self._rhs_fn(params)(s)

    def output(self, state, params: IjspeertParams) -> tuple[np.ndarray, np.ndarray]:
        """Joint set-points ``θ = x + r cos φ`` and their exact rate.

        ``dθ/dt = ẋ + ṙ cos φ − r sin φ · φ̇`` with φ̇ from the phase equation
        (analytic, not a finite difference). Returns ``(θ, θ̇)``, each (n,).
        """
        s = self._check(state, params)
        n = params.num_joints
        phi, r, dr, x, dx = self._split(s, n)
        dphi = self._compiled(params)[1](phi, r)
        c, si = np.cos(phi), np.sin(phi)
        return x + r * c, dx + dr * c - r * si * dphi

    def step(self, state, params: IjspeertParams, dt: float) -> np.ndarray:
        """The state after ``dt`` seconds: fixed-step RK4, substeps <= MAX_SUBSTEP (20 ms)."""
        s = self._check(state, params)
        return rk4_integrate(self._rhs_fn(params), s, dt)

    def output_sequence(self, state, params: IjspeertParams, dt: float,
                        count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` control periods open loop: the set-points and the state after them.

        Row k of the (count, 2n) result is ``[θ; θ̇]`` of :meth:`output` at
        ``x_k``, with ``x_0 = state`` and ``x_{k+1} =`` :meth:`step` ``(x_k, dt)``
        (SPEC §1); the second result is ``x_count``. The same arithmetic as
        ``output`` and ``step`` called in turn, so the same values bit for bit
        (``tests/test_playback.py``), validated once instead of at every
        period (θ̇'s phase rate is RK4's first stage, the same function of
        the same state), in preallocated buffers (:meth:`_until_fixed`).
        Once ``[r, ṙ, x, ẋ]`` stops changing bit for bit only the phases are
        stepped (:meth:`_phase_only`).
        """
        y, dt, count = sequence_arguments(self._check(state, params), dt, count)
        n = params.num_joints
        m = max(1, int(math.ceil(dt / MAX_SUBSTEP - 1e-9)))
        h = dt / m
        out = np.empty((count, 2 * n))
        k = self._until_fixed(y, params, h, m, out) if count else 0
        if k < count:
            self._phase_only(y, params, h, m, out[k:])
        return out, y

    def _until_fixed(self, y, params: IjspeertParams, h: float, m: int, out: np.ndarray) -> int:
        """:meth:`output_sequence`'s rows until ``[r, ṙ, x, ẋ]`` is a fixed point of RK4.

        The RK4 of :meth:`step` on the whole state (``rk4_integrate``'s
        expressions, operation by operation, into buffers): each stage's
        phase part by ``phase_into``, its linear part ``lin @ [r, ṙ, x, ẋ] +
        const`` (:meth:`_compiled`'s ``rhs_into``), the increment by
        :func:`rk4_increment`. Writes rows of ``out`` up to and including a
        period whose substeps left ``[r, ṙ, x, ẋ]`` unchanged, updates ``y``
        in place and returns the number of rows written.
        """
        n = params.num_joints
        phase = self._compiled(params)[3]
        lin, const = phase.lin, phase.const
        c_, r_sin, r_cos = phase.sc[n:], phase.rs[:n], phase.rs[n:]
        K = np.empty((4, 5 * n))
        kphi = [k_[:n] for k_ in K]
        klin = [k_[n:] for k_ in K]
        arg, step, y_next = np.empty(5 * n), np.empty(5 * n), np.empty(5 * n)
        tmp, r2 = np.empty(n), np.empty(2 * n)
        r2_a, r2_b = r2[:n], r2[n:]
        y_phi, y_r, y_dr, y_x, y_dx, y_lin = (y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n],
                                              y[4 * n:], y[n:])
        a_phi, a_r, a_lin = arg[:n], arg[n:2 * n], arg[n:]
        # The scalars as arrays (the same products; a cheaper numpy call).
        half, full, sixth = (np.full(5 * n, v) for v in (0.5 * h, h, h / 6.0))
        two = np.full((2, 5 * n), 2.0)
        add, sub, mul, lin_dot, copyto = np.add, np.subtract, np.multiply, lin.dot, np.copyto
        k1, k2, k3, k4 = K
        K_mid, y_next_lin = K[1:3], y_next[n:]

        def stage(i, phi, r, lin_part):          # k_i = rhs(stage state)
            copyto(r2_a, r)
            copyto(r2_b, r)
            phase(phi, r2, kphi[i])
            lin_dot(lin_part, klin[i])
            add(klin[i], const, klin[i])

        k = 0
        fixed = False
        count = len(out)
        while k < count and not fixed:
            stage(0, y_phi, y_r, y_lin)
            row = out[k]
            add(y_x, r_cos, row[:n])             # x + r cos φ
            dtheta = row[n:]
            mul(y_dr, c_, tmp)
            add(y_dx, tmp, dtheta)
            mul(r_sin, kphi[0], tmp)
            sub(dtheta, tmp, dtheta)             # ẋ + ṙ cos φ − r sin φ · φ̇
            for sub_k in range(m):
                if sub_k:
                    stage(0, y_phi, y_r, y_lin)
                mul(k1, half, step)
                add(y, step, arg)
                stage(1, a_phi, a_r, a_lin)
                mul(k2, half, step)
                add(y, step, arg)
                stage(2, a_phi, a_r, a_lin)
                mul(k3, full, step)
                add(y, step, arg)
                stage(3, a_phi, a_r, a_lin)
                rk4_increment(k1, k2, k3, k4, K_mid, two, sixth, step)
                add(y, step, y_next)
                # A substep that leaves [r, ṙ, x, ẋ] unchanged (==, as numpy
                # compares; Python floats compare alike and faster) leaves it
                # unchanged forever (that part is autonomous).
                fixed = fixed or y_next_lin.tolist() == y_lin.tolist()
                copyto(y, y_next)
            k += 1
        return k

    def _phase_only(self, y, params: IjspeertParams, h: float, m: int, out: np.ndarray) -> None:
        """:meth:`output_sequence` once ``[r, ṙ, x, ẋ]`` is a fixed point of the RK4 substep.

        The amplitude and offset equations (SPEC §1) are linear and do not
        depend on φ; RK4 on them is a map of ``[r, ṙ, x, ẋ]`` alone, which
        reaches a bitwise fixed point a few seconds in (about 4 s for
        ``a_r = a_x = 20``). From then on only the phases change: this runs
        the same RK4 arithmetic on the φ entries alone (elementwise, so the
        same values bit for bit, ``tests/test_playback.py``), in preallocated
        buffers, reusing RK4's first stage for θ and θ̇ (``r cos φ``,
        ``r sin φ`` and φ̇ of :meth:`output`): that stage's buffer is kept
        per row, and θ, θ̇ are computed for all rows at once after the loop
        (elementwise, the same values). Writes the rows of ``out`` and the
        phases of ``y`` in place.
        """
        n = params.num_joints
        phase = self._compiled(params)[3]
        first = phase.stage                      # [sin φ; cos φ; r sin φ; r cos φ; φ̇]
        k1 = first[4 * n:]
        phi, r, dr, x, dx = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:4 * n], y[4 * n:]
        r2 = np.concatenate([r, r])
        stages = np.empty((len(out), 5 * n))
        K = np.empty((3, n))                     # k2, k3, k4
        k2, k3, k4 = K
        K_mid = K[:2]
        arg, tmp, acc = (np.empty(n) for _ in range(3))
        # The scalars as arrays (the same products; a cheaper numpy call).
        half, full, sixth = (np.full(n, v) for v in (0.5 * h, h, h / 6.0))
        two = np.full((2, n), 2.0)
        add, mul, copyto = np.add, np.multiply, np.copyto
        for row in stages:
            phase(phi, r2, k1)
            copyto(row, first)
            for sub_k in range(m):
                if sub_k:
                    phase(phi, r2, k1)
                mul(k1, half, tmp)
                add(phi, tmp, arg)
                phase(arg, r2, k2)
                mul(k2, half, tmp)
                add(phi, tmp, arg)
                phase(arg, r2, k3)
                mul(k3, full, tmp)
                add(phi, tmp, arg)
                phase(arg, r2, k4)
                rk4_increment(k1, k2, k3, k4, K_mid, two, sixth, acc)
                add(phi, acc, phi)
        c, r_sin, r_cos, dphi = (stages[:, n:2 * n], stages[:, 2 * n:3 * n],
                                 stages[:, 3 * n:4 * n], stages[:, 4 * n:])
        add(x, r_cos, out[:, :n])                # x + r cos φ
        dtheta = out[:, n:]
        add(dx, mul(dr, c), dtheta)
        dtheta -= mul(r_sin, dphi)               # ẋ + ṙ cos φ − r sin φ · φ̇
