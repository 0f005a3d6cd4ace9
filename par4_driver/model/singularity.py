"""Singularity analysis of the Par4: serial (J_q), parallel (J_x) and internal (J_int).

Margins are dimensionless in [0, 1]: 0 at the singularity, 1 far from it, so a diagnostic can
compare them against one threshold whatever the robot's size.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from par4_driver.model.kinematics import Kinematics, _as_batch

__all__ = ["SingularityMargins", "internal_jacobian", "internal_minors", "singularity_margins"]

F64 = NDArray[np.float64]
MINOR_TRIPLES = tuple(combinations(range(4), 3))  # (u, v, w) of (2.28), 0-based


@dataclass(frozen=True, slots=True)
class SingularityMargins:
    """Normalised distances to the three kinds of singularity, each shape (n,) (or scalar).

    Attributes:
        serial: min_i |J_q[i, i]| / (L l) = min_i |sin| of the arm–forearm angle seen from the
            motor axis; 0 when an arm and its forearm align (J_q singular, loss of mobility).
        parallel: σ_min / σ_max of J_x with rows scaled by 1/l and the θ column by 1/h; 0 when
            J_x is singular (uncontrolled plate motion).
        internal: max over (u, v, w) of |D_uvw| (2.29) for unit f_i × l_i; 0 when J_int has
            rank < 3 (the forearm parallelograms can move internally, (2.27)).
        condition: condition number of the scaled J = J_x⁻¹ J_q (velocity amplification).
    """

    serial: F64
    parallel: F64
    internal: F64
    condition: F64

    @property
    def overall(self) -> F64:
        """The smallest of the three margins."""
        return np.minimum(np.minimum(self.serial, self.parallel), self.internal)


def internal_jacobian(kin: Kinematics, X: ArrayLike, q: ArrayLike) -> F64:
    """J_int (2.24): rows (f_i × l_i)ᵀ, normalised to unit f_i and l_i; shape (n, 4, 3) or (4, 3).

    f_i = s v_i joins the two ball joints of forearm i (along the motor axis), l_i = A_i − B_i.
    """
    Xb, single = _as_batch(X, "pose")
    qb, _ = _as_batch(q, "joints")
    lvec = kin.arm_points(qb).reshape(-1, 4, 3) - kin.plate_points(Xb).reshape(-1, 4, 3)
    lunit = lvec / np.linalg.norm(lvec, axis=-1, keepdims=True)
    f = kin.config.geometry.motor_axes  # unit v_i
    J = np.cross(np.broadcast_to(f, lunit.shape), lunit)
    return J[0] if single else J


def internal_minors(kin: Kinematics, X: ArrayLike, q: ArrayLike) -> F64:
    """D_uvw (2.29) for (u, v, w) in ``MINOR_TRIPLES``; shape (n, 4) or (4,)."""
    J = internal_jacobian(kin, X, q)
    Jb = J[None] if J.ndim == 2 else J
    D = np.stack(
        [
            np.einsum("nc,nc->n", np.cross(Jb[:, u], Jb[:, v]), Jb[:, w])
            for u, v, w in MINOR_TRIPLES
        ],
        axis=-1,
    )
    return D[0] if J.ndim == 2 else D


def singularity_margins(kin: Kinematics, X: ArrayLike, q: ArrayLike) -> SingularityMargins:
    """Compute the serial, parallel and internal margins at poses X with joints q (same shape)."""
    Xb, single = _as_batch(X, "pose")
    qb, _ = _as_batch(q, "joints")
    Jx, Jq = kin.jacobians(Xb, qb)
    serial = np.min(np.abs(np.diagonal(Jq, axis1=1, axis2=2)), axis=1) / (kin.L * kin.l)
    scale = np.array([1.0, 1.0, 1.0, 1.0 / kin.h])
    Jxs = Jx / kin.l * scale
    sv = np.linalg.svd(Jxs, compute_uv=False)
    parallel = sv[:, -1] / sv[:, 0]
    internal = np.max(np.abs(internal_minors(kin, Xb, qb).reshape(-1, 4)), axis=1)
    with np.errstate(divide="ignore"):
        Js = np.linalg.solve(Jxs, Jq / (kin.L * kin.l))
        svj = np.linalg.svd(Js, compute_uv=False)
        condition = svj[:, 0] / svj[:, -1]
    out = SingularityMargins(serial, parallel, internal, condition)
    if single:
        first = [float(a[0]) for a in (serial, parallel, internal, condition)]
        return SingularityMargins(*first)  # type: ignore[arg-type]  # scalars for one pose
    return out
