"""Par4 kinematics: IGM, DGM, velocity and acceleration models, static force map.

Frames and conventions are those of ROBOT_MODEL.md: base frame at the centre of the motor plane,
z up; operational coordinates X = (x, y, z, θ) of the controlled point D [m, m, m, rad]; joints
q = (q1..q4) [rad], q_i = 0 arm horizontal and outward, q_i > 0 down.

Every array function accepts one sample, shape ``(4,)``, or a batch, shape ``(n, 4)``, and returns
the same leading shape. Geometry per chain i (thesis (2.32)–(2.38), renamed):

    A_i(q_i) = P_i + L (cos q_i w_i − sin q_i e_z)             arm tip (2.36)
    B_i(X)   = D + k_i h n(θ) + e_i,   n(θ) = (−sin θ, cos θ, 0)  forearm end on the plate
    ‖A_i − B_i‖² = l²                                          closure (2.31)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from par4_driver.errors import KinematicsError
from par4_driver.model.config import RobotConfig

if TYPE_CHECKING:
    from par4_driver.model.singularity import SingularityMargins

__all__ = ["ChainMotion", "ClosureMotion", "DgmResult", "IgmReport", "Kinematics"]

F64 = NDArray[np.float64]

# DGM Newton step caps [m], [rad]: keep cold-seeded iterations in the working assembly mode.
MAX_STEP_XYZ = 0.2
MAX_STEP_THETA = 0.5
# Default margin [rad] beyond the workspace θ range accepted by the DGM (Kinematics.theta_margin).
THETA_MARGIN = 0.35
# Default margin [rad] beyond the joint limits within which the DGM accepts measured joints.
JOINT_MARGIN = 0.2


@dataclass(frozen=True, slots=True)
class IgmReport:
    """Per-sample, per-chain outcome of the IGM, without raising.

    Attributes:
        q: joint angles [rad], shape (n, 4); NaN where a chain is unreachable.
        reachable: Δ_i ≥ 0 (2.41), shape (n, 4).
        within_limits: reachable and inside the joint position limits, shape (n, 4).
        discriminant: Δ_i normalised by ρ_i² (1 − (K/ρ)²), shape (n, 4); < 0 = unreachable.
    """

    q: F64
    reachable: NDArray[np.bool_]
    within_limits: NDArray[np.bool_]
    discriminant: F64

    @property
    def ok(self) -> NDArray[np.bool_]:
        """Per sample: all four chains reachable within limits, shape (n,)."""
        return np.all(self.within_limits, axis=-1)


@dataclass(frozen=True, slots=True)
class DgmResult:
    """Outcome of the DGM for one sample: pose, Newton iterations used, closure residual [m]."""

    pose: F64
    iterations: int
    residual: float


@dataclass(frozen=True, slots=True)
class ChainMotion:
    """Joint motion and J_x for a batch of n poses, chain-major (``Kinematics.motion_columns``).

    Attributes:
        q, qd, qdd: joints [rad], speeds [rad/s], accelerations [rad/s²], each (4, n).
        jq: diag J_q = d_i·∂A_i/∂q_i [m²/rad], (4, n).
        jx_columns: J_x's columns (d_x, d_y, d_z [m], k h d·n'(θ) [m²/rad]), each (4, n):
            J_x[k, i, r] = jx_columns[r][i, k] (row i of J_x = chain i).
        sin_theta, cos_theta: sin θ and cos θ of the poses, (n,) (for the dynamics).
        cos_q: cos q, (4, n) (for the arms' gravity).
    """

    q: F64
    qd: F64
    qdd: F64
    jq: F64
    jx_columns: tuple[F64, F64, F64, F64]
    sin_theta: F64
    cos_theta: F64
    cos_q: F64


_F64 = np.dtype(np.float64)


def _as_batch(a: ArrayLike, name: str, width: int = 4) -> tuple[F64, bool]:
    """Return ``a`` as float array (n, width) and whether the input was a single sample.

    Raises KinematicsError for anything but real numbers (strings, None, ragged lists, and
    complex values, which numpy would otherwise cut to their real part) and for other shapes.
    """
    if type(a) is np.ndarray and a.dtype is _F64:
        arr = a  # the hot path: already floats
    else:
        try:
            raw = np.asarray(a)
            if raw.dtype.kind not in "biuf":  # complex, strings, objects
                raise TypeError(f"dtype {raw.dtype} is not real numbers")
            arr = raw.astype(float, copy=False)
        except (TypeError, ValueError) as err:
            raise KinematicsError(f"{name}: expected real numbers, got {a!r:.100}: {err}") from err
    if arr.ndim == 1 and arr.shape[0] == width:
        return arr[None, :], True
    if arr.ndim == 2 and arr.shape[1] == width:
        return arr, False
    raise KinematicsError(f"{name}: expected shape ({width},) or (n, {width}), got {arr.shape}")


def _four(v: ArrayLike, name: str) -> list[float]:
    """One sample as a list of 4 finite floats (the single-sample DGMs' input: no numpy
    per-call overhead on the hot path, an ndarray (4,) of floats), else KinematicsError:
    another shape, strings, None, complex values (numpy would cut them to their real part),
    NaN or inf."""
    if type(v) is np.ndarray and v.dtype is _F64 and v.shape == (4,):
        vals: list[float] = v.tolist()
    else:
        try:
            raw = np.asarray(v)
            ok = raw.dtype.kind in "biuf" and raw.shape == (4,)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise KinematicsError(f"{name}: expected 4 values (real numbers), got {v!r:.100}")
        vals = raw.astype(float).tolist()
    a, b, c, d = vals
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c) and math.isfinite(d)):
        raise KinematicsError(f"{name} {vals}: non-finite value")
    return vals


def _check_finite(arr: F64, name: str) -> None:
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise KinematicsError(
            f"{name}: non-finite value {arr[tuple(bad)]} at sample {bad[0]}, component {bad[1]}"
        )


class ClosureMotion:
    """What every closed-chain model derives the same way from its own ``igm_report``,
    ``jacobians``, ``pose_velocity`` and ``_accel_term`` (the second-order closure
    J_q q̈ − J_x Ẍ + c = 0): the IGM's errors, the velocity, acceleration and static models.
    Shared by the Par4, the Héli4 and the Dual4 (which has its own ``joints_from_pose``)."""

    q_min: float | F64  # joint position limits [rad]
    q_max: float | F64

    def igm_report(self, X: ArrayLike) -> IgmReport:
        """Per sample and chain: the IGM without raising (each model's own)."""
        raise NotImplementedError

    def _unreachable(self, X: F64, chain: int) -> str:
        """Why pose X (4,) has no closure for chain ``chain`` (0-based), for the error."""
        raise NotImplementedError

    def jacobians(self, X: ArrayLike, q: ArrayLike) -> tuple[F64, F64]:
        """(J_x, J_q) of J_x Ẋ = J_q q̇ (each model's own)."""
        raise NotImplementedError

    def pose_velocity(self, X: ArrayLike, q: ArrayLike, qd: ArrayLike) -> F64:
        """Ẋ = J q̇ (each model's own)."""
        raise NotImplementedError

    def _accel_term(
        self, Xb: F64, qb: F64, Xdb: F64, qdb: F64 | None
    ) -> tuple[F64, F64, F64, F64]:
        """J_x, diag J_q, c of the second-order closure, and q̇ (each model's own)."""
        raise NotImplementedError

    def joints_from_pose(self, X: ArrayLike, *, check_limits: bool = True) -> F64:
        """IGM: joint angles [rad] for poses X (x, y, z, θ) [m, rad], base frame (the Par4:
        (2.39)–(2.42); the Héli4: (2.62)–(2.63)).

        Args:
            X: shape (4,) or (n, 4).
            check_limits: also require every joint inside the configured position limits.

        Returns:
            q, same leading shape as X.

        Raises:
            KinematicsError: wrong shape, non-finite input, a chain that cannot reach the pose, or
                (with ``check_limits``) a joint outside its limits; names sample, chain, value.
        """
        Xb, single = _as_batch(X, "pose")
        rep = self.igm_report(Xb)
        if not np.all(rep.reachable):
            n, i = np.argwhere(~rep.reachable)[0]
            raise KinematicsError(
                f"pose {np.round(Xb[n], 6).tolist()} (sample {n}) is unreachable: "
                + self._unreachable(Xb[n], int(i))
            )
        if check_limits and not np.all(rep.within_limits):
            n, i = np.argwhere(~rep.within_limits)[0]
            raise KinematicsError(
                f"pose {np.round(Xb[n], 6).tolist()} (sample {n}) needs joint_{i + 1} = "
                f"{math.degrees(rep.q[n, i]):.3f} deg, outside the limits "
                f"[{math.degrees(self.q_min):.1f}, {math.degrees(self.q_max):.1f}] deg"
            )
        return rep.q[0] if single else rep.q

    def jacobian(self, X: ArrayLike, q: ArrayLike) -> F64:
        """J = J_x⁻¹ J_q (2.44; the Dual4's (2.120)): Ẋ = J q̇; shape (4, 4) or (n, 4, 4)."""
        Jx, Jq = self.jacobians(X, q)
        return np.linalg.solve(Jx, Jq)

    def pose_acceleration(
        self, X: ArrayLike, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike
    ) -> tuple[F64, F64]:
        """Ẍ = J q̈ + J̇ q̇ (3.36) and Ẋ = J q̇, from joint motion; each shaped like X.

        Returns:
            (Ẋ [m/s, rad/s], Ẍ [m/s², rad/s²]).
        """
        Xb, single = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        qdb, _ = _as_batch(qd, "joint velocity")
        qddb, _ = _as_batch(qdd, "joint acceleration")
        Xd = self.pose_velocity(Xb, qb, qdb)
        Jx, jq, c, _ = self._accel_term(Xb, qb, Xd, qdb)
        Xdd = np.linalg.solve(Jx, (jq * qddb + c)[..., None])[..., 0]
        return (Xd[0], Xdd[0]) if single else (Xd, Xdd)

    def jdot_qdot(self, X: ArrayLike, q: ArrayLike, qd: ArrayLike) -> F64:
        """J̇ q̇ [m/s², rad/s²]: the pose acceleration at q̈ = 0; shaped like X."""
        qdd = np.zeros_like(np.asarray(qd, dtype=float))
        return self.pose_acceleration(X, q, qd, qdd)[1]

    def joint_acceleration(
        self, X: ArrayLike, q: ArrayLike, Xd: ArrayLike, Xdd: ArrayLike
    ) -> tuple[F64, F64]:
        """q̇ and q̈ [rad/s, rad/s²] from the pose velocity and acceleration; each shaped like X.

        Uses q̈ = J_q⁻¹ (J_x Ẍ − c) with c from the second-order closure (no finite differences).
        """
        qd, qdd, _, _ = self.joint_motion(X, q, Xd, Xdd)
        return (qd[0], qdd[0]) if np.ndim(X) == 1 else (qd, qdd)

    def joint_motion(
        self, X: ArrayLike, q: ArrayLike, Xd: ArrayLike, Xdd: ArrayLike
    ) -> tuple[F64, F64, F64, F64]:
        """Batch form of ``joint_acceleration`` that also returns J_x (n, 4, 4), diag J_q (n, 4).

        For callers (trajectory resolution) that need the Jacobians again, e.g. for torques.
        """
        Xb, _ = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        Xdb, _ = _as_batch(Xd, "pose velocity")
        Xddb, _ = _as_batch(Xdd, "pose acceleration")
        Jx, jq, c, qd = self._accel_term(Xb, qb, Xdb, None)  # one pass over the chains
        qdd = (np.einsum("nij,nj->ni", Jx, Xddb) - c) / jq
        return qd, qdd, Jx, jq

    def joint_torques_from_wrench(self, X: ArrayLike, q: ArrayLike, f: ArrayLike) -> F64:
        """Static force map τ = Jᵀ f (3.7): f = (F_x, F_y, F_z [N], M_θ [N·m]) at D → τ [N·m]."""
        Jt = np.swapaxes(self.jacobian(X, q), -1, -2)
        fb = np.asarray(f, dtype=float)
        return np.einsum("...ij,...j->...i", Jt, fb)


class Kinematics(ClosureMotion):
    """Geometric and velocity models of one Par4 robot (vectorised over samples).

    Args:
        config: the robot; its geometry, amplifier and joint limits are used.
        dgm_tolerance: closure residual accepted by the DGM [m] (|‖A_i B_i‖ − l| for every chain).
        dgm_max_iterations: Newton iterations before the DGM reports non-convergence.
        theta_margin: how far [rad] beyond the workspace's θ range a measured plate angle is
            still accepted by the DGM (following error, a robot pushed by hand); the
            closure's other solutions lie further out (see ``dgm_one``).
        joint_margin: how far [rad] beyond the joint limits a measured joint is still
            accepted by the DGM (a joint outside is an error, never taken modulo 2π).
    """

    # Elbow-out working mode: the root t = (K + J)/(√Δ − I) of (2.41), equivalently J_q[i, i] < 0.
    BRANCH = 1.0

    def __init__(
        self,
        config: RobotConfig,
        *,
        dgm_tolerance: float = 1e-12,
        dgm_max_iterations: int = 30,
        theta_margin: float = THETA_MARGIN,
        joint_margin: float = JOINT_MARGIN,
    ) -> None:
        self.config = config
        g = config.geometry
        self.L = g.arm_length
        self.l = g.forearm_length
        self.h = g.plate_h
        self.P = g.motor_positions
        self.w = g.arm_directions
        self.k = g.plate_shift
        self.e = g.plate_offsets
        self._pe = self.P[:, :2] - self.e[:, :2]  # horizontal P_i − e_i, (4, 2)
        self.yaw_gain = config.amplifier.yaw_gain
        self.q_min = config.joint_limits.position_min
        self.q_max = config.joint_limits.position_max
        self.dgm_tolerance = dgm_tolerance
        self.dgm_max_iterations = dgm_max_iterations
        ws = config.workspace
        if not 0.0 <= theta_margin < 0.5 * math.pi:
            raise KinematicsError(f"theta_margin = {theta_margin} rad: need 0 <= margin < pi/2")
        # The plate angles the DGM accepts; θ is wrapped into (θ_c − π, θ_c + π] first.
        self.theta_range = (ws.theta_min - theta_margin, ws.theta_max + theta_margin)
        if not 0.0 <= joint_margin < math.pi:
            raise KinematicsError(f"joint_margin = {joint_margin} rad: need 0 <= margin < pi")
        self.joint_margin = joint_margin
        # The joint values the DGM accepts [rad], per joint (4,) each.
        self.joint_range = (
            np.broadcast_to(np.asarray(self.q_min, dtype=float) - joint_margin, (4,)).copy(),
            np.broadcast_to(np.asarray(self.q_max, dtype=float) + joint_margin, (4,)).copy(),
        )
        self._joint_lo, self._joint_hi = self.joint_range[0].tolist(), self.joint_range[1].tolist()
        self._theta_centre = 0.5 * (ws.theta_min + ws.theta_max)
        self.home_pose = np.array([0.0, 0.0, 0.5 * (ws.z_min + ws.z_max), 0.0])
        # Plain-float copies for the scalar DGM fast path (no numpy overhead per operation).
        self._wx = [float(v) for v in self.w[:, 0]]
        self._wy = [float(v) for v in self.w[:, 1]]
        self._kh = [float(v) * self.h for v in self.k]
        self._dgm_cx = (self.P[:, 0] - self.e[:, 0]).tolist()  # P_i − e_i
        self._dgm_cy = (self.P[:, 1] - self.e[:, 1]).tolist()
        self._dgm_lwx = [float(v) for v in self.L * self.w[:, 0]]
        self._dgm_lwy = [float(v) for v in self.L * self.w[:, 1]]
        # IGM constants: P_i − e_i and the arm directions, shape (4,).
        self._igm_cx = np.array(self._dgm_cx)
        self._igm_cy = np.array(self._dgm_cy)
        self._igm_wx = 2.0 * self.L * self.w[:, 0]
        self._igm_wy = 2.0 * self.L * self.w[:, 1]
        # The same constants as (4, 1) columns for the chain-major ``motion_columns``.
        self._t_kh = (self.k * self.h)[:, None]
        self._t_cx, self._t_cy = self._igm_cx[:, None], self._igm_cy[:, None]
        self._t_wx2, self._t_wy2 = self._igm_wx[:, None], self._igm_wy[:, None]
        self._t_wx, self._t_wy = self.w[:, 0:1].copy(), self.w[:, 1:2].copy()
        self._t_pe0, self._t_pe1 = self._pe[:, 0:1].copy(), self._pe[:, 1:2].copy()

    # ---- points --------------------------------------------------------------------------------

    def plate_points(self, X: ArrayLike) -> F64:
        """Forearm ends B_i (2.37)–(2.38), shape (n, 4, 3) or (4, 3) [m], base frame."""
        Xb, single = _as_batch(X, "pose")
        s, c = np.sin(Xb[:, 3:4]), np.cos(Xb[:, 3:4])
        B = np.empty((Xb.shape[0], 4, 3))
        B[..., 0] = Xb[:, 0:1] - self.k * self.h * s + self.e[:, 0]
        B[..., 1] = Xb[:, 1:2] + self.k * self.h * c + self.e[:, 1]
        B[..., 2] = Xb[:, 2:3]
        return B[0] if single else B

    def arm_points(self, q: ArrayLike) -> F64:
        """Arm tips (elbows) A_i (2.36), shape (n, 4, 3) or (4, 3) [m], base frame."""
        qb, single = _as_batch(q, "joints")
        A = np.empty((qb.shape[0], 4, 3))
        cq = np.cos(qb)
        A[..., 0] = self.P[:, 0] + self.L * cq * self.w[:, 0]
        A[..., 1] = self.P[:, 1] + self.L * cq * self.w[:, 1]
        A[..., 2] = -self.L * np.sin(qb)
        return A[0] if single else A

    def tool_yaw(self, theta: ArrayLike) -> F64:
        """Tool yaw [rad] about +z for plate angle θ: (−1)^α ρ θ (2.6)."""
        return self.yaw_gain * np.asarray(theta, dtype=float)

    def plate_angle(self, tool_yaw: ArrayLike) -> F64:
        """Plate angle θ [rad] that gives the tool yaw [rad] (inverse of ``tool_yaw``)."""
        return np.asarray(tool_yaw, dtype=float) / self.yaw_gain

    # ---- IGM -----------------------------------------------------------------------------------

    def _igm_terms(self, Xb: F64) -> tuple[F64, F64, F64]:
        """I_i, J_i, K_i of (2.39)–(2.40) for poses (n, 4): I (n, 1), J and K (n, 4).

        I sin q + J cos q + K = 0 is ‖A_i − B_i‖² = l² with d = P_i − B_i: I = −2L d_z,
        J = 2L d·w_i, K = ‖d‖² + L² − l².
        """
        z = Xb[:, 2:3]
        s, c = np.sin(Xb[:, 3:4]), np.cos(Xb[:, 3:4])
        kh = self.k * self.h
        dx = kh * s
        dx += self._igm_cx
        dx -= Xb[:, 0:1]
        dy = kh * c
        np.subtract(self._igm_cy, dy, out=dy)
        dy -= Xb[:, 1:2]
        I = (2.0 * self.L) * z
        J = dx * self._igm_wx  # _igm_w* hold 2L w_i
        J += dy * self._igm_wy
        dx *= dx
        dy *= dy
        K = dx
        K += dy
        K += z * z + (self.L**2 - self.l**2)
        return I, J, K

    def igm_report(self, X: ArrayLike) -> IgmReport:
        """Solve the IGM for every sample and chain and report reachability; never raises on reach.

        Args:
            X: poses (x, y, z, θ) [m, rad], shape (4,) or (n, 4), base frame.

        Returns:
            IgmReport with arrays of shape (n, 4) (n = 1 for a single pose).
        """
        Xb, _ = _as_batch(X, "pose")
        _check_finite(Xb, "pose")
        I, J, K = self._igm_terms(Xb)
        rho2 = I * I + J * J
        disc = rho2 - K * K  # Δ of (2.41)
        with np.errstate(divide="ignore", invalid="ignore"):
            # Elbow-out root of (K − J) t² + 2I t + (K + J) = 0 (2.41)–(2.42), written as
            # t = (K + J) / (√Δ − I): the denominator is > 0 whenever the plate is below the
            # motor plane (I = 2Lz < 0), so no division by zero inside the workspace.
            q = 2.0 * np.arctan((K + J) / (np.sqrt(disc) - I))
            norm_disc = disc / rho2
        # Beyond ``theta_range`` (the workspace's θ ± theta_margin) the chains still close,
        # but the DGM cannot tell that pose from the closure's other solutions (``dgm_one``):
        # joints commanded there would be reported as another pose (θ = 3 rad at the centre
        # came back 8 cm lower at θ = 0.15). The robot's Π joint is not driven there.
        th = Xb[:, 3:4]
        travel = (th >= self.theta_range[0]) & (th <= self.theta_range[1])
        reachable = (disc >= 0.0) & np.isfinite(q) & travel
        q[~reachable] = np.nan
        within = reachable & (q >= self.q_min) & (q <= self.q_max)
        return IgmReport(q=q, reachable=reachable, within_limits=within, discriminant=norm_disc)

    def _unreachable(self, X: F64, chain: int) -> str:
        """Why pose X (4,) has no closure for chain ``chain`` (0-based): ``joints_from_pose``."""
        lo, hi = self.theta_range
        if not lo <= X[3] <= hi:
            return (
                f"θ = {X[3]:.4f} rad is outside the plate's range [{lo:.3f}, {hi:.3f}] rad "
                "(workspace θ ± theta_margin: beyond it the DGM cannot tell the pose from the "
                "closure's other solutions)"
            )
        return f"chain {chain + 1} cannot close (forearm l = {self.l} m too short for that point)"

    # ---- velocity model ------------------------------------------------------------------------

    def _chain_vectors(self, Xb: F64, qb: F64) -> tuple[F64, F64, F64, F64, F64]:
        """d = A − B (n, 4, 3), ∂A/∂q (n, 4, 3), n'(θ) (n, 3), n''(θ) (n, 3), ∂²A/∂q² (n, 4, 3).

        One pass (one sin/cos of q and θ) of ``arm_points`` − ``plate_points`` and their
        derivatives: A = P + L (cos q w, −sin q) (2.36), B = X + k h (−sin θ, cos θ, 0) + e.
        """
        sq, cq = np.sin(qb), np.cos(qb)
        Lc, Ls = self.L * cq, self.L * sq
        s, c = np.sin(Xb[:, 3:4]), np.cos(Xb[:, 3:4])
        kh = self.k * self.h
        wx, wy = self.w[:, 0], self.w[:, 1]
        d = np.empty((Xb.shape[0], 4, 3))
        d[..., 0] = self._pe[:, 0] + Lc * wx - Xb[:, 0:1] + kh * s
        d[..., 1] = self._pe[:, 1] + Lc * wy - Xb[:, 1:2] - kh * c
        d[..., 2] = -Ls - Xb[:, 2:3]
        dA = np.empty_like(d)
        dA[..., 0] = -Ls * wx
        dA[..., 1] = -Ls * wy
        dA[..., 2] = -Lc
        ddA = np.empty_like(d)
        ddA[..., 0] = -Lc * wx
        ddA[..., 1] = -Lc * wy
        ddA[..., 2] = Ls
        zero = np.zeros_like(s)
        dn = np.concatenate([-c, -s, zero], axis=1)  # n'(θ)
        ddn = np.concatenate([s, -c, zero], axis=1)  # n''(θ)
        return d, dA, dn, ddn, ddA

    def jacobians(self, X: ArrayLike, q: ArrayLike) -> tuple[F64, F64]:
        """J_x and J_q of J_x Ẋ = J_q q̇ (1.7), (3.13)–(3.14) / (3.51).

        Args:
            X: poses, shape (4,) or (n, 4); q: matching joints, same shape.

        Returns:
            (J_x, J_q), each (4, 4) or (n, 4, 4); rows are chains; J_q is diagonal.
        """
        Xb, single = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        if qb.shape != Xb.shape:
            raise KinematicsError(f"pose shape {Xb.shape} and joints shape {qb.shape} differ")
        _check_finite(Xb, "pose")
        _check_finite(qb, "joints")
        d, dA, dn, _, _ = self._chain_vectors(Xb, qb)
        Jx = np.empty((Xb.shape[0], 4, 4))
        Jx[..., :3] = d
        Jx[..., 3] = self.k * self.h * np.einsum("nic,nc->ni", d, dn)
        Jq = np.zeros_like(Jx)
        idx = np.arange(4)
        Jq[:, idx, idx] = np.einsum("nic,nic->ni", d, dA)
        return (Jx[0], Jq[0]) if single else (Jx, Jq)

    def pose_velocity(self, X: ArrayLike, q: ArrayLike, qd: ArrayLike) -> F64:
        """Ẋ = J q̇ (2.45) [m/s, rad/s] from joint speeds q̇ [rad/s]; shape like X."""
        Jx, Jq = self.jacobians(X, q)
        qdb, single = _as_batch(qd, "joint velocity")
        rhs = np.einsum("nij,nj->ni", np.atleast_3d(Jq) if Jq.ndim == 3 else Jq[None], qdb)
        out = np.linalg.solve(Jx if Jx.ndim == 3 else Jx[None], rhs[..., None])[..., 0]
        return out[0] if single else out

    def joint_velocity(self, X: ArrayLike, q: ArrayLike, Xd: ArrayLike) -> F64:
        """q̇ = J_q⁻¹ J_x Ẋ [rad/s] from the pose velocity Ẋ [m/s, rad/s]; shape like X."""
        Jx, Jq = self.jacobians(X, q)
        Xdb, single = _as_batch(Xd, "pose velocity")
        Jx3 = Jx if Jx.ndim == 3 else Jx[None]
        jq = np.diagonal(Jq if Jq.ndim == 3 else Jq[None], axis1=1, axis2=2)
        out = np.einsum("nij,nj->ni", Jx3, Xdb) / jq
        return out[0] if single else out

    def _accel_term(
        self, Xb: F64, qb: F64, Xdb: F64, qdb: F64 | None
    ) -> tuple[F64, F64, F64, F64]:
        """J_x, diag J_q, c of the second-order closure J_q q̈ − J_x Ẍ + c = 0, and q̇.

        Differentiating d_i·ḋ_i = 0 gives c_i = ‖ḋ_i‖² + d_i·(A_i'' q̇_i² − k_i h n''(θ) θ̇²).
        With ``qdb`` None, q̇ = J_q⁻¹ J_x Ẋ is computed from the same chain vectors.
        """
        d, dA, dn, ddn, ddA = self._chain_vectors(Xb, qb)
        Jx = np.empty((Xb.shape[0], 4, 4))
        Jx[..., :3] = d
        Jx[..., 3] = self.k * self.h * np.einsum("nic,nc->ni", d, dn)
        jq = np.einsum("nic,nic->ni", d, dA)
        if qdb is None:
            qdb = np.einsum("nij,nj->ni", Jx, Xdb) / jq
        kh = (self.k * self.h)[None, :, None]
        dd = dA * qdb[..., None] - Xdb[:, None, :3] - kh * dn[:, None, :] * Xdb[:, None, 3:4]
        second = ddA * (qdb**2)[..., None] - kh * ddn[:, None, :] * (Xdb[:, 3:4] ** 2)[..., None]
        c = np.einsum("nic,nic->ni", dd, dd) + np.einsum("nic,nic->ni", d, second)
        return Jx, jq, c, qdb

    def resolve_motion(
        self, X: ArrayLike, Xd: ArrayLike, Xdd: ArrayLike, *, check_limits: bool = True
    ) -> tuple[F64, F64, F64, F64, F64]:
        """IGM and joint motion in one pass: ``joints_from_pose`` then ``joint_motion``.

        Args:
            X, Xd, Xdd: poses (x, y, z, θ) [m, rad], their velocities [m/s, rad/s] and
                accelerations [m/s², rad/s²], base frame, each (n, 4).
            check_limits: as ``joints_from_pose``.

        Returns:
            (q [rad], q̇ [rad/s], q̈ [rad/s²], J_x (n, 4, 4), diag J_q (n, 4)): the values of
            the two calls up to rounding (q and J_x bit for bit; the chain sums are added in
            another order than einsum's: ~1e-16 relative; test_kinematics). Raises as
            ``joints_from_pose``.
        """
        Xb, _ = _as_batch(X, "pose")
        Xdb, _ = _as_batch(Xd, "pose velocity")
        Xddb, _ = _as_batch(Xdd, "pose acceleration")
        m = self.motion_columns(Xb, Xdb, Xddb, check_limits=check_limits)
        Jx = np.stack(m.jx_columns).transpose(2, 1, 0).copy()  # (n, chain, component)
        return m.q.T.copy(), m.qd.T.copy(), m.qdd.T.copy(), Jx, m.jq.T.copy()

    def motion_columns(
        self, Xb: F64, Xdb: F64, Xddb: F64, *, check_limits: bool = True
    ) -> ChainMotion:
        """``resolve_motion``'s work for batches (n, 4) (no shape checks), chain-major.

        Every result is (4, n): row i is chain i (the transpose of the public layout). On
        (4, n) arrays a per-chain constant is a (4, 1) column and a per-pose value a (1, n)
        row, so numpy's broadcasts run long contiguous inner loops (on (n, 4) arrays they run
        n loops of 4, ~3× the cost of a plain operation at n = 150).

        What the fusion saves (about half the CPU of ``joints_from_pose`` + ``joint_motion``
        at n = 100..400): sin/cos of θ once for the IGM, the chain vectors and the dynamics,
        k_i h sin θ and k_i h cos θ once for d_i, n'(θ) and n''(θ), no (n, 4, 3) temporaries
        and no einsum (the chain sums written out), no IgmReport; one sum tests the poses for
        NaN and inf (``joints_from_pose`` then raises the usual error).
        """
        P = np.ascontiguousarray(Xb.T)  # (4, n): rows x, y, z, θ
        V = np.ascontiguousarray(Xdb.T)
        Acc = np.ascontiguousarray(Xddb.T)
        th_lo, th_hi = self.theta_range
        if not np.isfinite(P.sum()) or not th_lo <= P[3].min() <= P[3].max() <= th_hi:
            # a NaN or inf pose (or, harmlessly, an overflowing sum), or θ out of range
            self.joints_from_pose(Xb, check_limits=check_limits)  # raises the usual error
        x, y, z = P[0:1], P[1:2], P[2:3]
        s, c = np.sin(P[3:4]), np.cos(P[3:4])
        kh = self._t_kh
        khs, khc = kh * s, kh * c  # k_i h sin θ, k_i h cos θ (4, n)
        q = self._igm_fast(x, y, z, khs, khc)
        if q is not None:
            lo = q.min()  # NaN if any q is (an unreachable chain: 0/0)
            ok = (lo >= self.q_min and q.max() <= self.q_max) if check_limits else lo == lo
        if q is None or not ok:
            # raises with the message (or, were it to pass, gives the IGM's values)
            q = np.ascontiguousarray(self.joints_from_pose(Xb, check_limits=check_limits).T)
        # chain vectors d = A − B, ∂A/∂q = (−L sin q w, −L cos q), ∂²A/∂q² = (−L cos q w,
        # L sin q) as in ``_chain_vectors``, one (4, n) array per component
        wx, wy = self._t_wx, self._t_wy
        cos_q = np.cos(q)
        Lc, Ls = self.L * cos_q, self.L * np.sin(q)
        d0 = Lc * wx
        d0 += self._t_pe0
        d0 -= x
        d0 += khs
        d1 = Lc * wy
        d1 += self._t_pe1
        d1 -= y
        d1 -= khc
        a2 = -Lc
        mLs = -Ls
        a0, a1 = mLs * wx, mLs * wy
        d2 = mLs - z
        # J_x's θ column k h d·n'(θ), n' = (−cos θ, −sin θ, 0); J_q = d·∂A/∂q (diagonal)
        jt = d0 * -c
        jt += d1 * -s
        jt *= kh
        jq = d0 * a0
        jq += d1 * a1
        jq += d2 * a2
        xd, yd, zd, td = V[0:1], V[1:2], V[2:3], V[3:4]
        qd = d0 * xd
        qd += d1 * yd
        qd += d2 * zd
        qd += jt * td
        qd /= jq
        # second-order closure c = ‖ḋ‖² + d·(A'' q̇² − k h n''(θ) θ̇²) (``_accel_term``), with
        # k h n' = (−khc, −khs, 0) and k h n'' = (khs, −khc, 0)
        e0 = a0 * qd
        e0 -= xd
        e0 += khc * td  # ḋ_x
        e1 = a1 * qd
        e1 -= yd
        e1 += khs * td
        e2 = a2 * qd
        e2 -= zd
        qd2, td2 = qd * qd, td * td
        cc = e0 * e0
        cc += e1 * e1
        cc += e2 * e2
        f0 = a2 * wx
        f0 *= qd2
        f0 -= khs * td2  # (A'' q̇² − k h n'' θ̇²)_x
        f1 = a2 * wy
        f1 *= qd2
        f1 += khc * td2
        f0 *= d0
        f1 *= d1
        f0 += f1
        f0 += d2 * (Ls * qd2)
        cc += f0
        qdd = d0 * Acc[0:1]
        qdd += d1 * Acc[1:2]
        qdd += d2 * Acc[2:3]
        qdd += jt * Acc[3:4]
        qdd -= cc
        qdd /= jq
        return ChainMotion(q, qd, qdd, jq, (d0, d1, d2, jt), s[0], c[0], cos_q)

    def _igm_fast(self, x: F64, y: F64, z: F64, khs: F64, khc: F64) -> F64 | None:
        """IGM q (4, n) from the pose rows x, y, z (1, n) and k_i h sin θ, k_i h cos θ
        (4, n), or None when a chain cannot close (Δ < 0 or not finite: the caller then lets
        ``joints_from_pose`` raise; q is NaN where K + J = √Δ − I = 0). The operations of
        ``_igm_terms`` and ``igm_report`` without the report."""
        dx = khs + self._t_cx
        dx -= x
        dy = self._t_cy - khc
        dy -= y
        I = (2.0 * self.L) * z
        J = dx * self._t_wx2
        J += dy * self._t_wy2
        dx *= dx
        dy *= dy
        K = dx
        K += dy
        K += z * z + (self.L**2 - self.l**2)
        disc = J * J
        np.add(I * I, disc, out=disc)  # I² + J², in this order as in ``igm_report``
        disc -= K * K
        if not disc.min() >= 0.0:  # also NaN
            return None
        if I.max() < 0.0:  # plate below the motor plane: √Δ − I > 0, no division by zero
            q = np.sqrt(disc)
            q -= I
            np.divide(K + J, q, out=q)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                q = (K + J) / (np.sqrt(disc) - I)
        q = np.arctan(q, out=q)
        q *= 2.0
        return q

    # ---- DGM -----------------------------------------------------------------------------------

    def pose_from_joints(self, q: ArrayLike, seed: ArrayLike | None = None) -> F64:
        """DGM (2.43)–(2.45): pose X (x, y, z, θ) [m, rad] for joints q [rad].

        Newton on the four closure constraints, seeded with ``seed`` (the last pose when tracking;
        default: a cold solve from mid-workspace seeds). The result always satisfies the closure
        within ``dgm_tolerance`` and is the robot's own assembly (see ``dgm_one``); a seed that
        leads elsewhere is replaced by the cold solve.

        Args:
            q: shape (4,) or (n, 4). seed: pose(s), shape (4,) or like q.

        Raises:
            KinematicsError: bad shape, non-finite input, or no solution in the robot's assembly
                (names the sample).
        """
        qb, single = _as_batch(q, "joints")
        _check_finite(qb, "joints")
        if single:
            if seed is None:
                return self.dgm_cold(qb[0]).pose
            sb, one = _as_batch(seed, "seed")
            if not one:
                raise KinematicsError(f"seed: expected shape (4,), got {sb.shape}")
            return self.dgm_one(qb[0], sb[0]).pose
        return self._dgm_batch(qb, seed)

    def dgm_one(self, q: ArrayLike, seed: ArrayLike) -> DgmResult:
        """DGM for one sample (the tracking hot path) from ``seed``; see ``pose_from_joints``.

        A solution is accepted only in the robot's own assembly:

        - working mode elbow-out: J_q[i, i] = d_i·∂A_i/∂q_i < 0 for every chain (the IGM branch);
        - plate assembly: c_B − c_A = h n(θ) with θ, wrapped to (θ_c − π, θ_c + π] around the
          workspace centre θ_c, inside ``theta_range`` (the workspace's θ range widened by
          ``theta_margin``). The closure (2.31) has other elbow-out solutions for the same q,
          with D 4–10 cm away from the true pose; Newton converges to them from seeds off by
          ≳ 1 rad in θ. For poses in the workspace they turn the Π joint by more than ~106°
          (|θ| ≥ 1.85 rad on the default robot, over thousands of random poses:
          test_kinematics); for poses in the margin band (|θ| up to 1.135 rad) they come as
          close as ~1.49 rad (test/peers/ISSUE9_CHECK.md). A plate turned beyond
          ``theta_range`` is outside what this check can tell apart: the DGM may then return
          the in-range solution instead of an error.
        - joints within the joint limits widened by ``joint_margin`` (the closure sees q only
          modulo 2π).

        The seed's θ is wrapped first (a seed 2π away is the same plate angle). When the seeded
        Newton fails or lands outside the assembly, a cold solve (``dgm_cold``) is tried before
        giving up. Pure-float code: at this size numpy's per-call overhead would dominate.

        Raises:
            KinematicsError: wrong length, non-finite values, or no solution in the assembly.
        """
        qs = _four(q, "joints")
        sd = _four(seed, "seed")
        self._check_joint_range(qs)
        sd[3] = self._wrap(sd[3])
        res = self._newton_one(qs, sd)
        if res is not None:
            return res
        return self._cold_one(qs, f"from seed {sd} nor ")

    def dgm_cold(self, q: ArrayLike) -> DgmResult:
        """DGM for one sample without a seed: Newton from the workspace centre (θ at its centre,
        then at both ends of ``theta_range``); for a restart, a jump or a reset."""
        qs = q.tolist() if isinstance(q, np.ndarray) else [float(v) for v in q]
        if len(qs) != 4 or not all(map(math.isfinite, qs)):
            raise KinematicsError(f"joints {qs}: need 4 finite values")
        self._check_joint_range(qs)
        return self._cold_one(qs, "")

    def _check_joint_range(self, qs: list[float]) -> None:
        """Measured joints must lie within the joint limits widened by ``joint_margin``: the
        closure only sees q modulo 2π, so an encoder value a turn off (or corrupt) would give the
        pose of another angle without this check."""
        lo, hi = self._joint_lo, self._joint_hi
        for i, v in enumerate(qs):
            if not lo[i] <= v <= hi[i]:
                raise KinematicsError(
                    f"DGM: joint_{i + 1} = {v:.6g} rad is outside its mechanical range "
                    f"[{lo[i]:.3f}, {hi[i]:.3f}] rad (joint limits ± {self.joint_margin} rad): "
                    "encoder fault, a wrapped or unreferenced encoder, or wrong offsets?"
                )

    def _wrap(self, theta: F64 | float) -> F64 | float:
        """θ [rad] (scalar or array) wrapped into (θ_c − π, θ_c + π] around the workspace
        centre θ_c. Python's % and ``np.mod`` both take the divisor's sign: one formula."""
        c = self._theta_centre
        return c - ((c - theta + math.pi) % (2.0 * math.pi) - math.pi)

    def _cold_seeds(self) -> tuple[list[float], ...]:
        x, y, z, _ = self.home_pose.tolist()
        lo, hi = self.theta_range
        return tuple([x, y, z, t] for t in (self._theta_centre, lo, hi))

    def _cold_one(self, qs: list[float], how: str) -> DgmResult:
        for s in self._cold_seeds():
            res = self._newton_one(qs, s)
            if res is not None:
                return res
        lo, hi = self.theta_range
        raise KinematicsError(
            f"DGM: no pose for joints {qs} rad in the robot's assembly (elbow-out, plate angle "
            f"in [{lo:.3f}, {hi:.3f}] rad) found {how}from the workspace centre: the joints are "
            "not a configuration of this robot (encoder fault, wrong joint order or offsets?)"
        )

    def _newton_one(self, qs: list[float], sd: list[float]) -> DgmResult | None:
        """Newton from ``sd``; the result if it converged in the robot's assembly, else None."""
        x, y, z, t = sd
        L, l2, inv2l = self.L, self.l * self.l, 0.5 / self.l
        wx, wy = self._wx, self._wy
        q0, q1, q2, q3 = qs
        sq = [math.sin(q0), math.sin(q1), math.sin(q2), math.sin(q3)]
        cq = [math.cos(q0), math.cos(q1), math.cos(q2), math.cos(q3)]
        # Arm tips are fixed during the iterations; the plate offsets e_i are folded in
        # (_dgm_c* = P_i − e_i, _dgm_lw* = L w_i).
        cx0, cx1, cx2, cx3 = self._dgm_cx
        cy0, cy1, cy2, cy3 = self._dgm_cy
        lx0, lx1, lx2, lx3 = self._dgm_lwx
        ly0, ly1, ly2, ly3 = self._dgm_lwy
        ax0, ax1, ax2, ax3 = (
            cx0 + lx0 * cq[0],
            cx1 + lx1 * cq[1],
            cx2 + lx2 * cq[2],
            cx3 + lx3 * cq[3],
        )
        ay0, ay1, ay2, ay3 = (
            cy0 + ly0 * cq[0],
            cy1 + ly1 * cq[1],
            cy2 + ly2 * cq[2],
            cy3 + ly3 * cq[3],
        )
        az0, az1, az2, az3 = -L * sq[0], -L * sq[1], -L * sq[2], -L * sq[3]
        kh0, kh1, kh2, kh3 = self._kh
        tol2l = self.dgm_tolerance / inv2l
        for it in range(self.dgm_max_iterations + 1):
            st, ct = math.sin(t), math.cos(t)
            # Unrolled over the four chains: this loop is the state node's hot path.
            d0x = ax0 - x + kh0 * st
            d0y = ay0 - y - kh0 * ct
            d0z = az0 - z
            F0 = d0x * d0x + d0y * d0y + d0z * d0z - l2
            d1x = ax1 - x + kh1 * st
            d1y = ay1 - y - kh1 * ct
            d1z = az1 - z
            F1 = d1x * d1x + d1y * d1y + d1z * d1z - l2
            d2x = ax2 - x + kh2 * st
            d2y = ay2 - y - kh2 * ct
            d2z = az2 - z
            F2 = d2x * d2x + d2y * d2y + d2z * d2z - l2
            d3x = ax3 - x + kh3 * st
            d3y = ay3 - y - kh3 * ct
            d3z = az3 - z
            F3 = d3x * d3x + d3y * d3y + d3z * d3z - l2
            worst = max(abs(F0), abs(F1), abs(F2), abs(F3))
            if worst <= tol2l:  # |‖d‖ − l| ≈ |F| / 2l
                d = ((d0x, d0y, d0z), (d1x, d1y, d1z), (d2x, d2y, d2z), (d3x, d3y, d3z))
                # Elbow-out working mode ⇔ J_q[i, i] = d_i·∂A_i/∂q_i < 0 for every chain.
                for i in range(4):
                    dx, dy, dz = d[i]
                    jq = -L * (sq[i] * (dx * wx[i] + dy * wy[i]) + cq[i] * dz)
                    if self.BRANCH * jq > 0.0:
                        return None
                t = self._wrap(t)
                if not self.theta_range[0] <= t <= self.theta_range[1]:
                    return None  # the other plate assembly
                return DgmResult(np.array([x, y, z, t]), it, worst * inv2l)
            step = _solve4(
                (
                    (d0x, d0y, d0z, -kh0 * (d0x * ct + d0y * st), 0.5 * F0),
                    (d1x, d1y, d1z, -kh1 * (d1x * ct + d1y * st), 0.5 * F1),
                    (d2x, d2y, d2z, -kh2 * (d2x * ct + d2y * st), 0.5 * F2),
                    (d3x, d3y, d3z, -kh3 * (d3x * ct + d3y * st), 0.5 * F3),
                )
            )  # X += J_x⁻¹ F / 2 (Newton on ‖A_i − B_i‖² − l² = 0)
            if step is None:
                return None
            sx, sy, sz, stt = step
            # Damping for cold seeds: a full Newton step from far away can overshoot into another
            # assembly mode; tracking seeds never reach these caps.
            big = max(abs(sx), abs(sy), abs(sz))
            scale = 1.0
            if big > MAX_STEP_XYZ:
                scale = MAX_STEP_XYZ / big
            if abs(stt) * scale > MAX_STEP_THETA:
                scale = MAX_STEP_THETA / abs(stt)
            x, y, z, t = x + scale * sx, y + scale * sy, z + scale * sz, t + scale * stt
        return None

    def _newton_batch(self, qb: F64, X0: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Newton on the closure for every sample from seeds ``X0`` (n, 4); never raises.

        Returns the poses and a mask of the samples that converged (closure within
        ``dgm_tolerance``) *and* lie in the elbow-out working mode (J_q[i, i] < 0 for every
        chain). θ is returned as iterated (not wrapped). A sample whose J_x became singular is
        reported as not converged.
        """
        X = np.array(X0, dtype=float, copy=True)
        A = self.arm_points(qb)
        l2 = self.l**2
        active = np.ones(qb.shape[0], dtype=bool)
        for _ in range(self.dgm_max_iterations):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            Xa = X[idx]
            d = A[idx] - self.plate_points(Xa)
            F = np.einsum("nic,nic->ni", d, d) - l2
            done = np.max(np.abs(F), axis=1) / (2.0 * self.l) <= self.dgm_tolerance
            active[idx[done]] = False
            sel = ~done
            if not np.any(sel):
                break
            s, c = np.sin(Xa[sel, 3]), np.cos(Xa[sel, 3])
            ds = d[sel]
            Jx = np.empty((ds.shape[0], 4, 4))
            Jx[..., :3] = ds
            Jx[..., 3] = self.k * self.h * (-ds[..., 0] * c[:, None] - ds[..., 1] * s[:, None])
            det = np.linalg.det(Jx)
            ok = np.isfinite(det) & (np.abs(det) > 1e-18)
            step = np.zeros((ds.shape[0], 4))
            if np.any(ok):
                step[ok] = np.linalg.solve(Jx[ok], 0.5 * F[sel][ok][..., None])[..., 0]
            big = np.max(np.abs(step[:, :3]), axis=1)
            scale = np.minimum(1.0, MAX_STEP_XYZ / np.maximum(big, 1e-300))
            scale = np.minimum(scale, MAX_STEP_THETA / np.maximum(np.abs(step[:, 3]), 1e-300))
            X[idx[sel]] = Xa[sel] + scale[:, None] * step
            X[idx[sel][~ok]] = np.nan  # singular: give up on this sample
            active[idx[sel][~ok]] = False
        good = ~active & np.all(np.isfinite(X), axis=1)
        if np.any(good):
            _, Jq = self.jacobians(X[good], qb[good])
            wrong = np.any(self.BRANCH * np.diagonal(Jq, axis1=1, axis2=2) > 0.0, axis=1)
            good[np.flatnonzero(good)[wrong]] = False
        return X, good

    def _assembled_batch(
        self, qb: F64, seeds: F64 | None, theta_range: tuple[float, float]
    ) -> tuple[F64, NDArray[np.bool_]]:
        """Batch DGM in the robot's assembly (see ``dgm_one``) with θ in ``theta_range``.

        Seeds: ``seeds`` (if given), then the workspace centre with θ at its centre and at both
        ends of the range, then the nearest assembled sample. θ is wrapped around the workspace
        centre. Never raises: non-finite or impossible joints are simply not assembled.
        """
        n = qb.shape[0]
        X = np.full((n, 4), np.nan)
        ok = np.zeros(n, dtype=bool)
        finite = np.all(np.isfinite(qb), axis=1)
        c = self._theta_centre
        lo, hi = theta_range

        def attempt(idx: NDArray[np.intp], start: F64) -> None:
            if idx.size == 0:
                return
            start = np.array(start, dtype=float, copy=True)
            start[:, 3] = self._wrap(start[:, 3])
            Xs, good = self._newton_batch(qb[idx], start)
            Xs[:, 3] = self._wrap(Xs[:, 3])
            good &= (Xs[:, 3] >= lo - 1e-9) & (Xs[:, 3] <= hi + 1e-9)
            X[idx[good]] = Xs[good]
            ok[idx[good]] = True

        if seeds is not None:
            idx = np.flatnonzero(finite)
            attempt(idx, seeds[idx])
        for theta in (c, lo, hi):
            idx = np.flatnonzero(finite & ~ok)
            attempt(idx, np.broadcast_to(np.r_[self.home_pose[:3], theta], (idx.size, 4)))
        idx = np.flatnonzero(finite & ~ok)
        if idx.size and np.any(ok):
            good_idx = np.flatnonzero(ok)
            nearest = good_idx[np.clip(np.searchsorted(good_idx, idx), 0, good_idx.size - 1)]
            attempt(idx, X[nearest])
        return X, ok

    def _dgm_batch(self, qb: F64, seed: ArrayLike | None) -> F64:
        n = qb.shape[0]
        seeds = None
        if seed is not None:
            s, _ = _as_batch(seed, "seed")
            _check_finite(s, "seed")  # a corrupt seed is a caller's bug, as in ``dgm_one``
            if s.shape[0] not in (1, n):
                raise KinematicsError(f"seed: shape {s.shape} for {n} joint vectors")
            seeds = np.broadcast_to(s, (n, 4)).copy()
        lo, hi = self.joint_range
        out = np.any((qb < lo) | (qb > hi), axis=1)
        if np.any(out):
            k = int(np.flatnonzero(out)[0])
            raise KinematicsError(
                f"DGM: sample {k}, joints {qb[k].tolist()} rad: outside the joints' mechanical "
                f"range (joint limits ± {self.joint_margin} rad)"
            )
        X, good = self._assembled_batch(qb, seeds, self.theta_range)
        if not np.all(good):
            k = int(np.flatnonzero(~good)[0])
            lo, hi = self.theta_range
            raise KinematicsError(
                f"DGM: no pose in the robot's assembly (elbow-out, plate angle in [{lo:.3f}, "
                f"{hi:.3f}] rad) for {int((~good).sum())} of {n} samples (first: sample {k}, "
                f"joints {qb[k].tolist()} rad)"
            )
        return X

    def assemble(self, q: ArrayLike) -> tuple[F64, NDArray[np.bool_]]:
        """Robust DGM for checking joint vectors: poses (n, 4) and a mask of the assembled ones.

        A sample is assembled when the closure (2.31) has a solution in the robot's assembly
        (``dgm_one``) whose plate angle lies in the workspace's θ range itself (no margin: goals
        stay inside the workspace). Never raises for non-finite or impossible joints: they are
        simply not assembled.
        """
        qb, _ = _as_batch(q, "joints")
        ws = self.config.workspace
        return self._assembled_batch(qb, None, (ws.theta_min, ws.theta_max))

    def closure_residual(self, X: ArrayLike, q: ArrayLike) -> F64:
        """max_i |‖A_i − B_i‖ − l| [m] per sample: how far (X, q) is from closing the chains."""
        A = self.arm_points(q)
        B = self.plate_points(X)
        return np.max(np.abs(np.linalg.norm(A - B, axis=-1) - self.l), axis=-1)

    def mass_offsets(self, theta: ArrayLike) -> tuple[F64, F64, F64]:
        """Half-plate centres relative to D, r_k = κ_k h n(θ) (k = A, B: m'_1, m'_2), and their
        first and second θ-derivatives (3.21)–(3.23); each (n, 2, 3) [m, m/rad, m/rad²]."""
        th = np.atleast_1d(np.asarray(theta, dtype=float))
        kh = np.asarray(self.config.geometry.half_plate_shift)[None, :, None] * self.h
        s, c, z = np.sin(th), np.cos(th), np.zeros_like(th)
        n0 = np.stack([-s, c, z], axis=-1)[:, None, :]  # n(θ)
        n1 = np.stack([-c, -s, z], axis=-1)[:, None, :]  # n'(θ)
        return kh * n0, kh * n1, -kh * n0  # n'' = −n

    def singularity_margins(self, X: ArrayLike, q: ArrayLike) -> SingularityMargins:
        """Serial, parallel and internal margins (``model.singularity``, (2.24)–(2.29))."""
        from par4_driver.model.singularity import singularity_margins

        return singularity_margins(self, X, q)


def _solve4(
    rows: tuple[tuple[float, float, float, float, float], ...],
) -> tuple[float, ...] | None:
    """Solve J_x δ = r for one pose; rows are (J_x[i, 0..3], r_i). None if singular.

    Eliminates z with the row of largest |d_z| (forearms hang down, so that column is never
    small in the workspace), then solves the 3×3 rest by Cramer's rule. Straight-line float code:
    ~3× faster than a generic loop or ``numpy.linalg.solve`` at this size.
    """
    c0, c1, c2, c3 = abs(rows[0][2]), abs(rows[1][2]), abs(rows[2][2]), abs(rows[3][2])
    p = (0 if c0 >= c1 else 1) if max(c0, c1) >= max(c2, c3) else (2 if c2 >= c3 else 3)
    pa, pb, pc, pd, pr = rows[p]
    if abs(pc) < 1e-14:
        return None
    red = []
    for i in range(4):
        if i != p:
            a, b, c, d, r = rows[i]
            f = c / pc
            red.append((a - f * pa, b - f * pb, d - f * pd, r - f * pr))
    (a1, b1, d1, r1), (a2, b2, d2, r2), (a3, b3, d3, r3) = red
    m1 = b2 * d3 - d2 * b3
    m2 = a2 * d3 - d2 * a3
    m3 = a2 * b3 - b2 * a3
    det = a1 * m1 - b1 * m2 + d1 * m3
    if abs(det) < 1e-18:
        return None
    x = (r1 * m1 - b1 * (r2 * d3 - d2 * r3) + d1 * (r2 * b3 - b2 * r3)) / det
    y = (a1 * (r2 * d3 - d2 * r3) - r1 * m2 + d1 * (a2 * r3 - r2 * a3)) / det
    t = (a1 * (b2 * r3 - r2 * b3) - b1 * (a2 * r3 - r2 * a3) + r1 * m3) / det
    z = (pr - pa * x - pb * y - pd * t) / pc
    return (x, y, z, t)
