"""Simplified inverse dynamic model of the Par4 (§3.2, (3.11)–(3.30); symmetric plate (3.53)).

Per chain, the actuated inertia i_act, gravity of arm and forearm, dry and viscous friction act on
q directly (3.11). The travelling plate is two point masses, m'_1 at the centre of half-plate A and
m'_2 at half-plate B, each at p_k = D + κ_k h n(θ) (original plate: κ = 0, 1; symmetric: ∓1/2),
plus the payload at the tool point D. Their forces map to the joints through the Jacobian:

    τ = i_act q̈ − cos(q) g(L_G m4 + L m5) + f_s sign(q̇) + f_v q̇
        + Jᵀ Σ_k T_kᵀ m_k (p̈_k − g⃗) + Jᵀ [m_p (D̈ − g⃗); ρ² i_p θ̈]          (3.30)

with T_k = ∂p_k/∂X (3.21)–(3.22), p̈_k from (3.23), g⃗ = (0, 0, −g). The thesis writes
M(ẍ + g) with g = (0, 0, −g, 0); the force a body needs is M(ẍ − g⃗) (ROBOT_MODEL.md errata), which
the static test and the power balance confirm. For the symmetric plate the thesis lumps the masses
at D ((3.49), (3.52)); keeping the two points is exact for the same point-mass model and reduces
to (3.53) when θ̇ = θ̈ = 0. The tool turns by ρθ, so the payload's yaw inertia appears as ρ² i_p on
θ.

Everything is vectorised over samples: arrays (n, 4) in, (n, 4) out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from par4_driver.errors import KinematicsError
from par4_driver.model.config import Payload, RobotConfig
from par4_driver.model.kinematics import Kinematics, _as_batch, _check_finite

__all__ = ["Dynamics", "PayloadRows", "SampleDynamics"]


@dataclass(frozen=True)
class PayloadRows:
    """A payload per sample: mass [kg] and yaw inertia [kg·m²], each (n,) (a motion whose
    pieces carry different payloads, resolved in one ``Dynamics.torques`` call)."""

    mass: NDArray[np.float64]
    inertia: NDArray[np.float64]


F64 = NDArray[np.float64]


class SampleDynamics:
    """What every dynamic model derives the same way from its own ``torques`` and its
    kinematic model ``kin``: the batch rule, torques of a joint-space motion, holding torques.
    Shared by ``Dynamics`` and ``model.lumped.LumpedDynamics``."""

    kin: Any  # the model's kinematics (``model.robot.RobotModel``)

    def torques(
        self,
        X: ArrayLike,
        Xd: ArrayLike,
        Xdd: ArrayLike,
        q: ArrayLike,
        qd: ArrayLike,
        qdd: ArrayLike,
        payload: Payload | PayloadRows | None = None,
        jacobians: tuple[F64, F64] | None = None,
    ) -> F64:
        """Motor torques [N·m] for a motion given on both sides (each model's own)."""
        raise NotImplementedError

    @staticmethod
    def _batch(*arrays: ArrayLike) -> tuple[list[F64], bool]:
        out = []
        single = False
        for k, a in enumerate(arrays):
            b, single_k = _as_batch(a, f"argument {k}")
            if not math.isfinite(float(b.sum())):  # one sum: the exact check only when needed
                _check_finite(b, f"argument {k}")  # NaN or inf would come out as torques
            out.append(b)
            single = single or single_k
        n = {a.shape[0] for a in out}
        if len(n) != 1:
            raise KinematicsError(f"all arrays need the same number of samples, got {sorted(n)}")
        return out, single

    def torques_from_joint_motion(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        qdd: ArrayLike,
        *,
        seed: ArrayLike | None = None,
        payload: Payload | None = None,
    ) -> F64:
        """Motor torques for a joint-space motion: DGM (batch), then Ẋ = J q̇, Ẍ = J q̈ + J̇ q̇."""
        (q, qd, qdd), single = self._batch(q, qd, qdd)
        X = self.kin.pose_from_joints(q, seed=seed)
        Xd, Xdd = self.kin.pose_acceleration(X, q, qd, qdd)
        tau = self.torques(X, Xd, Xdd, q, qd, qdd, payload=payload)
        return tau[0] if single else tau

    def gravity_torques(self, X: ArrayLike, q: ArrayLike, payload: Payload | None = None) -> F64:
        """Torques [N·m] that hold the robot at rest at (X, q) (no friction: q̇ = 0)."""
        (Xb, qb), single = self._batch(X, q)
        zero = np.zeros_like(Xb)
        tau = self.torques(Xb, zero, zero, qb, zero, zero, payload=payload)  # sign(0) = 0
        return tau[0] if single else tau


class Dynamics(SampleDynamics):
    """Inverse dynamics, regressor and energy of one Par4 (output side, per chain).

    Args:
        config: the robot (geometry, dynamic parameters, payload).
        kinematics: reuse an existing ``Kinematics`` of the same config.
    """

    kin: Kinematics

    def __init__(self, config: RobotConfig, kinematics: Kinematics | None = None) -> None:
        self.config = config
        self.kin = kinematics or Kinematics(config)
        self.params = config.dynamics
        self.kappa = np.array(config.geometry.half_plate_shift)  # (κ_A, κ_B)
        self.h = config.geometry.plate_h
        self.rho2 = config.amplifier.rho**2

    # ---- building blocks -----------------------------------------------------------------------

    def _weighted_forces(
        self,
        X: F64,
        Xd: F64,
        Xdd: F64,
        m_a: float,
        m_b: float,
        m_d: float | F64,
        sin_cos: tuple[F64, F64] | None = None,
    ) -> F64:
        """Σ_k m_k T_kᵀ (p̈_k − g⃗) over the half-plates A, B and the payload D, (n, 4) [N, N·m].

        p̈_k = Ẍ + κ_k h (n'(θ) θ̈ + n''(θ) θ̇²) for the half-plates (3.23), D̈ = Ẍ for the
        payload; the θ row of T_kᵀ is κ_k h n'(θ)·p̈_k, which reduces to
        κ_k h (n'·Ẍ + κ_k h θ̈) because |n'| = 1 and n'·n'' = 0. ``sin_cos``: sin θ and cos θ
        (n,) when the caller has them (X is then not read).
        """
        g, h = self.params.g, self.h
        ka, kb = self.kappa
        m = m_a + m_b + m_d
        m1 = (m_a * ka + m_b * kb) * h  # first moment of the half-plate shifts
        m2 = (m_a * ka * ka + m_b * kb * kb) * h * h  # second moment
        s, c = (np.sin(X[:, 3]), np.cos(X[:, 3])) if sin_cos is None else sin_cos
        th_d, th_dd = Xd[:, 3], Xdd[:, 3]
        th_d2 = th_d * th_d
        f = np.empty_like(Xdd)
        # n' = (−cos θ, −sin θ, 0), n'' = (sin θ, −cos θ, 0)
        f[:, 0] = m * Xdd[:, 0] + m1 * (-c * th_dd + s * th_d2)
        f[:, 1] = m * Xdd[:, 1] + m1 * (-s * th_dd - c * th_d2)
        f[:, 2] = m * (Xdd[:, 2] + g)
        f[:, 3] = m1 * (-c * Xdd[:, 0] - s * Xdd[:, 1]) + m2 * th_dd
        return f

    def _point_forces(self, X: F64, Xd: F64, Xdd: F64) -> tuple[F64, F64, F64]:
        """Generalised forces on X per unit mass of half-plates A and B, and of the payload.

        Returns f_A, f_B, f_D, each (n, 4): T_kᵀ (p̈_k − g⃗) for k = A, B, and (D̈ − g⃗, 0).
        """
        return (
            self._weighted_forces(X, Xd, Xdd, 1.0, 0.0, 0.0),
            self._weighted_forces(X, Xd, Xdd, 0.0, 1.0, 0.0),
            self._weighted_forces(X, Xd, Xdd, 0.0, 0.0, 1.0),
        )

    def _jt(self, X: F64, q: F64, forces: F64, jacobians: tuple[F64, F64] | None = None) -> F64:
        """Jᵀ f = J_q J_x⁻ᵀ f for stacked forces (n, 4, m) → torques (n, 4, m).

        ``jacobians`` = (J_x (n, 4, 4), diag J_q (n, 4)) when the caller already has them.
        """
        if jacobians is None:
            Jx, Jq = self.kin.jacobians(X, q)
            jq = np.diagonal(Jq, axis1=1, axis2=2)
        else:
            Jx, jq = jacobians
        y = np.linalg.solve(np.swapaxes(Jx, 1, 2), forces)
        return jq[..., None] * y

    # ---- public API ----------------------------------------------------------------------------

    def regressor(
        self,
        X: ArrayLike,
        Xd: ArrayLike,
        Xdd: ArrayLike,
        q: ArrayLike,
        qd: ArrayLike,
        qdd: ArrayLike,
    ) -> F64:
        """W of (3.32): τ = W χ (no payload), χ = (i_act, m'_1, m'_2, g(L_G m4 + L m5), f_s, f_v).

        Args:
            X, Xd, Xdd: pose (x, y, z, θ) [m, rad], its velocity and acceleration, (n, 4).
            q, qd, qdd: joint angles [rad], speeds [rad/s], accelerations [rad/s²], (n, 4).

        Returns:
            W, shape (n, 4, 6) (or (4, 6) for single samples).
        """
        (X, Xd, Xdd, q, qd, qdd), single = self._batch(X, Xd, Xdd, q, qd, qdd)
        fA, fB, _ = self._point_forces(X, Xd, Xdd)
        tA_tB = self._jt(X, q, np.stack([fA, fB], axis=-1))
        W = np.stack([qdd, tA_tB[..., 0], tA_tB[..., 1], -np.cos(q), np.sign(qd), qd], axis=-1)
        return W[0] if single else W

    def torques(
        self,
        X: ArrayLike,
        Xd: ArrayLike,
        Xdd: ArrayLike,
        q: ArrayLike,
        qd: ArrayLike,
        qdd: ArrayLike,
        payload: Payload | PayloadRows | None = None,
        jacobians: tuple[F64, F64] | None = None,
    ) -> F64:
        """Motor torques τ [N·m] at the arms (3.30)/(3.53) for a motion given on both sides.

        Args: as ``regressor``; payload defaults to the configured one (``PayloadRows``: one
            per sample); ``jacobians`` as returned by ``Kinematics.joint_motion`` (saves
            recomputing them).

        Returns:
            τ, shape (n, 4) (or (4,)).
        """
        (X, Xd, Xdd, q, qd, qdd), single = self._batch(X, Xd, Xdd, q, qd, qdd)
        p = self.params
        pay = self.config.payload if payload is None else payload
        f_plate = self._weighted_forces(X, Xd, Xdd, p.m1, p.m2, pay.mass)
        f_plate[:, 3] += self.rho2 * pay.inertia * Xdd[:, 3]
        tau = self._jt(X, q, f_plate[..., None], jacobians)[..., 0]
        tau += p.i_act * qdd - np.cos(q) * p.gravity_moment + p.f_s * np.sign(qd) + p.f_v * qd
        return tau[0] if single else tau

    def resolve(
        self,
        X: ArrayLike,
        Xd: ArrayLike,
        Xdd: ArrayLike,
        *,
        payload: Payload | PayloadRows | None = None,
        check_limits: bool = False,
    ) -> tuple[F64, F64, F64, F64]:
        """Joints q [rad], q̇ [rad/s], q̈ [rad/s²] and motor torques τ [N·m] of a Cartesian
        motion X, Ẋ, Ẍ (n, 4) in one pass: ``Kinematics.joints_from_pose``,
        ``Kinematics.joint_motion`` and ``torques`` (with their Jacobians), up to rounding.

        Saves what ``Kinematics.motion_columns`` saves, plus sin/cos θ for the plate forces,
        cos q for the arms' gravity and the argument checks of ``torques``. Raises as
        ``joints_from_pose``.
        """
        Xb, _ = _as_batch(X, "pose")
        Xdb, _ = _as_batch(Xd, "pose velocity")
        Xddb, _ = _as_batch(Xdd, "pose acceleration")
        m = self.kin.motion_columns(Xb, Xdb, Xddb, check_limits=check_limits)
        p = self.params
        pay = self.config.payload if payload is None else payload
        f = self._weighted_forces(
            Xb, Xdb, Xddb, p.m1, p.m2, pay.mass, sin_cos=(m.sin_theta, m.cos_theta)
        )
        f[:, 3] += self.rho2 * pay.inertia * Xddb[:, 3]
        # J_xᵀ y = f; J_x[k, i, r] = jx_columns[r][i, k], so stacking the columns gives
        # J_xᵀ[k, r, i] after one transpose (np.linalg.solve copies each matrix anyway)
        y = np.linalg.solve(np.stack(m.jx_columns).transpose(2, 0, 1), f[..., None])[..., 0]
        tau = m.jq * y.T  # (4, n): J_q J_x⁻ᵀ f, as ``_jt``
        tau += p.i_act * m.qdd - m.cos_q * p.gravity_moment + p.f_s * np.sign(m.qd) + p.f_v * m.qd
        return m.q.T.copy(), m.qd.T.copy(), m.qdd.T.copy(), tau.T.copy()

    def torques_at_poses(
        self,
        X: F64,
        q: F64,
        Xd: F64,
        Xdd: F64,
        qd: F64,
        qdd: F64,
        *,
        payload: Payload | None = None,
        jacobians: tuple[F64, F64],
    ) -> F64:
        """``torques`` for m motions through the same n poses, in one solve with J_x.

        Args:
            X, q: the poses [m, rad] and joints [rad], (n, 4).
            Xd, Xdd, qd, qdd: per motion, (m, n, 4) [m/s, rad/s; m/s², rad/s²; rad/s; rad/s²].
            payload: as ``torques`` (one for every motion).
            jacobians: (J_x (n, 4, 4), diag J_q (n, 4)) at the poses.

        Returns:
            τ [N·m], (m, n, 4): ``torques`` of each motion (the same operations, with one
            J_xᵀ factorisation for the m right-hand sides instead of m·n factorisations;
            the time-optimal law's constraint rows need m = 3).
        """
        k, n = Xd.shape[0], X.shape[0]
        p = self.params
        pay = self.config.payload if payload is None else payload
        s, c = np.sin(X[:, 3]), np.cos(X[:, 3])
        f = self._weighted_forces(
            X,
            Xd.reshape(k * n, 4),
            Xdd.reshape(k * n, 4),
            p.m1,
            p.m2,
            pay.mass,
            sin_cos=(np.tile(s, k), np.tile(c, k)),
        )
        f[:, 3] += self.rho2 * pay.inertia * Xdd[..., 3].reshape(k * n)
        Jx, jq = jacobians
        y = np.linalg.solve(np.swapaxes(Jx, 1, 2), f.reshape(k, n, 4).transpose(1, 2, 0))
        tau: F64 = (jq[..., None] * y).transpose(2, 0, 1)  # (m, n, 4)
        tau += p.i_act * qdd - np.cos(q) * p.gravity_moment + p.f_s * np.sign(qd) + p.f_v * qd
        return tau

    def payload_torques(
        self, X: ArrayLike, Xd: ArrayLike, Xdd: ArrayLike, q: ArrayLike, payload: Payload
    ) -> F64:
        """The payload's share of the torques [N·m], (n, 4): Jᵀ [m_p (D̈ − g⃗); ρ² i_p θ̈]."""
        (X, Xd, Xdd, q), single = self._batch(X, Xd, Xdd, q)
        f = self._weighted_forces(X, Xd, Xdd, 0.0, 0.0, payload.mass)
        f[:, 3] += self.rho2 * payload.inertia * Xdd[:, 3]
        tau = self._jt(X, q, f[..., None])[..., 0]
        return tau[0] if single else tau

    def joint_space_model(
        self, X: ArrayLike, q: ArrayLike, qd: ArrayLike, payload: Payload | None = None
    ) -> tuple[F64, F64]:
        """Mass matrix A (4, 4) and bias b (4,) with τ = A q̈ + b at one state (forward dynamics).

        Same model as ``torques`` (which is linear in q̈), written for one sample and the
        simulator's hot path: with M_X the generalised mass of the plate points and payload on
        X, A = i_act I + Jᵀ M_X J and b = Jᵀ f₀ − cos(q) g(L_G m4 + L m5) + friction, where f₀
        holds gravity and the velocity-product terms at q̈ = 0 (Ẍ₀ = J̇ q̇). Forward dynamics is
        q̈ = A⁻¹ (τ − b). M_X = [[m I₃, μ₁ n'], [μ₁ n'ᵀ, μ₂ + ρ² i_p]] with the half-plate
        moments μ₁ = Σ m_k κ_k h, μ₂ = Σ m_k κ_k² h² (|n'| = 1), as in ``_weighted_forces``.
        """
        kin = self.kin
        X = np.asarray(X, dtype=float)
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        pay = self.config.payload if payload is None else payload
        p = self.params
        d, dA, dn, ddn, ddA = (a[0] for a in kin._chain_vectors(X[None], q[None]))
        kh = (kin.k * kin.h)[:, None]
        Jx = np.column_stack([d, kh[:, 0] * (d @ dn)])
        jq = np.einsum("ic,ic->i", d, dA)
        Jx_inv = np.linalg.inv(Jx)
        J = Jx_inv * jq  # J_x⁻¹ diag(J_q)
        Xd = J @ qd
        th_d = float(Xd[3])
        # Ẍ₀ = J_x⁻¹ c: the second-order closure term at q̈ = 0 (see Kinematics._accel_term)
        dd = dA * qd[:, None] - Xd[:3] - kh * dn * th_d
        second = ddA * (qd * qd)[:, None] - kh * ddn * (th_d * th_d)
        c = np.einsum("ic,ic->i", dd, dd) + np.einsum("ic,ic->i", d, second)
        Xdd0 = Jx_inv @ c
        ka, kb = self.kappa
        m = p.m1 + p.m2 + pay.mass
        mu1 = (p.m1 * ka + p.m2 * kb) * self.h
        mu2 = (p.m1 * ka * ka + p.m2 * kb * kb) * self.h**2
        i_t = self.rho2 * pay.inertia
        cn, sn = -float(dn[0]), -float(dn[1])  # n' = (−cos θ, −sin θ, 0)
        M = np.array(
            [
                [m, 0.0, 0.0, -mu1 * cn],
                [0.0, m, 0.0, -mu1 * sn],
                [0.0, 0.0, m, 0.0],
                [-mu1 * cn, -mu1 * sn, 0.0, mu2 + i_t],
            ]
        )
        ax, ay, az, th_dd = Xdd0.tolist()
        f0 = np.array(
            [
                m * ax + mu1 * (-cn * th_dd + sn * th_d * th_d),
                m * ay + mu1 * (-sn * th_dd - cn * th_d * th_d),
                m * (az + p.g),
                mu1 * (-cn * ax - sn * ay) + (mu2 + i_t) * th_dd,
            ]
        )
        A = J.T @ M @ J
        A[np.diag_indices(4)] += p.i_act
        b = J.T @ f0 - np.cos(q) * p.gravity_moment + p.f_s * np.sign(qd) + p.f_v * qd
        return A, b

    def energy(
        self,
        X: ArrayLike,
        Xd: ArrayLike,
        q: ArrayLike,
        qd: ArrayLike,
        payload: Payload | None = None,
    ) -> F64:
        """Kinetic + potential energy [J] of the point-mass model, shape (n,) (for power balance).

        Arms: ½ i_act q̇² and −g(L_G m4 + L m5) sin q (zero at q = 0); plate points
        ½ m |ṗ|² + m g z;
        payload ½ m_p |Ḋ|² + m_p g z + ½ ρ² i_p θ̇².
        """
        (X, Xd, q, qd), _ = self._batch(X, Xd, q, qd)
        p = self.params
        pay = self.config.payload if payload is None else payload
        s, c = np.sin(X[:, 3]), np.cos(X[:, 3])
        E = np.sum(0.5 * p.i_act * qd**2 - p.gravity_moment * np.sin(q), axis=1)
        for kappa, m in zip(self.kappa, (p.m1, p.m2), strict=True):
            v = Xd[:, :3].copy()
            v[:, 0] += kappa * self.h * (-c) * Xd[:, 3]
            v[:, 1] += kappa * self.h * (-s) * Xd[:, 3]
            E += 0.5 * m * np.sum(v**2, axis=1) + m * p.g * X[:, 2]
        E += 0.5 * pay.mass * np.sum(Xd[:, :3] ** 2, axis=1) + pay.mass * p.g * X[:, 2]
        E += 0.5 * self.rho2 * pay.inertia * Xd[:, 3] ** 2
        return np.asarray(E, dtype=float)
