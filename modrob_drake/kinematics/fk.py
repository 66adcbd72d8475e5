"""Forward kinematics of chain formations, two ways (SPEC §3, report Fig. 5).

* :class:`DhChain` — analytic, modified Denavit–Hartenberg (Craig) parameters
  derived from the module geometry (module size and joint axes of
  :class:`~modrob_drake.formation.Formation`), vectorised with numpy over a
  batch of joint tuples; also the translational Jacobian of every module end.
* :class:`DrakeChainFk` — Drake's ``MultibodyPlant`` of the formation's own
  SDFormat model (``Formation.to_sdf()``), frame poses by
  ``CalcRelativeTransform`` and Jacobians by
  ``CalcJacobianTranslationalVelocity``; the reference the analytic model is
  tested against.

Both express every point in the base module's frame ``m0`` (for a floating
snake too: only the relative kinematics matter), and both give the far end of
*every* module ``k`` (frame ``m<k>_end``): the end of module ``k`` of a chain
is the working point of its child formation of ``k + 1`` modules — the
parent → children trick of report §3 reads them from a single FK pass.

Joint order is actuator order (``Formation.joint_names``); ``q`` are the
joint angles in radians, positive about the joint axis of the SDFormat model.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from modrob_drake.formation import AXES, Formation, from_name

__all__ = ["DhChain", "DhParameters", "DrakeChainFk", "FK_METHODS", "as_formation",
           "check_joint_batch", "chain_fk"]

#: Names of the FK methods (stored in sample files).
FK_METHODS = ("dh", "drake")

_EPS = 1e-12


def as_formation(formation: Formation | str) -> Formation:
    """``formation`` itself, or the preset of that name; it must be a chain.

    Raises ``ValueError`` for a tree formation (the IK of SPEC §3 is for
    chains; a tree has several working points).
    """
    if isinstance(formation, str):
        formation = from_name(formation)
    if not isinstance(formation, Formation):
        raise ValueError(f"formation must be a Formation or a preset name; got {formation!r}")
    if not formation.is_chain():
        raise ValueError(
            f"formation {formation.name!r} is not a chain (every module on the front face of "
            "the previous one); learned IK (SPEC §3) handles chain formations only")
    return formation


def check_joint_batch(q, num_joints: int, name: str = "q") -> tuple[np.ndarray, bool]:
    """``q`` as a float array of shape (B, num_joints); also whether it was a single tuple."""
    arr = np.asarray(q, dtype=float)
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != num_joints:
        raise ValueError(f"{name} must have shape (B, {num_joints}) or ({num_joints},); "
                         f"got {np.shape(q)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr, single


# ---------------------------------------------------------------------- DH
def _rot_x(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def _frame(x: np.ndarray, z: np.ndarray, o: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, 0] = x
    X[:3, 1] = np.cross(z, x)
    X[:3, 2] = z
    X[:3, 3] = o
    return X


def _perpendicular(z: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``z``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = helper - z * float(helper @ z)
    return v / np.linalg.norm(v)


class DhParameters:
    """Modified DH parameters (Craig) of a chain: ``T_{i-1,i} = Rx(α_{i-1}) Tx(a_{i-1}) Rz(θ_i) Tz(d_i)``.

    Arrays are indexed by joint ``i = 0..n-1`` (0-based; Craig's ``i = 1..n``):
    ``alpha[i], a[i]`` are Craig's ``α_{i-1}, a_{i-1}``, ``d[i]`` is ``d_i``
    and ``theta0[i]`` the constant offset, ``θ_i = q_i + theta0[i]``.
    ``X_M_D0`` is the pose (4×4) of the DH base frame 0 in the base module
    frame ``m0`` (frame 0 is frame 1 at ``q_1 = 0``, so ``α_0 = a_0 = d_1 =
    θ_1⁰ = 0``). ``tool[k]`` is the end of module ``k`` in DH frame
    ``tool_joint[k]`` (the frame of the last joint of module ``k``).
    """

    def __init__(self, alpha, a, d, theta0, X_M_D0, tool, tool_joint) -> None:
        self.alpha = np.asarray(alpha, dtype=float)
        self.a = np.asarray(a, dtype=float)
        self.d = np.asarray(d, dtype=float)
        self.theta0 = np.asarray(theta0, dtype=float)
        self.X_M_D0 = np.asarray(X_M_D0, dtype=float)
        self.tool = np.asarray(tool, dtype=float)
        self.tool_joint = np.asarray(tool_joint, dtype=int)

    def table(self) -> list[dict[str, float]]:
        """The DH table as rows ``{alpha, a, d, theta0}`` (radians, metres)."""
        return [dict(alpha=float(al), a=float(a), d=float(d), theta0=float(t))
                for al, a, d, t in zip(self.alpha, self.a, self.d, self.theta0)]


def _derive_dh(formation: Formation) -> DhParameters:
    """Modified DH parameters from the module geometry (SPEC §3: analytic FK).

    Joint ``j`` of module ``i`` turns about ``AXES[axis]`` through module
    ``i``'s origin (the middle of the module, where its halves meet); at zero
    angles the module frames are ``Formation.module_poses()``. Frame ``j``
    sits where the common normal of joint axes ``j`` and ``j+1`` meets axis
    ``j``, ``x_j`` along that normal; for parallel axes the origin is where
    the previous normal meets the axis (so ``d_j = 0``), for intersecting axes
    ``x_j = ±z_j × z_{j+1}``; the last frame keeps ``x_{n-1} = x_{n-2}``.
    The construction is checked: FK at ``q = 0`` must reproduce the frames.
    """
    poses = formation.module_poses()
    jpm = formation.module.joints
    axes = formation.joint_axes
    n = formation.num_joints
    s = formation.module.size
    pts = []
    dirs = []
    for j in range(n):
        X = poses[j // jpm]
        pts.append(X[:3, 3].copy())
        dirs.append(X[:3, :3] @ np.array(AXES[axes[j]], dtype=float))
    ends = [poses[k] @ np.array([s / 2.0, 0.0, 0.0, 1.0]) for k in range(formation.num_modules)]
    ends = [e[:3] for e in ends]

    frames: list[np.ndarray] = []
    foot_prev: np.ndarray | None = None  # where the previous common normal meets axis j
    x_prev: np.ndarray | None = None
    for j in range(n):
        z, p = dirs[j], pts[j]
        o = p.copy() if foot_prev is None else foot_prev
        if j < n - 1:
            z2, p2 = dirs[j + 1], pts[j + 1]
            c = np.cross(z, z2)
            if np.linalg.norm(c) > 1e-9:  # skew or intersecting: unique common normal
                w = p2 - p
                A = np.array([[z @ z, -(z @ z2)], [z @ z2, -(z2 @ z2)]])
                t, u = np.linalg.solve(A, np.array([w @ z, w @ z2]))
                o = p + t * z
                foot = p2 + u * z2
                normal = foot - o
                x = normal / np.linalg.norm(normal) if np.linalg.norm(normal) > 1e-9 \
                    else c / np.linalg.norm(c)
            else:  # parallel: any normal; keep o (d_j = 0)
                w = p2 - o
                perp = w - z * float(w @ z)
                if np.linalg.norm(perp) > 1e-9:
                    x = perp / np.linalg.norm(perp)
                    foot = o + perp
                else:  # collinear axes
                    x = x_prev if x_prev is not None else _perpendicular(z)
                    foot = o.copy()
            foot_prev = foot
        else:
            if x_prev is not None:
                x = x_prev
            else:  # single joint: x towards the working point (any perpendicular works)
                w = ends[-1] - o
                perp = w - z * float(w @ z)
                x = perp / np.linalg.norm(perp) if np.linalg.norm(perp) > 1e-9 \
                    else _perpendicular(z)
        x = x - z * float(x @ z)
        x = x / np.linalg.norm(x)
        frames.append(_frame(x, z, o))
        x_prev = x

    X_M_D0 = frames[0].copy()
    alpha = np.zeros(n)
    a = np.zeros(n)
    d = np.zeros(n)
    theta0 = np.zeros(n)
    prev = X_M_D0
    for j in range(n):
        Xp, Xj = prev, frames[j]
        xp, zp, op = Xp[:3, 0], Xp[:3, 2], Xp[:3, 3]
        xj, zj, oj = Xj[:3, 0], Xj[:3, 2], Xj[:3, 3]
        alpha[j] = math.atan2(float(np.cross(zp, zj) @ xp), float(zp @ zj))
        a[j] = float((oj - op) @ xp)
        d[j] = float((oj - op) @ zj)
        theta0[j] = math.atan2(float(np.cross(xp, xj) @ zj), float(xp @ xj))
        prev = Xj
    tool_joint = np.array([(k + 1) * jpm - 1 for k in range(formation.num_modules)])
    tool = np.array([(np.linalg.inv(frames[tool_joint[k]]) @ np.append(ends[k], 1.0))[:3]
                     for k in range(formation.num_modules)])
    params = DhParameters(alpha, a, d, theta0, X_M_D0, tool, tool_joint)
    # Self-check: the DH product at q = 0 reproduces the constructed frames.
    chain_frames = _dh_frames(params, np.zeros((1, n)))[0]
    err = max(float(np.abs(chain_frames[j] - frames[j]).max()) for j in range(n))
    if err > 1e-9:
        raise RuntimeError(f"DH derivation for {formation.name!r} is inconsistent ({err:g}); "
                           "the module geometry has a case the derivation does not handle")
    return params


def _dh_frames(params: DhParameters, q: np.ndarray) -> np.ndarray:
    """Poses (B, n, 4, 4) of every DH frame in ``m0`` for joint tuples ``q`` (B, n)."""
    B, n = q.shape
    out = np.empty((B, n, 4, 4))
    T = np.broadcast_to(params.X_M_D0, (B, 4, 4)).copy()
    theta = q + params.theta0
    ct, st = np.cos(theta), np.sin(theta)
    for j in range(n):
        # Constant part Rx(α) Tx(a), then Rz(θ) Tz(d).
        C = np.eye(4)
        C[:3, :3] = _rot_x(params.alpha[j])
        C[0, 3] = params.a[j]
        A = np.zeros((B, 4, 4))
        A[:, 0, 0] = ct[:, j]
        A[:, 0, 1] = -st[:, j]
        A[:, 1, 0] = st[:, j]
        A[:, 1, 1] = ct[:, j]
        A[:, 2, 2] = 1.0
        A[:, 2, 3] = params.d[j]
        A[:, 3, 3] = 1.0
        T = T @ (C @ A)
        out[:, j] = T
    return out


class DhChain:
    """Analytic FK and Jacobian of a chain formation from modified DH (Craig) parameters (SPEC §3).

    Args:
        formation: a chain :class:`Formation` or a preset name
            (``"manipulator-3"``).

    All methods take joint tuples ``q`` of shape (B, n) (or (n,)) and are
    vectorised over the batch.
    """

    def __init__(self, formation: Formation | str) -> None:
        self.formation = as_formation(formation)
        self.params = _derive_dh(self.formation)
        self.num_joints = self.formation.num_joints
        self.num_modules = self.formation.num_modules
        self.joint_names = tuple(self.formation.joint_names)
        lim = self.formation.module.joint_limit
        self.lower = np.full(self.num_joints, -lim)
        self.upper = np.full(self.num_joints, lim)

    def frames(self, q) -> np.ndarray:
        """Poses (B, n, 4, 4) of the DH frames of every joint in ``m0``."""
        q, _ = check_joint_batch(q, self.num_joints)
        return _dh_frames(self.params, q)

    def module_ends(self, q) -> np.ndarray:
        """Positions (B, num_modules, 3) of every module's far end (frames ``m<k>_end``) in ``m0``."""
        F = self.frames(q)
        P = self.params
        tool_h = np.append(P.tool, np.ones((self.num_modules, 1)), axis=1)  # (K, 4)
        sel = F[:, P.tool_joint]  # (B, K, 4, 4)
        return np.einsum("bkij,kj->bki", sel, tool_h)[..., :3]

    def end_point(self, q) -> np.ndarray:
        """The working point (far end of the last module) in ``m0``, shape (B, 3)."""
        return self.module_ends(q)[:, -1]

    def end_point_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Working point (B, 3) and its translational Jacobian ``∂p/∂q`` (B, 3, n) in ``m0``.

        For a revolute joint ``j`` the column is ``z_j × (p − o_j)`` with the
        joint axis ``z_j`` and a point ``o_j`` on it, both from the DH frames.
        """
        F = self.frames(q)
        P = self.params
        last = P.tool_joint[-1]
        T = F[:, last]
        p = (T[:, :3, :3] @ P.tool[-1]) + T[:, :3, 3]
        z = F[:, :, :3, 2]  # (B, n, 3)
        o = F[:, :, :3, 3]
        J = np.cross(z, p[:, None, :] - o)  # (B, n, 3)
        J[:, last + 1:] = 0.0
        return p, np.transpose(J, (0, 2, 1))

    def jacobian(self, q) -> np.ndarray:
        """Translational Jacobian (B, 3, n) of the working point, in ``m0``."""
        return self.end_point_and_jacobian(q)[1]

    def end_point_and_jacobian_single(self, q) -> tuple[list[float], list[list[float]]]:
        """One joint tuple: working point (3 floats) and Jacobian columns (n × 3 floats).

        The same modified DH product as :meth:`end_point_and_jacobian`, in
        plain Python floats for a *single* configuration — the control-loop
        case (SPEC §3: refined IK ≤ 0.2 ms per target), where numpy's
        per-call overhead on (1, 4, 4) arrays dominates. Per joint ``j``:
        ``R ← R·Rx(α_j)``, ``o ← o + a_j x``, ``R ← R·Rz(θ_j)``,
        ``o ← o + d_j z``; column ``j`` of ``J`` is ``z_j × (p − o_j)``
        (``J[j]`` is that column; zero beyond the last module's last joint).
        """
        consts = self._single_consts
        X = consts[0]
        x0, x1, x2, y0, y1, y2, z0, z1, z2, o0, o1, o2 = X
        zs: list[tuple[float, float, float]] = []
        os_: list[tuple[float, float, float]] = []
        for (ca, sa, a, d, t0), qj in zip(consts[1], q):
            # R·Rx(α): x stays, y' = ca y + sa z, z' = −sa y + ca z; o += a x.
            o0 += a * x0
            o1 += a * x1
            o2 += a * x2
            y0, y1, y2, z0, z1, z2 = (ca * y0 + sa * z0, ca * y1 + sa * z1, ca * y2 + sa * z2,
                                      ca * z0 - sa * y0, ca * z1 - sa * y1, ca * z2 - sa * y2)
            th = qj + t0
            c, s = math.cos(th), math.sin(th)
            x0, x1, x2, y0, y1, y2 = (c * x0 + s * y0, c * x1 + s * y1, c * x2 + s * y2,
                                      c * y0 - s * x0, c * y1 - s * x1, c * y2 - s * x2)
            o0 += d * z0
            o1 += d * z1
            o2 += d * z2
            zs.append((z0, z1, z2))
            os_.append((o0, o1, o2))
        t0_, t1_, t2_ = consts[2]
        p0 = o0 + t0_ * x0 + t1_ * y0 + t2_ * z0
        p1 = o1 + t0_ * x1 + t1_ * y1 + t2_ * z1
        p2 = o2 + t0_ * x2 + t1_ * y2 + t2_ * z2
        cols = []
        for j, ((a0, a1, a2), (b0, b1, b2)) in enumerate(zip(zs, os_)):
            if j > consts[3]:
                cols.append([0.0, 0.0, 0.0])
                continue
            r0, r1, r2 = p0 - b0, p1 - b1, p2 - b2
            cols.append([a1 * r2 - a2 * r1, a2 * r0 - a0 * r2, a0 * r1 - a1 * r0])
        return [p0, p1, p2], cols

    @functools.cached_property
    def _single_consts(self):
        """Constants of :meth:`end_point_and_jacobian_single` as Python floats."""
        P = self.params
        X = P.X_M_D0
        start = tuple(float(v) for v in (*X[:3, 0], *X[:3, 1], *X[:3, 2], *X[:3, 3]))
        joints = tuple((math.cos(al), math.sin(al), float(a), float(d), float(t))
                       for al, a, d, t in zip(P.alpha, P.a, P.d, P.theta0))
        # The working point is the last module's tool point in frame tool_joint[-1] = n − 1.
        last = int(P.tool_joint[-1])
        if last != self.num_joints - 1:
            raise RuntimeError("the working point must hang on the last joint's frame")
        return start, joints, tuple(float(v) for v in P.tool[-1]), last


# ---------------------------------------------------------------------- Drake
class DrakeChainFk:
    """FK and Jacobian from Drake's ``MultibodyPlant`` of ``Formation.to_sdf()`` (SPEC §3: simulation FK).

    The model's frame ``m0`` is welded to the world (for a snake too — its
    floating base does not change relative poses). Points are read from the
    frames ``m<k>_end`` by ``CalcRelativeTransform(context, m0, m<k>_end)``;
    the Jacobian is ``CalcJacobianTranslationalVelocity`` of ``m<n-1>_end``'s
    origin measured and expressed in ``m0``. A loop over the batch (the plant
    evaluates one configuration at a time).
    """

    def __init__(self, formation: Formation | str) -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        self.formation = as_formation(formation)
        self.num_joints = self.formation.num_joints
        self.num_modules = self.formation.num_modules
        plant = MultibodyPlant(time_step=0.0)
        (instance,) = Parser(plant).AddModelsFromString(self.formation.to_sdf(), "sdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("m0", instance))
        plant.Finalize()
        self.plant = plant
        self.instance = instance
        self._context = plant.CreateDefaultContext()
        self._frame_m0 = plant.GetFrameByName("m0", instance)
        self._frame_ends = [plant.GetFrameByName(f"m{k}_end", instance)
                            for k in range(self.num_modules)]
        joints = [plant.GetJointByName(name, instance) for name in self.formation.joint_names]
        self._q_index = np.array([j.position_start() for j in joints], dtype=int)
        self._v_index = np.array([j.velocity_start() for j in joints], dtype=int)
        if plant.num_positions() != self.num_joints:
            raise RuntimeError(f"plant has {plant.num_positions()} positions, expected "
                               f"{self.num_joints}")

    def _set(self, q_row: np.ndarray) -> None:
        q_full = np.zeros(self.plant.num_positions())
        q_full[self._q_index] = q_row
        self.plant.SetPositions(self._context, q_full)

    def module_ends(self, q) -> np.ndarray:
        """Positions (B, num_modules, 3) of every frame ``m<k>_end`` in ``m0``."""
        q, _ = check_joint_batch(q, self.num_joints)
        out = np.empty((q.shape[0], self.num_modules, 3))
        for b in range(q.shape[0]):
            self._set(q[b])
            for k, frame in enumerate(self._frame_ends):
                out[b, k] = self.plant.CalcRelativeTransform(
                    self._context, self._frame_m0, frame).translation()
        return out

    def end_point(self, q) -> np.ndarray:
        """The working point (frame ``m<n-1>_end``) in ``m0``, shape (B, 3)."""
        return self.module_ends(q)[:, -1]

    def gravity_torques(self, q) -> np.ndarray:
        """Joint torques of gravity ``τ_g(q)`` (B, n), ``CalcGravityGeneralizedForces``.

        Gravity is the plant's (``plant.mutable_gravity_field()``), expressed
        in ``m0`` since ``m0`` is welded to the world with the identity pose.
        """
        q, _ = check_joint_batch(q, self.num_joints)
        out = np.empty_like(q)
        for b in range(q.shape[0]):
            self._set(q[b])
            out[b] = self.plant.CalcGravityGeneralizedForces(self._context)[self._v_index]
        return out

    def jacobian(self, q) -> np.ndarray:
        """Drake's translational Jacobian (B, 3, n) of the working point in ``m0``."""
        from pydrake.multibody.tree import JacobianWrtVariable

        q, _ = check_joint_batch(q, self.num_joints)
        out = np.empty((q.shape[0], 3, self.num_joints))
        for b in range(q.shape[0]):
            self._set(q[b])
            J = self.plant.CalcJacobianTranslationalVelocity(
                self._context, JacobianWrtVariable.kV, self._frame_ends[-1], np.zeros(3),
                self._frame_m0, self._frame_m0)
            out[b] = J[:, self._v_index]
        return out


@functools.lru_cache(maxsize=32)
def _cached_chain(formation: Formation, method: str):
    return DhChain(formation) if method == "dh" else DrakeChainFk(formation)


def chain_fk(formation: Formation | str, method: str = "dh") -> DhChain | DrakeChainFk:
    """The FK object of a chain formation for ``method`` ``"dh"`` or ``"drake"`` (cached)."""
    if method not in FK_METHODS:
        raise ValueError(f"method must be one of {FK_METHODS}; got {method!r}")
    return _cached_chain(as_formation(formation), method)
