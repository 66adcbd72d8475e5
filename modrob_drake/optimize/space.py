"""Named, bounded gait parameters of a scenario's controller, in normalised coordinates.

SPEC §1, "Optimisation of gait parameters": the optimisers search the CPG's
online-changeable parameter vector — for the Ijspeert CPG ``[ν, R_1..R_n,
X_1..X_n, ϕ]`` (``IjspeertParams.to_vector``), for the Matsuoka CPG ``[τ, τ',
g_1..g_n, X_1..X_n, c]`` (``MatsuokaParams.to_vector``) — through a small set
— and for the gait-table baseline its period and keyframes ``[T, q_00 ..
q_(K-1)(n-1)]`` (``GaitTableCore.to_vector``) — through a small set
of *named* parameters, each with bounds ``[lo, hi]``, mapped to a unit
coordinate ``u ∈ [0, 1]``: ``value = lo + u · (hi − lo)``. Every optimiser
works in the unit cube, so one step size fits all parameters.

The structure of the CPG (coupling weight and adjacency, convergence gains,
Matsuoka's β, w, s) is *not* searched: it is fixed when the diagram is built,
and one built diagram is reused for every evaluation (only the numeric
parameter vector changes per rollout).

Ijspeert names (n joints; "preset" = the scenario's controller values):

==================  ==================================================  ===============
name                meaning                                             default bounds
==================  ==================================================  ===============
``frequency``       ν [Hz], shared by all oscillators                   [0.25, 2.5]
``amplitude_scale`` s: ``R_i = s · R_i(preset)`` (keeps the joints'    [0.2, 2.0]
                    amplitude ratios; does nothing if the preset is 0)
``amplitude_<i>``   R_i [rad] of joint i (overrides the scaled value)   [0, joint limit]
``offset``          δ [rad]: ``X_i = X_i(preset) + δ`` for every joint  [-0.5, 0.5]
``offset_<i>``      X_i [rad] of joint i (overrides the shifted value)  ±joint limit / 2
``phase_lag``       ϕ [rad], lag of joint i+1 behind joint i (chain     [0, π]
                    coupling; scenarios without ``phase_offsets``)
``phase_scale``     ϕ as a factor of the explicit ``phase_offsets``     [0, 2]
                    (scenarios with ``phase_offsets``; 1 = preset)
==================  ==================================================  ===============

Default set: ``frequency, amplitude_scale, offset`` and ``phase_lag`` (or
``phase_scale``) — four numbers whatever the number of joints.

Gait-table names: ``period`` T [s] [0.4, 4], ``keyframe_<k>_<i>`` [rad]
[−joint limit, joint limit]; default set: all of them (the ``gait_table``
space below).

Matsuoka names: ``tau`` τ [s] [0.03, 0.18], ``tau_adapt`` τ' [s] [0.1, 0.6],
``gain_scale`` (``g_i = s · g_i(preset)``) [0.2, 2.0], ``gain_<i>`` [rad]
[0, joint limit], ``offset`` / ``offset_<i>`` as above, ``coupling`` c
[-2, 2]. Default set: ``tau, gain_scale, offset, coupling``. A vector that
breaks Matsuoka's oscillation condition ``1 + τ/τ' < w < 1 + β`` (the
default τ range keeps it for the default τ' = 0.2 s, w = 2) is an *invalid*
evaluation (penalised,
see :mod:`modrob_drake.optimize.evaluation`), not an error.

A preset value outside the (user's) bounds is clipped into them for the start
point; :attr:`ParameterSpace.clipped` names those parameters.

Named spaces (issue 14 §3; ``modrob optimize --space NAME``, recorded in the
journal header and ``best.yaml``), :data:`SPACES`:

==============  ====================================================================
space           parameters
==============  ====================================================================
``default``     the default set above: 4 numbers whatever n
``per_joint``   the whole CPG vector, one value per joint: Ijspeert ``[ν, R_1..R_n,
                X_1..X_n, ϕ]`` (``frequency, amplitude_<i>, offset_<i>, phase_lag``
                or ``phase_scale``), Matsuoka ``[τ, τ', g_1..g_n, X_1..X_n, c]``
                (``tau, tau_adapt, gain_<i>, offset_<i>, coupling``): 2n + 2 / 2n + 3
``shape``       amplitude and offset as smooth profiles along a chain (below), 4
                coefficients each, plus frequency (τ) and phase lag (coupling): 10
``gait_table``  the gait-table baseline's ``period`` and every keyframe angle
                ``keyframe_<k>_<i>`` (joint i of keyframe k): K·n + 1
==============  ====================================================================

Shape space (chains only: joint i sits at s_i = i / (n − 1) along the body,
s = 0 at module 0, s = 1 at the last module — the camera's module by default,
``camera.module: -1``, here called the head; the preset caterpillar travels
towards it). Basis, with the raised-cosine
bump ``b(d) = ½ (1 + cos(π d / W))`` for d < W (0 beyond), W = 0.4 (the
bump covers the 40 % of the body nearest one end: on 6 joints weights 1, ½
on the last two):

    scale_i  = amplitude_scale + amp_slope·(2 s_i − 1) + amp_head·b(1 − s_i) + amp_tail·b(s_i)
    R_i      = R_i(preset) · max(0, scale_i)
    X_i      = X_i(preset) + offset + offset_slope·(2 s_i − 1)
               + offset_head·b(1 − s_i) + offset_tail·b(s_i)

So ``offset`` (a constant bend of every pitch joint) arches the body,
``offset_head`` lifts (or lowers) the head, ``offset_tail`` pushes with the
tail, ``offset_slope`` curls the body progressively; the amplitude terms
make the wave grow or fade along the body and strengthen it at an end. The
constant terms are the default space's ``amplitude_scale`` and ``offset``,
so the preset gait is the point (1, 0, 0, 0; 0, 0, 0, 0). Matsuoka: the same
with ``gain_scale`` in place of ``amplitude_scale`` (R = the output gains g).
"""

from __future__ import annotations

import copy
import math
import re
from typing import Mapping, Sequence

import numpy as np

from .. import scenario as sc
from ..controllers import SHAPE_TERMS as _SHAPE_TERMS
from ..controllers import ControllerKind, ParamInfo, kind_of, kinds

__all__ = ["ParamInfo", "ParameterSpace", "SPACES", "available_parameters",
           "default_parameter_names", "parse_bound", "shape_basis", "short_names",
           "space_parameter_names"]

#: Named gait spaces (module docstring).
SPACES = ("default", "per_joint", "shape", "gait_table")
#: Width W of the shape space's end bumps, as a share of the body.
SHAPE_BUMP_WIDTH = 0.4


def _num_joints(scenario: sc.Scenario) -> int:
    from ..builder import make_formation

    return make_formation(scenario.formation).num_joints


def _kind(scenario: sc.Scenario) -> ControllerKind:
    """The controller's kind (:mod:`modrob_drake.controllers`), if it has tunable parameters."""
    c = scenario.controller
    kind = kind_of(c)
    if kind is None or kind.parameters is None:
        tunable = [f"!{k.tag}" for k in _tunable_kinds()]
        raise ValueError(
            f"scenario key 'controller': {type(c).__name__} has no optimisable parameter vector "
            f"(gait optimisation needs {', '.join(tunable[:-1])} or {tunable[-1]})")
    return kind


def _tunable_kinds() -> list[ControllerKind]:
    return [k for k in kinds() if k.parameters is not None]


def _controller_kind(scenario: sc.Scenario) -> str:
    """The short name of the scenario's controller kind (``ijspeert``, ``gait_table``, ...)."""
    return _kind(scenario).name


def available_parameters(scenario: sc.Scenario) -> dict[str, ParamInfo]:
    """Every parameter name the scenario's controller offers, with default bounds.

    See the module docstring for the table; the controller's kind
    (:mod:`modrob_drake.controllers`) defines them. Raises ``ValueError`` for a
    controller without a parameter vector (``!LearnedIk``).
    """
    kind = _kind(scenario)
    limit = math.radians(scenario.formation.module.joint_limit_deg)
    return kind.parameters(scenario.controller, _num_joints(scenario), limit)


def shape_basis(n: int, width: float = SHAPE_BUMP_WIDTH) -> dict[str, np.ndarray]:
    """The shape space's basis over n joints: ``{"slope", "head", "tail"}`` → (n,) weights.

    s_i = i / (n − 1); slope 2 s − 1; head b(1 − s), tail b(s) with the
    raised cosine b(d) = ½ (1 + cos(π d / W)) for d < W, else 0 (module docstring).
    """
    s = np.linspace(0.0, 1.0, n) if n > 1 else np.ones(1)

    def bump(d):
        return np.where(d < width, 0.5 * (1.0 + np.cos(np.pi * np.minimum(d, width) / width)),
                        0.0)
    return {"slope": 2.0 * s - 1.0, "head": bump(1.0 - s), "tail": bump(s)}


def space_parameter_names(scenario: sc.Scenario, space: str) -> list[str]:
    """The parameter names of the named space ``space`` (:data:`SPACES`) for ``scenario``.

    Raises ``ValueError`` naming the space for one the controller or the
    formation cannot have (``gait_table`` needs ``!GaitTable``, the others a
    CPG; ``shape`` needs a chain formation).
    """
    if space not in SPACES:
        raise ValueError(f"space {space!r}: must be one of {', '.join(SPACES)}")
    kind = _kind(scenario)
    n = _num_joints(scenario)
    if space == "default":  # the controller's own default set (a gait table: all of it)
        return default_parameter_names(scenario)
    if space not in kind.spaces:
        raise ValueError(f"space {space!r} does not fit controller "
                         f"{type(scenario.controller).__name__}: 'gait_table' is the space of "
                         "!GaitTable, the others are CPG spaces")
    layout = kind.layout
    if layout is None:  # the kind's own space: all its parameters
        return list(available_parameters(scenario))
    amp, head, tail = layout.amp, list(layout.head), [layout.tail(scenario.controller)]
    if space == "per_joint":
        return (head + [f"{amp}_{i}" for i in range(n)] + [f"offset_{i}" for i in range(n)]
                + tail)
    from ..builder import make_formation

    if not make_formation(scenario.formation).is_chain() or n < 2:
        raise ValueError(f"space 'shape' needs a chain formation (profiles along the body); "
                         f"{scenario.formation.preset!r} is not one")
    return (head[:1] + [f"{amp}_scale"] + [f"amp_{t}" for t in _SHAPE_TERMS] + ["offset"]
            + [f"offset_{t}" for t in _SHAPE_TERMS] + tail)


def default_parameter_names(scenario: sc.Scenario) -> list[str]:
    """The documented default set (module docstring) for the scenario's controller."""
    return _kind(scenario).default_names(scenario.controller, _num_joints(scenario))


_BOUND_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^:]+):(.+)$")


def parse_bound(text: str) -> tuple[str, float, float]:
    """Parse ``NAME=LO:HI`` (the CLI's ``--bound``) into ``(name, lo, hi)``.

    Only the syntax is checked here; :class:`ParameterSpace` checks the name
    and ``lo < hi``.
    """
    m = _BOUND_RE.match(text)
    if m is None:
        raise ValueError(f"bound {text!r} must read NAME=LO:HI (e.g. frequency=0.5:2)")
    name, lo_s, hi_s = m.groups()
    try:
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        raise ValueError(f"bound {text!r}: LO and HI must be numbers") from None
    return name, lo, hi


class ParameterSpace:
    """The searched parameters of one scenario, mapped to the unit cube (SPEC §1).

    Args:
        scenario: a validated scenario with an ``!IjspeertCpg`` or
            ``!MatsuokaCpg`` controller.
        names: which parameters (see :func:`available_parameters`); default
            the documented default set plus every name in ``bounds``.
        bounds: ``{name: (lo, hi)}`` overriding default bounds; every name
            must be in ``names`` (when given) and offered by the controller.
        space: a named space (:data:`SPACES`; default "default") instead of
            ``names``; its names are :func:`space_parameter_names`.

    Raises:
        ValueError: unknown name (the message lists the available ones),
            ``lo >= hi``, a non-finite bound, a bound below a parameter's floor
            (amplitudes, gains >= 0; frequency, τ > 0), a repeated name, or a
            controller without parameters.
    """

    def __init__(self, scenario: sc.Scenario, names: Sequence[str] | None = None,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 space: str | None = None) -> None:
        self._scenario = copy.deepcopy(scenario)
        self._kind = _kind(scenario)
        #: The controller kind's short name (:mod:`modrob_drake.controllers`).
        self.kind = self._kind.name
        info = available_parameters(scenario)
        #: Index of each parameter in the vector (kinds without a CPG layout).
        self._index = {k: i for i, k in enumerate(info)}
        self.num_joints = _num_joints(scenario)
        bounds = dict(bounds or {})
        pretty = _pretty_names(info)
        if space is not None and names is not None:
            raise ValueError("give either a named space or parameter names, not both")
        #: The named space (:data:`SPACES`), or "custom" for explicit names.
        self.space = "custom" if names is not None else (
            space or ("default" if self._kind.layout is not None else self._kind.spaces[-1]))
        if names is None:
            names = space_parameter_names(scenario, self.space)
            names += [k for k in bounds if k not in names]
        else:
            names = list(names)
            if not names:
                raise ValueError("parameter names must not be empty")
            for k in bounds:
                if k not in names:
                    raise ValueError(f"bound for {k!r}, which is not among the optimised "
                                     f"parameters {names}")
        seen = set()
        for k in names:
            if k not in info:
                raise ValueError(f"controller {type(scenario.controller).__name__} has no "
                                 f"parameter {k!r}; available: {pretty}")
            if k in seen:
                raise ValueError(f"parameter {k!r} is named twice")
            seen.add(k)
        for k in bounds:
            if k not in info:
                raise ValueError(f"controller {type(scenario.controller).__name__} has no "
                                 f"parameter {k!r}; available: {pretty}")
        lower, upper = [], []
        for k in names:
            p = info[k]
            lo, hi = bounds.get(k, (p.lower, p.upper))
            lo, hi = float(lo), float(hi)
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"bound {k}={lo}:{hi}: bounds must be finite")
            if lo >= hi:
                raise ValueError(f"bound {k}={lo:g}:{hi:g}: lower bound must be below the "
                                 f"upper bound (lo < hi)")
            if p.floor is not None and (lo < p.floor or (p.strict_floor and lo <= p.floor)):
                rel = ">" if p.strict_floor else ">="
                raise ValueError(f"bound {k}={lo:g}:{hi:g}: {p.description} needs lo {rel} "
                                 f"{p.floor:g}")
            lower.append(lo)
            upper.append(hi)
        self.names: tuple[str, ...] = tuple(names)
        self.info = {k: info[k] for k in names}
        self.lower = np.array(lower)
        self.upper = np.array(upper)
        self.base_vector = self._preset_vector()
        preset = self.preset_values()
        self.clipped: tuple[str, ...] = tuple(
            k for k, v, lo, hi in zip(self.names, preset, self.lower, self.upper)
            if not lo <= v <= hi)

    # ------------------------------------------------------------------ basics
    @property
    def dim(self) -> int:
        """Number d of searched parameters."""
        return len(self.names)

    @property
    def scenario(self) -> sc.Scenario:
        """A copy of the base scenario."""
        return copy.deepcopy(self._scenario)

    def _preset_vector(self) -> np.ndarray:
        from ..controllers import parameter_vector

        return parameter_vector(self._scenario.controller, self.num_joints)

    def preset_values(self) -> np.ndarray:
        """The named parameters' values of the preset gait (scales 1, shifts 0)."""
        n, v, layout = self.num_joints, self.base_vector, self._kind.layout
        out = []
        for k in self.names:
            if layout is None:
                out.append(v[self._index[k]])
            elif k == f"{layout.amp}_scale":
                out.append(1.0)
            elif k == "offset" or k.startswith("amp_") or k in (
                    f"offset_{t}" for t in _SHAPE_TERMS):
                out.append(0.0)
            elif k in layout.head:
                out.append(v[layout.head.index(k)])
            elif k == layout.tail(self._scenario.controller):
                out.append(v[-1])
            else:
                kind, i = k.rsplit("_", 1)
                first = len(layout.head) + (n if kind == "offset" else 0)
                out.append(v[first + int(i)])
        return np.array(out, dtype=float)

    # ------------------------------------------------------------------ maps
    def _unit(self, u) -> np.ndarray:
        a = np.asarray(u, dtype=float)
        if a.shape != (self.dim,):
            raise ValueError(f"unit vector must have shape ({self.dim},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"unit vector must be finite, got {a!r}")
        return np.clip(a, 0.0, 1.0)

    def values(self, u) -> np.ndarray:
        """Named values ``lo + u·(hi − lo)`` of a unit vector (clipped to [0, 1])."""
        return self.lower + self._unit(u) * (self.upper - self.lower)

    def unit(self, values) -> np.ndarray:
        """The unit vector of named values (clipped to the bounds)."""
        v = np.asarray(values, dtype=float)
        return np.clip((v - self.lower) / (self.upper - self.lower), 0.0, 1.0)

    def start_unit(self) -> np.ndarray:
        """The preset gait in unit coordinates (clipped; see :attr:`clipped`)."""
        return self.unit(self.preset_values())

    def named(self, u) -> dict[str, float]:
        """``{name: value}`` of a unit vector."""
        return {k: float(v) for k, v in zip(self.names, self.values(u))}

    def controller_vector(self, u) -> np.ndarray:
        """The controller's full parameter vector (``Params.to_vector`` layout) of ``u``.

        Scales and shifts apply first, per-joint values then override them.
        """
        vals = dict(zip(self.names, self.values(u)))
        n, v, layout = self.num_joints, self.base_vector.copy(), self._kind.layout
        if layout is None:
            for k, x in vals.items():
                v[self._index[k]] = x
            return v
        first = len(layout.head)
        amp = v[first:first + n].copy()
        off = v[first + n:first + 2 * n].copy()
        basis = shape_basis(n)
        scale = vals.get(f"{layout.amp}_scale", 1.0) + sum(
            vals.get(f"amp_{t}", 0.0) * basis[t] for t in _SHAPE_TERMS)
        amp *= np.maximum(0.0, scale)
        off += vals.get("offset", 0.0) + sum(
            vals.get(f"offset_{t}", 0.0) * basis[t] for t in _SHAPE_TERMS)
        for k, x in vals.items():
            if re.fullmatch(rf"{layout.amp}_\d+", k):
                amp[int(k.rsplit("_", 1)[1])] = x
            elif re.fullmatch(r"offset_\d+", k):
                off[int(k.rsplit("_", 1)[1])] = x
        v[first:first + n] = amp
        v[first + n:first + 2 * n] = off
        for i, k in enumerate(layout.head):
            if k in vals:
                v[i] = vals[k]
        tail = layout.tail(self._scenario.controller)
        if tail in vals:
            v[-1] = vals[tail]
        return v

    def scenario_for(self, u) -> sc.Scenario:
        """The base scenario with the gait of ``u``: a Scenario again (``best.yaml``).

        Building it gives the same controller vector as :meth:`controller_vector`
        (for explicit ``phase_offsets`` the scale ϕ is multiplied into them, so
        the rebuilt phase biases equal ``ϕ · (ψ_j − ψ_i)`` up to rounding).
        """
        s = self.scenario
        s.controller = self._kind.with_vector(s.controller, self.controller_vector(u),
                                              self.num_joints)
        return s

    def describe(self) -> dict:
        """JSON-ready description: names, bounds, units, preset values."""
        return {"controller": self.kind, "space": self.space, "names": list(self.names),
                "lower": [float(x) for x in self.lower], "upper": [float(x) for x in self.upper],
                "units": [self.info[k].unit for k in self.names],
                "preset": [float(x) for x in self.preset_values()],
                "clipped": list(self.clipped)}


def short_names(names: Sequence[str]) -> str:
    """``names`` joined, per-joint and keyframe runs shortened (``offset_0..offset_5``)."""
    return _pretty_names(dict.fromkeys(names))


def _pretty_names(info: Mapping[str, ParamInfo]) -> str:
    """Available names, with per-joint runs shortened to ``amplitude_0..amplitude_5``."""
    out, seen = [], set()
    keyframes = [k for k in info if k.startswith("keyframe_")]
    for k in info:
        if k.startswith("keyframe_"):
            if k == keyframes[0]:
                out.append(f"{keyframes[0]}..{keyframes[-1]}")
            continue
        m = re.fullmatch(r"([a-z]+)_(\d+)", k)
        if m and m.group(1) in ("amplitude", "offset", "gain"):
            base = m.group(1)
            if base in seen:
                continue
            seen.add(base)
            last = max(int(j.rsplit("_", 1)[1]) for j in info
                       if re.fullmatch(rf"{base}_\d+", j))
            out.append(f"{base}_0..{base}_{last}")
        else:
            out.append(k)
    return ", ".join(out)
