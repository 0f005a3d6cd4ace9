"""Héli4 kinematics (thesis §2.3): IGM, closed-form DGM through a quartic, velocity and
acceleration models, singularities (2.58), screw reversibility (2.51), workspace.

Architecture (§2.3.1, Fig. 2.11; §3.5, Fig. 3.11). The motors, arms and spatial-parallelogram
forearms are the Par4's (P_i, A_i, u_i, v_i of §2.2.4.1, ``config.geometry``). The travelling plate
is two half-plates joined by a screw of pitch p on the vertical axis through D:

- half-plate A carries the screw in a pivot (C_1, Fig. 2.12): the screw cannot slide in it, and the
  tool is fixed to the screw's lower end, a height H below C_1;
- half-plate B carries the nut (C_2): a vertical translation of B relative to A turns the screw.

Each half-plate hangs from two *opposite* forearms (chains 1, 3 on B and 2, 4 on A, as (2.59) and
the J_x of (3.58) put them), so it only translates (see "internal singularity" below), and the
screw turns relative to both: its angle is the tool's rotation, with no amplifier (Table 2.1).

Operational coordinates X = (x, y, z, θ) [m, m, m, rad], base frame (ROBOT_MODEL.md: origin at the
centre of the motor plane, z up): (x, y, z) is D, the centre of the end effector on the screw axis;
θ is the rotation of the screw, i.e. of the tool, about +z (right-hand rule), θ = 0 at the nominal
gap. ``tool_yaw(θ) = θ`` (``yaw_gain = 1``; ``config.amplifier`` is not used). The screw's angle is
not periodic here: one turn moves B by one pitch, so θ is never wrapped and 2π is another pose.

Plate points, (2.59) generalised to the project's motor placement and to both plates of the thesis:

    B_i(X) = D + ρ_i w_i + (H_i + κ_i λ θ) e_z
    λ = σ p / (2π)  [m/rad],  σ = −1 for a right-hand thread, +1 for a left-hand one

with w_i the arm direction of chain i (u_i, radial: (2.59) puts B_1, B_3 at x ± d and B_2, B_4 at
y ± d, which is radial for motors on the axes), ρ_i = ``radius_b`` (chains on B) or ``radius_a``
(on A), H_i = H (A) or H + h_0 (B), κ_i = 1 on B and 0 on A for the original plate (2.59); for the
symmetric plate of §3.5 (two screws of opposite hands on one axis, the tool at one end) A moves
the other way, κ_i = −1 on A. A right-hand thread turning the tool by +θ draws the nut down the
screw, hence σ = −1: the half-plates' gap is h_0 + (κ_B − κ_A) λ θ. The closure is (2.61):
‖A_i B_i‖² = l², with A_i(q_i) = P_i + L (cos q_i w_i − sin q_i e_z) (2.60) = (2.36).

Models:

- IGM (2.62)–(2.63): I_i sin q_i + J_i cos q_i + K_i = 0 with d = P_i − B_i, I = −2L d_z,
  J = 2L d·w_i, K = ‖d‖² + L² − l² (the Par4's (2.40) with its signs corrected), elbow-out root.
- Velocity (1.7), (3.67)–(3.68): J_x Ẋ = J_q q̇; row i of J_x is (d_i, κ_i λ d_i·e_z), d = A − B;
  J_q = diag(d_i·∂A_i/∂q_i). The acceleration term has no θ̇² part (B is linear in θ).
- DGM (2.64)–(2.78), closed form through a quartic (see ``Heli4Kinematics.dgm_one``): the two
  chains of a half-plate put its centre c_k = B_i − ρ_i w_i on a circle (the intersection of two
  spheres of radius l about A_i − ρ_i w_i: the thesis's differences (2.65)); the half-plates share
  x, y, which couples the circles by two linear equations; eliminating leaves two conics and their
  resultant, a quartic in w = v_A + v_B, the sum of the half-plates' heights on their circles
  below the circles' centres. The working assembly is the smallest real root (both half-plates at
  the bottom of their circles). The root is found by Newton on the quartic from the decoupled
  estimate, with the companion-matrix eigenvalues (all four roots) as fallback; never Ferrari.
- Internal singularity (2.52)–(2.58): J_int (4×4) has rows (r_i, 0) on half-plate A and
  (r_i with its z entry in the 4th column) on B, r_i = f_i × l_i (f_i = v_i the forearm's
  ball-joint spacing, l_i the forearm); det J_int ≠ 0 is (2.58):
  ((r_j × r_m) × (r_j' × r_m'))·e_z ≠ 0. With opposite chains on each half-plate, f_j ∥ f_m, so
  r_j × r_m ∥ v_j (horizontal) and (2.58) is |r_j × r_m| |r_j' × r_m'| (v_j × v_j')·e_z: it holds
  over the whole workspace as long as the two pairs of motor axes are not parallel, which is the
  thesis's claim for motors 90° apart. (Pairing adjacent chains instead gives singular surfaces
  inside the workspace: tested.)
- Screw reversibility (2.46)–(2.51): helix angle tan α = p/(2π r_m), friction angle
  tan γ = f/cos β (β the thread's flank angle); the screw turns under an axial load (the plate can
  rotate at all) only if α > γ, i.e. p/(2π r_m) > f/cos β (2.51):
  ``Heli4Geometry.check_reversible``.

Thesis ambiguities and errata, and what this module does:

- p: (2.46)/(2.51) use the pitch per turn (the demonstrator's 50 mm, §2.3.4); (2.52), (2.59),
  (2.64)–(2.78), (3.60) write pθ, which needs the lead per radian p/(2π) (50 mm/rad would be
  31 cm of screw per turn). Here ``pitch`` is per turn and λ = σ p/(2π).
- (3.58), (3.62), (3.68) write (1/p) A_iB_i·e_z in the θ column of J_x; differentiating (2.59)
  gives λ A_iB_i·e_z (as (3.60)'s T_2 implies). This module uses λ.
- Chain numbering: (2.52)–(2.58) and (2.65) put chains {1, 2} and {3, 4} on the two bodies; (2.59),
  the definition of d_i (C_1 ↔ B_{1,3}) and (3.58) put {1, 3} and {2, 4}. With the motors numbered
  around the base (ROBOT_MODEL.md), only opposite pairs give a mechanism without internal
  singularity; this module follows (2.59): B = {1, 3} (``chains_b``), A = {2, 4}.
- (2.59) gives B_{1,3} the offset d_2 and the height of C_2, while the text defines d_1 between C_1
  and B_{1,3}: the indices are swapped in one of them. Here the offsets are named by half-plate.
- (2.55)–(2.58) write d_i × l_i where the Par4's (2.14)/(2.24) have f_i × l_i (the difference of
  the two bars of parallelogram i); d_i (C_i → B_i) cannot appear in those rows. Here: f_i.
- (2.65) divides by a_1 − a_2, the height difference of the arm tips of one half-plate, which is 0
  on the vertical plane through the base axis that makes the two chains symmetric (e.g. the home
  pose). And the quartic (2.70) is in x, yet the four assembly modes differ mainly in height: at a
  symmetric pose all four share x and y (a quadruple root, tested), so its roots carry only
  ~ε^(1/4) of precision there. The thesis finds "two real and two imaginary roots"; near such
  a cluster there are four real modes (tested), which a root finder may well report as a complex
  pair. This module's variables (heights on the circles) keep the working root simple and
  isolated.
- "The lowest z" does not pick the assembly mode: the mode with half-plate B turned up (θ ~ ±150
  rad) has the same z as the working mode at a symmetric pose and a lower one elsewhere (tested).
  The working mode is the smallest w = v_A + v_B (both half-plates low).
- (2.71)–(2.76) use v_0 and v_1 without defining them, and (2.69) renames (2.66)'s coefficients.
- The thesis gives no H, h_0, d_i, r_m, f, β or thread hand: the defaults of ``Heli4Geometry`` are
  chosen values (commented there), with p = 50 mm and a 10 mm screw from §2.3.4.

Every array function accepts one sample, shape ``(4,)``, or a batch, shape ``(n, 4)``, and returns
the same leading shape, with the errors of ``Kinematics``.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from par4_driver.errors import ConfigError, KinematicsError
from par4_driver.model.config import PlateVariant, RobotConfig, Workspace, _magnitude
from par4_driver.model.kinematics import (
    _F64,
    JOINT_MARGIN,
    THETA_MARGIN,
    ClosureMotion,
    DgmResult,
    IgmReport,
    _as_batch,
    _check_finite,
    _four,
)
from par4_driver.model.singularity import SingularityMargins
from par4_driver.model.workspace import WorkspaceMap, nominal_workspace_samples

__all__ = [
    "Heli4Geometry",
    "Heli4Kinematics",
    "ThreadHand",
    "heli4_workspace",
    "heli4_workspace_map",
]

F64 = NDArray[np.float64]

# Newton on the quartic (w [m] is a sum of two heights, ~ 1 m). Convergence is quadratic at the
# (simple) working root: after step s_k the error left is ~ C s_k² with C ≈ |s_k| / s_{k−1}²,
# so stop when that prediction is below QUARTIC_PREDICTED_TOL, or when a step is below
# QUARTIC_STEP_TOL. The closure is checked on the result anyway.
QUARTIC_STEP_TOL = 1e-9
QUARTIC_PREDICTED_TOL = 1e-16
QUARTIC_STEP_TOL2 = QUARTIC_STEP_TOL**2
QUARTIC_PREDICTED_TOL2 = QUARTIC_PREDICTED_TOL**2
QUARTIC_MAX_ITERATIONS = 20
# Companion-matrix roots whose imaginary part is below this (relative) are taken as real.
REAL_ROOT_TOL = 1e-6
# Singularity margins the default workspace must keep (``heli4_workspace``).
INTERNAL_MARGIN_MIN = 0.05
PARALLEL_MARGIN_MIN = 0.02

# DGM outcome codes (``Heli4Kinematics._solve``), 0 = a pose in the robot's assembly.
_OK, _FAR_A, _FAR_B, _NO_ROOT, _CLOSURE, _ELBOW, _THETA, _NONFINITE, _RANGE = range(9)


class ThreadHand(str, Enum):
    """Hand of the screw thread (of half-plate B's nut; the symmetric plate's A is the other)."""

    RIGHT = "right"
    LEFT = "left"


def _number(key: str, value: float, rule: str, ok: bool) -> None:
    if not (math.isfinite(value) and ok):
        raise ConfigError(f"heli4.{key} = {value!r}: must be {rule}")


@dataclass(frozen=True, slots=True)
class Heli4Geometry:
    """The Héli4's plate and screw (§2.3); motors, arms and forearms come from ``RobotConfig``.

    Attributes:
        pitch: p [m per turn] (2.46), the demonstrator's 50 mm (§2.3.4).
        thread: hand of B's thread; sets the sign σ of the lead λ = σ p/(2π) (right: σ = −1).
            The thesis does not say; right-hand is the common thread.
        plate: ``original`` (§2.3: A in a pivot, B on the nut) or ``symmetric`` (§3.5, Fig. 3.11:
            two screws of opposite hands, both half-plates move, the gap changes by 2λθ).
        radius_a: ρ_A [m], distance of half-plate A's forearm midpoints B_i from the screw axis
            ((2.59)'s d_1). Not given by the thesis: 50 mm, the Par4 plate's a.
        radius_b: ρ_B [m], same for half-plate B ((2.59)'s d_2). Chosen: 50 mm.
        height: H [m], height of A's joint centres above D at θ = 0 ((2.59)). Chosen: 30 mm (a
            tool flange under the lower half-plate).
        gap: h_0 [m], height of B above A at θ = 0 ((2.59)). Chosen: 45 mm, so that a tool turn of
            ±π (±25 mm of nut travel with p = 50 mm) leaves 20 mm between the half-plates.
        chains_b: the two (opposite) chains on half-plate B, 1-based: (1, 3) as (2.59), or (2, 4).
        screw_mean_radius: r_m [m], mean radius of the thread (2.46). Chosen: 4.5 mm for the
            demonstrator's 10 mm screw.
        friction: f [-], nut/screw friction coefficient (2.48). Chosen: 0.25, dry POM on hardened
            steel (§2.3.4: POM nut), a pessimistic value.
        thread_angle: β [rad], flank half-angle of the trapezoidal thread (2.48). Chosen: 15°, the
            ISO trapezoidal (Tr) profile.
    """

    pitch: float = 0.050
    thread: ThreadHand = ThreadHand.RIGHT
    plate: PlateVariant = PlateVariant.ORIGINAL
    radius_a: float = 0.05
    radius_b: float = 0.05
    height: float = 0.03
    gap: float = 0.045
    chains_b: tuple[int, int] = (1, 3)
    screw_mean_radius: float = 0.0045
    friction: float = 0.25
    thread_angle: float = math.radians(15.0)

    def __post_init__(self) -> None:
        _number("pitch", self.pitch, "a finite number > 0 [m per turn]", self.pitch > 0)
        _number("radius_a", self.radius_a, "a finite number > 0 [m]", self.radius_a > 0)
        _number("radius_b", self.radius_b, "a finite number > 0 [m]", self.radius_b > 0)
        _number("height", self.height, "a finite number [m]", True)
        _number("gap", self.gap, "a finite number > 0 [m] (B above A)", self.gap > 0)
        _number(
            "screw_mean_radius",
            self.screw_mean_radius,
            "a finite number > 0 [m]",
            self.screw_mean_radius > 0,
        )
        _number("friction", self.friction, "a finite number >= 0", self.friction >= 0)
        _number(
            "thread_angle",
            self.thread_angle,
            "in [0, pi/2) [rad]",
            0.0 <= self.thread_angle < 0.5 * math.pi,
        )
        for key, cls in (("thread", ThreadHand), ("plate", PlateVariant)):
            value = getattr(self, key)
            try:
                object.__setattr__(self, key, cls(value))
            except ValueError as err:
                allowed = ", ".join(repr(c.value) for c in cls)
                raise ConfigError(f"heli4.{key} = {value!r}: must be one of {allowed}") from err
        chains = tuple(self.chains_b)
        if chains not in ((1, 3), (3, 1), (2, 4), (4, 2)):
            raise ConfigError(
                f"heli4.chains_b = {self.chains_b!r}: must be (1, 3) or (2, 4): each half-plate "
                "hangs from two opposite chains (adjacent ones give internal singularities "
                "(2.58) inside the workspace)"
            )
        object.__setattr__(self, "chains_b", (min(chains), max(chains)))

    @property
    def lead(self) -> float:
        """λ = σ p/(2π) [m/rad]: height of B's nut per radian of tool rotation (2.59)."""
        sign = -1.0 if self.thread is ThreadHand.RIGHT else 1.0
        return sign * self.pitch / (2.0 * math.pi)

    @property
    def kappa(self) -> tuple[float, float]:
        """(κ_A, κ_B): half-plate k sits at D + (H_k + κ_k λ θ) e_z."""
        return (0.0, 1.0) if self.plate is PlateVariant.ORIGINAL else (-1.0, 1.0)

    def plate_gap(self, theta: ArrayLike) -> F64:
        """Height of half-plate B above A [m] at tool angle θ [rad]: h_0 + (κ_B − κ_A) λ θ."""
        ka, kb = self.kappa
        return self.gap + (kb - ka) * self.lead * np.asarray(theta, dtype=float)

    @property
    def helix_angle(self) -> float:
        """α [rad] of (2.46): tan α = p/(2π r_m)."""
        return math.atan(self.pitch / (2.0 * math.pi * self.screw_mean_radius))

    @property
    def friction_angle(self) -> float:
        """γ [rad] of (2.48): tan γ = f/cos β."""
        return math.atan(self.friction / math.cos(self.thread_angle))

    @property
    def reversible(self) -> bool:
        """(2.51): p/(2π r_m) > f/cos β, the screw turns under an axial load."""
        return self.helix_angle > self.friction_angle

    @property
    def reverse_efficiency(self) -> float:
        """tan(α − γ)/tan α [-]: share of the axial work turned into screw rotation (≤ 0 when
        irreversible)."""
        a = self.helix_angle
        return math.tan(a - self.friction_angle) / math.tan(a)

    def check_reversible(self) -> None:
        """Raise ``ConfigError`` unless the screw is reversible (2.51).

        An irreversible screw locks the half-plates together: the tool cannot turn and the four
        motors fight each other.
        """
        if self.reversible:
            return
        tan_a = self.pitch / (2.0 * math.pi * self.screw_mean_radius)
        tan_g = self.friction / math.cos(self.thread_angle)
        raise ConfigError(
            f"heli4 screw not reversible (2.51): pitch = {self.pitch} m and screw_mean_radius = "
            f"{self.screw_mean_radius} m give tan α = p/(2π r_m) = {tan_a:.4f} "
            f"(helix angle {math.degrees(self.helix_angle):.2f} deg), but friction = "
            f"{self.friction} and thread_angle = {math.degrees(self.thread_angle):.2f} deg give "
            f"tan γ = f/cos β = {tan_g:.4f} (friction angle "
            f"{math.degrees(self.friction_angle):.2f} deg): need tan α > tan γ (a longer pitch, "
            "a thinner screw or less friction)"
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, check_reversible: bool = True) -> Heli4Geometry:
        """Build from a config section (``heli4:`` of a robot YAML), ``thread_angle_deg`` in deg.

        Args:
            data: keys among the attributes' names (``thread_angle_deg`` for ``thread_angle``).
            check_reversible: also require a reversible screw (2.51).

        Raises:
            ConfigError: unknown key (the message lists the allowed ones), wrong type, a value
                that breaks a rule, or an irreversible screw.
        """
        numbers = (
            "pitch",
            "radius_a",
            "radius_b",
            "height",
            "gap",
            "screw_mean_radius",
            "friction",
            "thread_angle_deg",
        )
        allowed = (*numbers, "thread", "plate", "chains_b")
        if not isinstance(data, Mapping):
            raise ConfigError(f"heli4 = {data!r}: must be a mapping")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key not in allowed:
                raise ConfigError(
                    f"unknown key 'heli4.{key}' (allowed here: {', '.join(sorted(allowed))})"
                )
            if key in numbers:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ConfigError(f"heli4.{key} = {value!r}: must be a number")
                _magnitude(f"heli4.{key}", value)
                if key == "thread_angle_deg":
                    kwargs["thread_angle"] = math.radians(float(value))
                else:
                    kwargs[key] = float(value)
            elif key == "chains_b":
                if (
                    not isinstance(value, (list, tuple))
                    or len(value) != 2
                    or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                ):
                    raise ConfigError(f"heli4.chains_b = {value!r}: must be two chain numbers")
                kwargs[key] = (int(value[0]), int(value[1]))
            else:
                if not isinstance(value, str):
                    raise ConfigError(f"heli4.{key} = {value!r}: must be a string")
                kwargs[key] = value
        geometry = cls(**kwargs)
        if check_reversible:
            geometry.check_reversible()
        return geometry


def _quartic_terms(
    g0: Any, g1: Any, g2: Any, h0: Any, h1: Any, h2: Any, ra: Any, rb: Any
) -> tuple[Any, ...]:
    """Coefficients of the quartic R(w) and of P1, P2; floats or arrays alike (arithmetic only).

    With v_B = w − v_A, the circles u_A² + v_A² = r_A², u_B² + v_B² = r_B² (u linear in v, see
    ``_Circles``) are two conics quadratic in v_A, a1 v² + b1 v + c1 = 0 and
    a2 v² + b2 v + c2 = 0, with a_k constant, b_k linear and c_k quadratic in w. Their resultant
    is R = P1² − P2 P3, P1 = a1 c2 − a2 c1, P2 = a1 b2 − a2 b1, P3 = b1 c2 − b2 c1; at a common
    root v_A = −P1/P2 (the role of (2.77)).

    Returns:
        (r0, r1, r2, r3, r4, p10, p11, p12, p20, p21): R = Σ r_k w^k, P1 = Σ p1k w^k,
        P2 = p20 + p21 w.
    """
    ga, et = g1 - g2, h1 - h2
    a1, a2 = 1.0 + ga * ga, 1.0 + et * et
    c10, c11, c12 = g0 * g0 - ra, 2.0 * g0 * g2, g2 * g2
    b10, b11 = 2.0 * ga * g0, 2.0 * ga * g2
    c20, c21, c22 = h0 * h0 - rb, 2.0 * h0 * h2, h2 * h2 + 1.0
    b20, b21 = 2.0 * et * h0, 2.0 * (et * h2 - 1.0)
    p10, p11, p12 = a1 * c20 - a2 * c10, a1 * c21 - a2 * c11, a1 * c22 - a2 * c12
    p20, p21 = a1 * b20 - a2 * b10, a1 * b21 - a2 * b11
    p30 = b10 * c20 - b20 * c10
    p31 = b10 * c21 + b11 * c20 - b20 * c11 - b21 * c10
    p32 = b10 * c22 + b11 * c21 - b20 * c12 - b21 * c11
    p33 = b11 * c22 - b21 * c12
    return (
        p10 * p10 - p20 * p30,
        2.0 * p10 * p11 - p20 * p31 - p21 * p30,
        p11 * p11 + 2.0 * p10 * p12 - p20 * p32 - p21 * p31,
        2.0 * p11 * p12 - p20 * p33 - p21 * p32,
        p12 * p12 - p21 * p33,
        p10,
        p11,
        p12,
        p20,
        p21,
    )


@dataclass(frozen=True, slots=True)
class _Terms:
    """Per-sample DGM data, each an array (n,) (``Heli4Kinematics._terms``).

    Chains in the order (A's j, A's m, B's j, B's m): a = A_i − ρ_i w_i (``ax``, ``ay``, ``az``,
    (4, n) each) and cos, sin of their joints. Half-plate k's centre is
    c_k = m_k + u_k e_k + v_k b_k with u_k² + v_k² = r_k² (``ra``, ``rb``), e_k horizontal and
    b_k up in the circle's plane; u_A = g0 + g1 v_A + g2 v_B and u_B = h0 + h1 v_A + h2 v_B say
    that c_A and c_B share x, y. ``r`` and ``p`` are the coefficients of ``_quartic_terms``.
    """

    ax: F64
    ay: F64
    az: F64
    cq: F64
    sq: F64
    m: tuple[F64, ...]  # m_A x, y, z, m_B x, y, z
    eb: tuple[F64, ...]  # e_A x, y, b_A x, y, z, e_B x, y, b_B x, y, z
    ra: F64
    rb: F64
    gh: tuple[F64, ...]  # g0, g1, g2, h0, h1, h2
    r: tuple[F64, ...]  # r0..r4: R = Σ r_k w^k
    p: tuple[F64, ...]  # p10, p11, p12, p20, p21: P1 = Σ p1k w^k, P2 = p20 + p21 w

    def take(self, idx: NDArray[np.intp]) -> _Terms:
        """The samples ``idx``."""
        out: list[Any] = []
        for f in _TERM_FIELDS:
            v = getattr(self, f)
            out.append(tuple(a[idx] for a in v) if isinstance(v, tuple) else v[..., idx])
        return _Terms(*out)


_TERM_FIELDS = ("ax", "ay", "az", "cq", "sq", "m", "eb", "ra", "rb", "gh", "r", "p")


class Heli4Kinematics(ClosureMotion):
    """Geometric and velocity models of one Héli4 robot (vectorised over samples).

    A drop-in alternative to ``Kinematics`` (same methods, shapes, batch rules and errors); X's θ
    is the tool angle (``yaw_gain = 1``), see the module docstring for the conventions.

    Args:
        config: the robot: motors, arms, forearms (``config.geometry``; its Par4 plate fields are
            not used), joint limits and workspace (θ range = tool angles, see
            ``heli4_workspace``).
        geometry: the plate and screw (default: the demonstrator, ``Heli4Geometry()``).
        dgm_tolerance: closure residual accepted by the DGM [m] (|‖A_i B_i‖ − l|, every chain).
        theta_margin: how far [rad] beyond the workspace's θ range a measured tool angle is still
            accepted by the DGM (following error); beyond, the screw is taken as out of travel.
        joint_margin: how far [rad] beyond the joint limits a measured joint is still accepted by
            the DGM (a joint outside is an error, never taken modulo 2π).

    Raises:
        KinematicsError: a margin out of range.
        ConfigError: a θ range that would close the half-plates' gap.
    """

    # Elbow-out working mode: the root t = (K + J)/(√Δ − I) of (2.41), i.e. J_q[i, i] < 0.
    BRANCH = 1.0

    def __init__(
        self,
        config: RobotConfig,
        geometry: Heli4Geometry | None = None,
        *,
        dgm_tolerance: float = 1e-12,
        theta_margin: float = THETA_MARGIN,
        joint_margin: float = JOINT_MARGIN,
    ) -> None:
        self.config = config
        self.geometry = geometry if geometry is not None else Heli4Geometry()
        geo = self.geometry
        g = config.geometry
        self.L = g.arm_length
        self.l = g.forearm_length
        self.P = g.motor_positions
        self.w = g.arm_directions
        self.lead = geo.lead
        jb = tuple(c - 1 for c in geo.chains_b)
        ja = tuple(i for i in range(4) if i not in jb)
        # (j, m) chain indices (0-based) of half-plates A and B.
        self.pairs: tuple[tuple[int, int], tuple[int, int]] = ((ja[0], ja[1]), (jb[0], jb[1]))
        self.half = np.array([1 if i in jb else 0 for i in range(4)])  # 0 = A, 1 = B
        rho = np.where(self.half == 1, geo.radius_b, geo.radius_a)
        self.e = rho[:, None] * self.w  # B_i − c_k, (4, 3), horizontal
        self.H_half = np.array([geo.height, geo.height + geo.gap])  # c_k − D at θ = 0 [m]
        self.kappa_half = np.array(geo.kappa)
        self.hz = self.H_half[self.half]  # (4,)
        self.kl = self.kappa_half[self.half] * self.lead  # ∂B_i,z/∂θ [m/rad], (4,)
        self._pe = self.P[:, :2] - self.e[:, :2]  # horizontal P_i − e_i, (4, 2)
        self._lw = self.L * self.w[:, :2]  # (4, 2)
        self.yaw_gain = 1.0
        self.q_min = config.joint_limits.position_min
        self.q_max = config.joint_limits.position_max
        self.dgm_tolerance = dgm_tolerance
        ws = config.workspace
        if not (math.isfinite(theta_margin) and theta_margin >= 0.0):
            raise KinematicsError(f"theta_margin = {theta_margin} rad: need a finite margin >= 0")
        self.theta_range = (ws.theta_min - theta_margin, ws.theta_max + theta_margin)
        gaps = geo.plate_gap(np.array(self.theta_range))
        if np.min(gaps) <= 0.0:
            raise ConfigError(
                f"heli4.gap = {geo.gap} m with pitch = {geo.pitch} m: the half-plates meet within "
                f"the tool angles [{self.theta_range[0]:.3f}, {self.theta_range[1]:.3f}] rad "
                f"(workspace θ ± theta_margin): gap {np.min(gaps):.4f} m; widen the gap"
            )
        if not 0.0 <= joint_margin < math.pi:
            raise KinematicsError(f"joint_margin = {joint_margin} rad: need 0 <= margin < pi")
        self.joint_margin = joint_margin
        self.joint_range = (
            np.broadcast_to(np.asarray(self.q_min, dtype=float) - joint_margin, (4,)).copy(),
            np.broadcast_to(np.asarray(self.q_max, dtype=float) + joint_margin, (4,)).copy(),
        )
        self._joint_lo, self._joint_hi = self.joint_range[0].tolist(), self.joint_range[1].tolist()
        self.home_pose = np.array([0.0, 0.0, 0.5 * (ws.z_min + ws.z_max), 0.0])
        ka, kb = geo.kappa
        self._theta_den = (kb - ka) * self.lead  # ∂(c_Bz − c_Az)/∂θ [m/rad]
        self._ka_lead = ka * self.lead
        self._f_H = float(geo.height)
        self._f_gap = float(geo.gap)
        # Plain-float constants for the one-sample DGM, chains in the order (A j, A m, B j, B m).
        self._order = (*self.pairs[0], *self.pairs[1])
        self._reorder = operator.itemgetter(*self._order)
        order = list(self._order)  # (4, 1) columns for the batch checks
        self._o_hz, self._o_kl = self.hz[order][:, None], self.kl[order][:, None]
        self._o_wx, self._o_wy = self.w[order, 0:1], self.w[order, 1:2]
        per_chain = [v for i in self._order for v in (*self._pe[i], *self._lw[i], *self.w[i, :2])]
        self._inv2l = 0.5 / self.l
        self._fc = tuple(
            float(v)
            for v in (
                *per_chain,
                self.L,
                self.l**2,
                self.H_half[0],
                self.kappa_half[0] * self.lead,
                self.H_half[1],
                self.kappa_half[1] * self.lead,
                geo.gap,
                self._theta_den,
                geo.height,
                self._ka_lead,
                *self.theta_range,
                dgm_tolerance * 2.0 * self.l,
                *(v for i in self._order for v in (self._joint_lo[i], self._joint_hi[i])),
            )
        )
        # ``_solve`` for one sample in plain floats (see ``_make_dgm_fast``)
        self._dgm_fast = _make_dgm_fast(self._fc, self._reorder)

    # ---- points --------------------------------------------------------------------------------

    def plate_points(self, X: ArrayLike) -> F64:
        """Forearm midpoints B_i (2.59), shape (n, 4, 3) or (4, 3) [m], base frame."""
        Xb, single = _as_batch(X, "pose")
        B = np.empty((Xb.shape[0], 4, 3))
        B[..., 0] = Xb[:, 0:1] + self.e[:, 0]
        B[..., 1] = Xb[:, 1:2] + self.e[:, 1]
        B[..., 2] = Xb[:, 2:3] + self.hz + self.kl * Xb[:, 3:4]
        return B[0] if single else B

    def half_plate_centres(self, X: ArrayLike) -> F64:
        """Centres c_A, c_B of the half-plates (joint centres C_1, C_2 on the screw axis),
        shape (n, 2, 3) or (2, 3) [m], base frame."""
        Xb, single = _as_batch(X, "pose")
        C = np.repeat(Xb[:, None, :3], 2, axis=1)
        C[..., 2] += self.H_half + self.kappa_half * self.lead * Xb[:, 3:4]
        return C[0] if single else C

    def arm_points(self, q: ArrayLike) -> F64:
        """Arm tips (elbows) A_i (2.60), shape (n, 4, 3) or (4, 3) [m], base frame."""
        qb, single = _as_batch(q, "joints")
        A = np.empty((qb.shape[0], 4, 3))
        cq = np.cos(qb)
        A[..., 0] = self.P[:, 0] + self.L * cq * self.w[:, 0]
        A[..., 1] = self.P[:, 1] + self.L * cq * self.w[:, 1]
        A[..., 2] = -self.L * np.sin(qb)
        return A[0] if single else A

    def tool_yaw(self, theta: ArrayLike) -> F64:
        """Tool yaw [rad] about +z for the screw angle θ [rad]: θ itself (no amplifier)."""
        return self.yaw_gain * np.asarray(theta, dtype=float)

    def plate_angle(self, tool_yaw: ArrayLike) -> F64:
        """θ [rad] for a tool yaw [rad] (inverse of ``tool_yaw``; the screw angle is unwrapped)."""
        return np.asarray(tool_yaw, dtype=float) / self.yaw_gain

    def mass_offsets(self, theta: ArrayLike) -> tuple[F64, F64, F64]:
        """Half-plate centres relative to D (the lumped masses m'_1 on A, m'_2 on B, §3.5 (3.56)–
        (3.60)) and their first and second θ-derivatives; each (n, 2, 3) [m, m/rad, m/rad²]."""
        th = np.atleast_1d(np.asarray(theta, dtype=float))
        r = np.zeros((th.shape[0], 2, 3))
        r[..., 2] = self.H_half + self.kappa_half * self.lead * th[:, None]
        dr = np.zeros_like(r)
        dr[..., 2] = self.kappa_half * self.lead
        return r, dr, np.zeros_like(r)

    # ---- IGM -----------------------------------------------------------------------------------

    def igm_report(self, X: ArrayLike) -> IgmReport:
        """Solve the IGM (2.62)–(2.63) for every sample and chain; never raises on reach.

        Args:
            X: poses (x, y, z, θ) [m, rad], shape (4,) or (n, 4), base frame.

        Returns:
            IgmReport with arrays of shape (n, 4) (n = 1 for a single pose).
        """
        Xb, _ = _as_batch(X, "pose")
        _check_finite(Xb, "pose")
        # d = P_i − B_i; I = −2L d_z, J = 2L d·w_i, K = ‖d‖² + L² − l² (2.40, signs corrected).
        bz = Xb[:, 2:3] + self.hz + self.kl * Xb[:, 3:4]
        dx = self._pe[:, 0] - Xb[:, 0:1]
        dy = self._pe[:, 1] - Xb[:, 1:2]
        I = (2.0 * self.L) * bz
        J = (2.0 * self.L) * (dx * self.w[:, 0] + dy * self.w[:, 1])
        K = dx * dx + dy * dy + bz * bz + (self.L**2 - self.l**2)
        rho2 = I * I + J * J
        disc = rho2 - K * K
        with np.errstate(divide="ignore", invalid="ignore"):
            # Elbow-out root of (2.41) written t = (K + J)/(√Δ − I): no cancellation, and the
            # denominator is > 0 whenever B_i is below the motor plane (I < 0).
            q = 2.0 * np.arctan((K + J) / (np.sqrt(disc) - I))
            norm_disc = disc / rho2
        # beyond the screw's travel (``theta_range``, where the DGM accepts a pose) the nut
        # would run into a half-plate: no chain closes there, whatever (2.62) says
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
                f"θ = {X[3]:.4f} rad is beyond the screw's travel [{lo:.3f}, {hi:.3f}] rad "
                "(workspace θ ± theta_margin: the nut would run into a half-plate)"
            )
        return (
            f"chain {chain + 1} cannot close (forearm l = {self.l} m, arm L = {self.L} m: the "
            "point is out of the arm's reach)"
        )

    # ---- velocity model ------------------------------------------------------------------------

    def _chain_vectors(self, Xb: F64, qb: F64) -> tuple[F64, F64, F64]:
        """d = A − B, ∂A/∂q and ∂²A/∂q², each (n, 4, 3), for poses and joints (n, 4)."""
        sq, cq = np.sin(qb), np.cos(qb)
        Lc, Ls = self.L * cq, self.L * sq
        wx, wy = self.w[:, 0], self.w[:, 1]
        d = np.empty((Xb.shape[0], 4, 3))
        d[..., 0] = self._pe[:, 0] + Lc * wx - Xb[:, 0:1]
        d[..., 1] = self._pe[:, 1] + Lc * wy - Xb[:, 1:2]
        d[..., 2] = -Ls - Xb[:, 2:3] - self.hz - self.kl * Xb[:, 3:4]
        dA = np.empty_like(d)
        dA[..., 0] = -Ls * wx
        dA[..., 1] = -Ls * wy
        dA[..., 2] = -Lc
        ddA = np.empty_like(d)
        ddA[..., 0] = -Lc * wx
        ddA[..., 1] = -Lc * wy
        ddA[..., 2] = Ls
        return d, dA, ddA

    def _jx(self, d: F64) -> F64:
        """J_x (n, 4, 4) from d (n, 4, 3): rows (d_i, κ_i λ d_i·e_z) (3.68, with λ for 1/p)."""
        Jx = np.empty((d.shape[0], 4, 4))
        Jx[..., :3] = d
        Jx[..., 3] = self.kl * d[..., 2]
        return Jx

    def _pair(self, X: ArrayLike, q: ArrayLike) -> tuple[F64, F64, bool]:
        Xb, single = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        if qb.shape != Xb.shape:
            raise KinematicsError(f"pose shape {Xb.shape} and joints shape {qb.shape} differ")
        _check_finite(Xb, "pose")
        _check_finite(qb, "joints")
        return Xb, qb, single

    def jacobians(self, X: ArrayLike, q: ArrayLike) -> tuple[F64, F64]:
        """J_x and J_q of J_x Ẋ = J_q q̇ (1.7), (3.67)–(3.68).

        Args:
            X: poses, shape (4,) or (n, 4); q: matching joints, same shape.

        Returns:
            (J_x, J_q), each (4, 4) or (n, 4, 4); rows are chains; J_q is diagonal.
        """
        Xb, qb, single = self._pair(X, q)
        d, dA, _ = self._chain_vectors(Xb, qb)
        Jx = self._jx(d)
        Jq = np.zeros_like(Jx)
        idx = np.arange(4)
        Jq[:, idx, idx] = np.einsum("nic,nic->ni", d, dA)
        return (Jx[0], Jq[0]) if single else (Jx, Jq)

    def pose_velocity(self, X: ArrayLike, q: ArrayLike, qd: ArrayLike) -> F64:
        """Ẋ = J q̇ (2.45) [m/s, rad/s] from joint speeds q̇ [rad/s]; shape like X."""
        Xb, qb, _ = self._pair(X, q)
        qdb, single = _as_batch(qd, "joint velocity")
        d, dA, _ = self._chain_vectors(Xb, qb)
        rhs = np.einsum("nic,nic->ni", d, dA) * qdb
        out = np.linalg.solve(self._jx(d), rhs[..., None])[..., 0]
        return out[0] if single else out

    def joint_velocity(self, X: ArrayLike, q: ArrayLike, Xd: ArrayLike) -> F64:
        """q̇ = J_q⁻¹ J_x Ẋ [rad/s] from the pose velocity Ẋ [m/s, rad/s]; shape like X."""
        Xb, qb, _ = self._pair(X, q)
        Xdb, single = _as_batch(Xd, "pose velocity")
        d, dA, _ = self._chain_vectors(Xb, qb)
        out: F64 = np.einsum("nij,nj->ni", self._jx(d), Xdb) / np.einsum("nic,nic->ni", d, dA)
        return out[0] if single else out

    def _accel_term(
        self, Xb: F64, qb: F64, Xdb: F64, qdb: F64 | None
    ) -> tuple[F64, F64, F64, F64]:
        """J_x, diag J_q, c of the second-order closure J_q q̈ − J_x Ẍ + c = 0, and q̇.

        Differentiating d_i·ḋ_i = 0 gives c_i = ‖ḋ_i‖² + d_i·A_i'' q̇_i², with
        ḋ_i = A_i' q̇_i − (ẋ, ẏ, ż + κ_i λ θ̇): B_i is linear in X, so no θ̇² term.
        With ``qdb`` None, q̇ = J_q⁻¹ J_x Ẋ is computed from the same chain vectors.
        """
        d, dA, ddA = self._chain_vectors(Xb, qb)
        Jx = self._jx(d)
        jq = np.einsum("nic,nic->ni", d, dA)
        if qdb is None:
            qdb = np.einsum("nij,nj->ni", Jx, Xdb) / jq
        Bd = np.repeat(Xdb[:, None, :3], 4, axis=1)
        Bd[..., 2] += self.kl * Xdb[:, 3:4]
        dd = dA * qdb[..., None] - Bd
        c = np.einsum("nic,nic->ni", dd, dd) + np.einsum("nic,nic->ni", d, ddA) * qdb**2
        return Jx, jq, c, qdb

    # ---- singularities -------------------------------------------------------------------------

    def internal_jacobian(self, X: ArrayLike, q: ArrayLike) -> F64:
        """J_int of (2.56) with unit rows r_i = v_i × l̂_i; shape (n, 4, 4) or (4, 4).

        Columns (ω_x, ω_y, ω_z of A, ω_z of B): a chain of half-plate A has (r_x, r_y, r_z, 0),
        one of B (r_x, r_y, 0, r_z) ((2.55), f_i for the printed d_i).
        """
        Xb, qb, single = self._pair(X, q)
        lvec = self.arm_points(qb) - self.plate_points(Xb)
        lunit = lvec / np.linalg.norm(lvec, axis=-1, keepdims=True)
        r = np.cross(np.broadcast_to(self.config.geometry.motor_axes, lunit.shape), lunit)
        J = np.zeros((Xb.shape[0], 4, 4))
        J[..., :2] = r[..., :2]
        J[:, self.half == 0, 2] = r[:, self.half == 0, 2]
        J[:, self.half == 1, 3] = r[:, self.half == 1, 2]
        return J[0] if single else J

    def internal_margin(self, X: ArrayLike, q: ArrayLike) -> F64:
        """|det J_int| (2.58) in [0, 1] (unit rows, Hadamard); 0 = internal singularity: the
        half-plates can tilt with the motors locked. Shape (n,) or scalar."""
        return cast(F64, np.abs(np.linalg.det(self.internal_jacobian(X, q))))

    def parallel_margin(self, X: ArrayLike, q: ArrayLike) -> F64:
        """|det Ĵ_x| / Π_i ‖row_i(Ĵ_x)‖ in [0, 1], Ĵ_x = J_x with the θ column divided by |λ|
        (screw travel [m] instead of tool angle); 0 = parallel singularity. (n,) or scalar."""
        Jx, _ = self.jacobians(X, q)
        Js = Jx * np.array([1.0, 1.0, 1.0, 1.0 / abs(self.lead)])
        det = np.abs(np.linalg.det(Js))
        return cast(F64, det / np.prod(np.linalg.norm(Js, axis=-1), axis=-1))

    def singularity_margins(self, X: ArrayLike, q: ArrayLike) -> SingularityMargins:
        """The margins of ``singularity.singularity_margins`` for the Héli4.

        serial: min_i |J_q[i, i]| / (L l); parallel: σ_min/σ_max of J_x / l with the θ column
        divided by |λ|; internal: ``internal_margin`` (2.58); condition: of the scaled J.
        """
        Xb, qb, single = self._pair(X, q)
        Jx, Jq = self.jacobians(Xb, qb)
        serial = np.min(np.abs(np.diagonal(Jq, axis1=1, axis2=2)), axis=1) / (self.L * self.l)
        Jxs = Jx / self.l * np.array([1.0, 1.0, 1.0, 1.0 / abs(self.lead)])
        sv = np.linalg.svd(Jxs, compute_uv=False)
        parallel = sv[:, -1] / sv[:, 0]
        internal = self.internal_margin(Xb, qb)
        with np.errstate(divide="ignore"):
            svj = np.linalg.svd(np.linalg.solve(Jxs, Jq / (self.L * self.l)), compute_uv=False)
            condition = svj[:, 0] / svj[:, -1]
        if single:
            first = [float(a[0]) for a in (serial, parallel, internal, condition)]
            return SingularityMargins(*first)  # type: ignore[arg-type]  # scalars for one pose
        return SingularityMargins(serial, parallel, internal, condition)

    # ---- DGM -----------------------------------------------------------------------------------

    def pose_from_joints(self, q: ArrayLike, seed: ArrayLike | None = None) -> F64:
        """DGM (2.64)–(2.78) in closed form: pose X (x, y, z, θ) [m, rad] for joints q [rad].

        No seed is needed: ``seed`` is checked (shape, finite) and otherwise unused. The result
        always satisfies the closure within ``dgm_tolerance`` and is the robot's assembly (see
        ``dgm_one``).

        Args:
            q: shape (4,) or (n, 4). seed: pose(s), shape (4,) or like q.

        Raises:
            KinematicsError: bad shape, non-finite input, or no solution in the robot's assembly
                (names the sample and why).
        """
        if seed is None and type(q) is np.ndarray and q.shape == (4,) and q.dtype is _F64:
            qs = q.tolist()
            fast = self._dgm_fast(qs)
            if type(fast) is tuple:
                return np.array(fast[:4])
            return self._one(qs, pose_only=True)  # type: ignore[return-value]
        qb, single = _as_batch(q, "joints")
        _check_finite(qb, "joints")
        if seed is not None:
            sb, one = _as_batch(seed, "seed")
            s = sb[0] if one else sb
            if s.shape not in ((4,), qb.shape) or (single and s.shape != (4,)):
                raise KinematicsError(f"seed: expected shape (4,) or {qb.shape}, got {s.shape}")
            _check_finite(s.reshape(-1, 4), "seed")
        if single:
            return self._one(qb[0].tolist(), pose_only=True)  # type: ignore[return-value]
        lo, hi = self.joint_range
        out = np.any((qb < lo) | (qb > hi), axis=1)
        if np.any(out):
            k = int(np.flatnonzero(out)[0])
            raise KinematicsError(
                f"DGM: sample {k}, joints {qb[k].tolist()} rad: outside the joints' mechanical "
                f"range (joint limits ± {self.joint_margin} rad)"
            )
        X, code, _, res = self._solve(qb, self.theta_range)
        bad = np.flatnonzero(code != _OK)
        if bad.size:
            k = int(bad[0])
            raise KinematicsError(
                f"DGM: {bad.size} of {qb.shape[0]} samples have no pose in the robot's assembly "
                f"(first: sample {k}: {self._why(int(code[k]), qb[k], X[k], float(res[k]))})"
            )
        return X

    def dgm_one(self, q: ArrayLike, seed: ArrayLike) -> DgmResult:
        """DGM for one sample (the tracking hot path); ``seed`` is checked and unused.

        Method (the thesis's (2.64)–(2.78), reformulated to stay well conditioned):

        1. The chains j, m of half-plate k put its centre c_k = B_i − ρ_i w_i on the circle of
           the spheres ‖c_k − a_i‖ = l, a_i = A_i − ρ_i w_i (i = j, m): centre (a_j + a_m)/2,
           axis a_j − a_m (the differences (2.65)), radius r_k² = l² − ‖a_j − a_m‖²/4.
           c_k = m_k + u_k e_k + v_k b_k with e_k horizontal, b_k up in the circle's plane.
        2. c_A and c_B share x, y: two linear equations give u_A, u_B in terms of v_A, v_B (a
           2×2 system with e_A ⊥ e_B nearly, always well conditioned for opposite chains).
        3. u_k² + v_k² = r_k² are then two conics ((2.66)); with w = v_A + v_B they are quadratic
           in v_A and their resultant is a quartic R(w) ((2.70)); v_A = −P1/P2 ((2.77)).
        4. The working assembly is the smallest real root (both half-plates low; the thesis's
           "lowest z" is ambiguous, see the module docstring), found from the decoupled estimate
           (u_A = g0, u_B = h0, one fixed-point pass) by one Halley step and Newton steps on R;
           if that fails (no estimate, no convergence, a half-plate up), the smallest real
           root among all four from the companion matrix's eigenvalues, polished by Newton.
        5. z and θ follow from the heights of c_A, c_B ((2.65), (2.78)).

        Accepted only in the robot's assembly: both half-plates below their circles' centres
        (v_A, v_B < 0), elbow-out (J_q[i, i] < 0, the IGM branch), θ inside ``theta_range``
        (the screw's travel), closure residual ≤ ``dgm_tolerance`` on all four chains, and the
        joints within the joint limits widened by ``joint_margin``.

        Returns:
            DgmResult: the pose, the Newton steps on the quartic, the closure residual [m].

        Raises:
            KinematicsError: wrong length, non-finite values, or no pose in the assembly (says
                why: which half-plate cannot close, which chain is elbow-in, θ out of travel).
        """
        _four(seed, "seed")
        return self._one(_four(q, "joints"))  # type: ignore[return-value]

    def dgm_cold(self, q: ArrayLike) -> DgmResult:
        """DGM for one sample, no seed (the closed form needs none); see ``dgm_one``."""
        return self._one(_four(q, "joints"))  # type: ignore[return-value]

    def _one(self, qs: list[float], pose_only: bool = False) -> DgmResult | F64:
        """``dgm_one`` for 4 joint values: range check, ``_dgm_fast``, ``_solve`` if needed;
        with ``pose_only`` just the pose (4,)."""
        fast = self._dgm_fast(qs)
        if fast == _RANGE:
            self._joint_error(qs)
        if type(fast) is tuple:
            x, y, z, t, it, F1, F2, F3, F4 = fast
            if pose_only:
                return np.array([x, y, z, t])
            res = max(abs(F1), abs(F2), abs(F3), abs(F4)) * self._inv2l
            return DgmResult(np.array([x, y, z, t]), int(it), res)
        qb = np.array([qs])
        X, code, it_b, res_b = self._solve(qb, self.theta_range)
        if code[0] != _OK:
            raise KinematicsError(
                f"DGM: joints {qs} rad: {self._why(int(code[0]), qb[0], X[0], float(res_b[0]))}"
            )
        if pose_only:
            return cast(F64, X[0])
        return DgmResult(X[0], int(it_b[0]), float(res_b[0]))

    def _joint_error(self, qs: list[float]) -> None:
        """Raise for joints that are non-finite or outside the joint limits ± ``joint_margin``:
        the closure sees q only modulo 2π, so a value a turn off (or corrupt) would otherwise
        give the pose of another angle."""
        for i, v in enumerate(qs):
            if not math.isfinite(v):
                raise KinematicsError(f"joints: non-finite value {v} at component {i}")
        lo, hi = self._joint_lo, self._joint_hi
        for i, v in enumerate(qs):
            if not lo[i] <= v <= hi[i]:
                raise KinematicsError(
                    f"DGM: joint_{i + 1} = {v:.6g} rad is outside its mechanical range "
                    f"[{lo[i]:.3f}, {hi[i]:.3f}] rad (joint limits ± {self.joint_margin} rad): "
                    "encoder fault, a wrapped or unreferenced encoder, or wrong offsets?"
                )

    def assemble(self, q: ArrayLike) -> tuple[F64, NDArray[np.bool_]]:
        """Robust DGM for checking joint vectors: poses (n, 4) and a mask of the assembled ones.

        A sample is assembled when it has a pose in the robot's assembly (``dgm_one``) whose θ
        lies in the workspace's θ range itself (no margin: goals stay inside the workspace).
        Never raises for non-finite or impossible joints: they are simply not assembled.
        """
        qb, _ = _as_batch(q, "joints")
        ws = self.config.workspace
        X, code, _, _ = self._solve(qb, (ws.theta_min, ws.theta_max))
        lo, hi = self.joint_range
        ok = (code == _OK) & np.all((qb >= lo) & (qb <= hi), axis=1)
        X[~ok] = np.nan
        return X, ok

    def closure_residual(self, X: ArrayLike, q: ArrayLike) -> F64:
        """max_i |‖A_i − B_i‖ − l| [m] per sample: how far (X, q) is from closing the chains."""
        A = self.arm_points(q)
        B = self.plate_points(X)
        return cast(F64, np.max(np.abs(np.linalg.norm(A - B, axis=-1) - self.l), axis=-1))

    def quartic(self, q: ArrayLike) -> F64:
        """Coefficients (ascending powers of w [m]) of the DGM's quartic R(w) (the role of
        (2.70)); shape (n, 5) or (5,). Its smallest real root is the working assembly."""
        qb, single = _as_batch(q, "joints")
        _check_finite(qb, "joints")
        coeffs = np.stack(self._terms(qb).r, axis=1)
        return coeffs[0] if single else coeffs

    def assembly_modes(self, q: ArrayLike) -> tuple[F64, NDArray[np.bool_]]:
        """All assembly modes: the poses of the quartic's four roots, in increasing w.

        Returns:
            (X, real): X (n, 4, 4) [m, rad] (NaN where the root is complex), real (n, 4). Mode 0
            is the working assembly when both its half-plates are low; the others turn the screw
            by tens of radians or put a half-plate above its arm tips.
        """
        qb, single = _as_batch(q, "joints")
        _check_finite(qb, "joints")
        T = self._terms(qb)
        roots = self._companion_roots(T.r)
        real = np.abs(roots.imag) <= REAL_ROOT_TOL * (1.0 + np.abs(roots.real))
        w = np.sort(np.where(real, roots.real, np.nan), axis=1)  # NaN last
        real = np.isfinite(w)
        X = np.full((qb.shape[0], 4, 4), np.nan)
        for k in range(4):
            X[:, k] = self._backsub(T, self._newton(T, w[:, k], 3)[0])[0]
        X[~real] = np.nan
        return (X[0], real[0]) if single else (X, real)

    # ---- DGM internals -------------------------------------------------------------------------

    def _terms(self, qb: F64) -> _Terms:
        """Steps 1–3 of ``dgm_one`` for joints (n, 4) (the batch twin of ``_dgm_fast``)."""
        L = self.L
        order = list(self._order)
        qT = np.ascontiguousarray(qb.T[order])
        cq, sq = np.cos(qT), np.sin(qT)
        pe, lw = self._pe[order], self._lw[order]
        ax = pe[:, 0:1] + lw[:, 0:1] * cq
        ay = pe[:, 1:2] + lw[:, 1:2] * cq
        az = -L * sq
        with np.errstate(divide="ignore", invalid="ignore"):
            dx, dy, dz = ax[0::2] - ax[1::2], ay[0::2] - ay[1::2], az[0::2] - az[1::2]  # (2, n)
            nh2 = dx * dx + dy * dy
            D2 = nh2 + dz * dz
            r2 = self.l**2 - 0.25 * D2
            nh = np.sqrt(nh2)
            Dn = np.sqrt(D2)
            ex, ey = dy / nh, -dx / nh
            f = -dz / (Dn * nh)
            bx, by, bz = f * dx, f * dy, nh / Dn
            mx, my, mz = (
                0.5 * (ax[0::2] + ax[1::2]),
                0.5 * (ay[0::2] + ay[1::2]),
                0.5 * (az[0::2] + az[1::2]),
            )
            dlx, dly = mx[1] - mx[0], my[1] - my[0]
            eax, eay, ebx, eby = ex[0], ey[0], ex[1], ey[1]
            bax, bay, bbx, bby = bx[0], by[0], bx[1], by[1]
            si = 1.0 / (eax * eby - eay * ebx)
            gh = (
                (dlx * eby - dly * ebx) * si,
                (bay * ebx - bax * eby) * si,
                (bbx * eby - bby * ebx) * si,
                (eay * dlx - eax * dly) * si,
                (eax * bay - eay * bax) * si,
                (eay * bbx - eax * bby) * si,
            )
            terms = _quartic_terms(*gh, r2[0], r2[1])
        return _Terms(
            ax=ax,
            ay=ay,
            az=az,
            cq=cq,
            sq=sq,
            m=(mx[0], my[0], mz[0], mx[1], my[1], mz[1]),
            eb=(eax, eay, bax, bay, bz[0], ebx, eby, bbx, bby, bz[1]),
            ra=r2[0],
            rb=r2[1],
            gh=gh,
            r=terms[:5],
            p=terms[5:],
        )

    @staticmethod
    def _guess(T: _Terms) -> F64:
        """Decoupled estimate of the working root (u_A = g0, u_B = h0), one fixed-point pass;
        NaN where the circles do not allow it."""
        g0, g1, g2, h0, h1, h2 = T.gh
        with np.errstate(invalid="ignore"):
            va = -np.sqrt(T.ra - g0 * g0)
            vb = -np.sqrt(T.rb - h0 * h0)
            ua = g0 + g1 * va + g2 * vb
            ub = h0 + h1 * va + h2 * vb
            return -np.sqrt(T.ra - ua * ua) - np.sqrt(T.rb - ub * ub)

    @staticmethod
    def _companion_roots(coeffs: tuple[F64, ...]) -> NDArray[np.complex128]:
        """All four roots (n, 4) of the quartics R = Σ r_k w^k (r0..r4, (n,) each), as the
        eigenvalues of their companion matrices (numerically stable, unlike Ferrari's formulas)."""
        r = np.stack(coeffs)
        n = r.shape[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            monic = (r[:4] / r[4]).T  # (n, 4): r0/r4 .. r3/r4
        M = np.zeros((n, 4, 4))
        M[:, 0, :] = -monic[:, ::-1]
        M[:, 1, 0] = M[:, 2, 1] = M[:, 3, 2] = 1.0
        ok = np.all(np.isfinite(M), axis=(1, 2))
        roots = np.full((n, 4), np.nan + 0j)
        if np.any(ok):
            roots[ok] = np.linalg.eigvals(M[ok])
        return roots

    @staticmethod
    def _newton(T: _Terms, w: F64, iterations: int) -> tuple[F64, int, NDArray[np.bool_]]:
        """Newton on R from w (n,) until every step is below QUARTIC_STEP_TOL (at most
        ``iterations``); returns w, the iterations run and the converged mask."""
        r0, r1, r2, r3, r4 = T.r
        r44, r33, r22 = 4.0 * r4, 3.0 * r3, 2.0 * r2
        w = np.array(w, dtype=float, copy=True)
        done = ~np.isfinite(w)
        it = 0
        prev2 = np.zeros(w.shape)
        conv = np.zeros(w.shape, dtype=bool)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for it in range(1, iterations + 1):  # noqa: B007 - the count is returned
                step = ((((r4 * w + r3) * w + r2) * w + r1) * w + r0) / (
                    ((r44 * w + r33) * w + r22) * w + r1
                )
                w -= step
                step2 = step * step
                conv |= (step2 <= QUARTIC_STEP_TOL2) | (
                    step2 * step2 <= QUARTIC_PREDICTED_TOL2 * prev2
                )
                if np.all(conv | done):
                    break
                prev2 = step2
        return w, it, conv

    def _backsub(self, T: _Terms, w: F64) -> tuple[F64, F64, F64]:
        """Step 5: poses (n, 4) from roots w (n,), and v_A, v_B (n,) each."""
        p10, p11, p12, p20, p21 = T.p
        g0, g1, g2, h0, h1, h2 = T.gh
        eax, eay, bax, bay, baz, ebx, eby, bbx, bby, bbz = T.eb
        mAx, mAy, mAz, mBx, mBy, mBz = T.m
        with np.errstate(divide="ignore", invalid="ignore"):
            va = -((p12 * w + p11) * w + p10) / (p21 * w + p20)
        vb = w - va
        ua = g0 + g1 * va + g2 * vb
        ub = h0 + h1 * va + h2 * vb
        X = np.empty((w.shape[0], 4))
        X[:, 0] = 0.5 * (mAx + ua * eax + va * bax + mBx + ub * ebx + vb * bbx)
        X[:, 1] = 0.5 * (mAy + ua * eay + va * bay + mBy + ub * eby + vb * bby)
        cza = mAz + va * baz
        X[:, 3] = (mBz + vb * bbz - cza - self._f_gap) / self._theta_den
        X[:, 2] = cza - self._f_H - self._ka_lead * X[:, 3]
        return X, va, vb

    def _solve(
        self, qb: F64, theta_range: tuple[float, float]
    ) -> tuple[F64, NDArray[np.int_], NDArray[np.int_], F64]:
        """Batch DGM, never raises: poses (n, 4), outcome codes, Newton steps, residuals [m]."""
        n = qb.shape[0]
        code = np.zeros(n, dtype=int)
        finite = np.all(np.isfinite(qb), axis=1)
        if not np.all(finite):
            code[~finite] = _NONFINITE
            qb = np.where(finite[:, None], qb, 0.0)
        T = self._terms(qb)
        code[(code == _OK) & ~(T.ra > 0)] = _FAR_A
        code[(code == _OK) & ~(T.rb > 0)] = _FAR_B
        w0 = self._guess(T)
        w, it, conv = self._newton(T, w0, QUARTIC_MAX_ITERATIONS)
        steps = np.full(n, it)
        X, va, vb = self._backsub(T, w)
        retry = np.flatnonzero((code == _OK) & ~(conv & (va < 0) & (vb < 0)))
        if retry.size:  # all four roots, the smallest real one, then Newton
            Ti = T.take(retry)
            roots = self._companion_roots(Ti.r)
            real = np.abs(roots.imag) <= REAL_ROOT_TOL * (1.0 + np.abs(roots.real))
            wr = np.min(np.where(real, roots.real, np.inf), axis=1)
            wr[~np.isfinite(wr)] = np.nan
            wi, it_i, _ = self._newton(Ti, wr, 4)
            X[retry], va[retry], vb[retry] = self._backsub(Ti, wi)
            steps[retry] = it_i
        code[(code == _OK) & ~((va < 0) & (vb < 0))] = _NO_ROOT
        # Closure of all four chains at the returned poses, the elbow-out mode, θ in range.
        dx = T.ax - X[:, 0]
        dy = T.ay - X[:, 1]
        dz = T.az - X[:, 2] - self._o_hz - self._o_kl * X[:, 3]
        F = dx * dx + dy * dy + dz * dz - self.l**2
        res = np.max(np.abs(F), axis=0) * self._inv2l
        elbow = T.sq * (dx * self._o_wx + dy * self._o_wy) + T.cq * dz < 0.0  # J_q[i, i] > 0
        ok = code == _OK
        code[ok & np.any(elbow, axis=0)] = _ELBOW
        code[(code == _OK) & ~(res <= self.dgm_tolerance)] = _CLOSURE
        t = X[:, 3]
        code[(code == _OK) & ~((t >= theta_range[0]) & (t <= theta_range[1]))] = _THETA
        return X, code, steps, res

    def _why(self, code: int, q: F64, X: F64, residual: float) -> str:
        """The reason a DGM outcome code stands for, for joints q (4,) and pose X (4,)."""
        names = "AB"
        if code in (_FAR_A, _FAR_B):
            k = code - _FAR_A
            j, m = self.pairs[k]
            a = self.arm_points(q) - self.e
            dist = float(np.linalg.norm(a[j] - a[m]))
            return (
                f"chains {j + 1} and {m + 1} (half-plate {names[k]}) cannot close: their arm "
                f"tips (less the plate offsets) are {dist:.4f} m apart, more than 2 l = "
                f"{2 * self.l} m (encoder fault, wrong joint order or offsets?)"
            )
        if code == _NO_ROOT:
            return (
                "the quartic has no root with both half-plates below their arm tips: the joints "
                "are not a configuration of this robot's assembly (encoder fault, wrong joint "
                "order or offsets?)"
            )
        if code == _ELBOW:
            return (
                f"the closure's solution {np.round(X, 6).tolist()} puts an arm elbow-in "
                "(J_q[i, i] > 0): not the robot's working mode"
            )
        if code == _THETA:
            lo, hi = self.theta_range
            return (
                f"the closure's solution needs θ = {X[3]:.4f} rad, outside the screw's travel "
                f"[{lo:.3f}, {hi:.3f}] rad (workspace θ ± theta_margin)"
            )
        if code == _CLOSURE:
            return (
                f"the closed-form pose misses the closure by {residual:.3g} m (tolerance "
                f"{self.dgm_tolerance} m): too close to a parallel singularity"
            )
        return "non-finite joints"


def _make_dgm_fast(
    fc: tuple[float, ...], reorder: Callable[[list[float]], tuple[float, ...]]
) -> Callable[[list[float]], tuple[float, ...] | int]:
    """``Heli4Kinematics._dgm_fast`` for the constants ``fc`` (``Heli4Kinematics._fc``): a
    closure, so that the constants are free variables instead of a tuple unpacked per call.
    """
    cos, sin, sqrt = math.cos, math.sin, math.sqrt
    (
        p1x, p1y, l1x, l1y, w1x, w1y,
        p2x, p2y, l2x, l2y, w2x, w2y,
        p3x, p3y, l3x, l3y, w3x, w3y,
        p4x, p4y, l4x, l4y, w4x, w4y,
        L, ll, hza, kla, hzb, klb, gap, tden, H, kal, tlo, thi, tol2l,
        lo1, hi1, lo2, hi2, lo3, hi3, lo4, hi4,
    ) = fc  # fmt: skip

    def dgm_fast(qs: list[float]) -> tuple[float, ...] | int:
        """``_solve`` for one sample in plain floats: (x, y, z, θ, Newton steps, F_1..F_4) with
        F_i = ‖A_i − B_i‖² − l² (chain order), or an outcome code (then the caller runs
        ``_solve``, which has the companion-matrix fallback and the diagnosis).

        Unrolled over the chains, in the order (A's j, A's m, B's j, B's m): this is the state
        node's hot path, where numpy's per-call overhead would dominate.
        """
        q1, q2, q3, q4 = reorder(qs)
        if not (lo1 <= q1 <= hi1 and lo2 <= q2 <= hi2 and lo3 <= q3 <= hi3 and lo4 <= q4 <= hi4):
            return _RANGE  # or non-finite
        c1, c2, c3, c4 = cos(q1), cos(q2), cos(q3), cos(q4)
        s1, s2, s3, s4 = sin(q1), sin(q2), sin(q3), sin(q4)
        # a_i = A_i − ρ_i w_i (2.60)
        a1x, a1y, a1z = p1x + l1x * c1, p1y + l1y * c1, -L * s1
        a2x, a2y, a2z = p2x + l2x * c2, p2y + l2y * c2, -L * s2
        a3x, a3y, a3z = p3x + l3x * c3, p3y + l3y * c3, -L * s3
        a4x, a4y, a4z = p4x + l4x * c4, p4y + l4y * c4, -L * s4
        # half-plate A's circle: centre m, horizontal e, upward b, radius² ra
        dx, dy, dz = a1x - a2x, a1y - a2y, a1z - a2z
        nh2 = dx * dx + dy * dy
        D2 = nh2 + dz * dz
        ra = ll - 0.25 * D2
        if not ra > 0.0:
            return _FAR_A
        nh = sqrt(nh2)
        Dn = sqrt(D2)
        eax, eay = dy / nh, -dx / nh
        f = -dz / (Dn * nh)
        bax, bay, baz = f * dx, f * dy, nh / Dn
        mAx, mAy, mAz = 0.5 * (a1x + a2x), 0.5 * (a1y + a2y), 0.5 * (a1z + a2z)
        # half-plate B's circle
        dx, dy, dz = a3x - a4x, a3y - a4y, a3z - a4z
        nh2 = dx * dx + dy * dy
        D2 = nh2 + dz * dz
        rb = ll - 0.25 * D2
        if not rb > 0.0:
            return _FAR_B
        nh = sqrt(nh2)
        Dn = sqrt(D2)
        ebx, eby = dy / nh, -dx / nh
        f = -dz / (Dn * nh)
        bbx, bby, bbz = f * dx, f * dy, nh / Dn
        mBx, mBy, mBz = 0.5 * (a3x + a4x), 0.5 * (a3y + a4y), 0.5 * (a3z + a4z)
        # coupling: u_A = g0 + g1 v_A + g2 v_B, u_B = h0 + h1 v_A + h2 v_B
        dlx, dly = mBx - mAx, mBy - mAy
        si = 1.0 / (eax * eby - eay * ebx)
        g0 = (dlx * eby - dly * ebx) * si
        g1 = (bay * ebx - bax * eby) * si
        g2 = (bbx * eby - bby * ebx) * si
        h0 = (eay * dlx - eax * dly) * si
        h1 = (eax * bay - eay * bax) * si
        h2 = (eay * bbx - eax * bby) * si
        # decoupled estimate, one fixed-point pass, then Newton on the quartic
        ta, tb = ra - g0 * g0, rb - h0 * h0
        if not (ta > 0.0 and tb > 0.0):
            return _NO_ROOT
        va, vb = -sqrt(ta), -sqrt(tb)
        ua, ub = g0 + g1 * va + g2 * vb, h0 + h1 * va + h2 * vb
        ta, tb = ra - ua * ua, rb - ub * ub
        if not (ta > 0.0 and tb > 0.0):
            return _NO_ROOT
        w = -sqrt(ta) - sqrt(tb)
        # _quartic_terms, inlined
        ga, et = g1 - g2, h1 - h2
        a1, a2 = 1.0 + ga * ga, 1.0 + et * et
        c10, c11, c12 = g0 * g0 - ra, 2.0 * g0 * g2, g2 * g2
        b10, b11 = 2.0 * ga * g0, 2.0 * ga * g2
        c20, c21, c22 = h0 * h0 - rb, 2.0 * h0 * h2, h2 * h2 + 1.0
        b20, b21 = 2.0 * et * h0, 2.0 * (et * h2 - 1.0)
        p10, p11, p12 = a1 * c20 - a2 * c10, a1 * c21 - a2 * c11, a1 * c22 - a2 * c12
        p20, p21 = a1 * b20 - a2 * b10, a1 * b21 - a2 * b11
        p30 = b10 * c20 - b20 * c10
        p31 = b10 * c21 + b11 * c20 - b20 * c11 - b21 * c10
        p32 = b10 * c22 + b11 * c21 - b20 * c12 - b21 * c11
        p33 = b11 * c22 - b21 * c12
        r0 = p10 * p10 - p20 * p30
        r1 = 2.0 * p10 * p11 - p20 * p31 - p21 * p30
        r2 = p11 * p11 + 2.0 * p10 * p12 - p20 * p32 - p21 * p31
        r3 = 2.0 * p11 * p12 - p20 * p33 - p21 * p32
        r4 = p12 * p12 - p21 * p33
        r44, r33, r22 = 4.0 * r4, 3.0 * r3, 2.0 * r2
        try:
            # One Halley step from the coarse estimate (cubic convergence), then Newton.
            R = (((r4 * w + r3) * w + r2) * w + r1) * w + r0
            dR = ((r44 * w + r33) * w + r22) * w + r1
            d2R = (12.0 * r4 * w + 6.0 * r3) * w + r22
            step = 2.0 * R * dR / (2.0 * dR * dR - R * d2R)
            w -= step
            it = 1
            prev2 = step * step
            while True:
                step = ((((r4 * w + r3) * w + r2) * w + r1) * w + r0) / (
                    ((r44 * w + r33) * w + r22) * w + r1
                )
                w -= step
                it += 1
                step2 = step * step
                if step2 <= QUARTIC_STEP_TOL2 or step2 * step2 <= QUARTIC_PREDICTED_TOL2 * prev2:
                    break
                if it >= QUARTIC_MAX_ITERATIONS:
                    return _NO_ROOT
                prev2 = step2
        except ZeroDivisionError:
            return _NO_ROOT
        va = -((p12 * w + p11) * w + p10) / (p21 * w + p20)
        vb = w - va
        if not (va < 0.0 and vb < 0.0):
            return _NO_ROOT
        ua, ub = g0 + g1 * va + g2 * vb, h0 + h1 * va + h2 * vb
        x = mAx + ua * eax + va * bax  # = c_B's x, y (the coupling), checked by the closure
        y = mAy + ua * eay + va * bay
        cza = mAz + va * baz
        t = (mBz + vb * bbz - cza - gap) / tden
        z = cza - H - kal * t
        if not tlo <= t <= thi:
            return _THETA
        # Closure of all four chains at the returned pose (d = A − B: the offsets cancel) and
        # the elbow-out mode: J_q[i, i] = −L (sin q d·w + cos q d_z) < 0 (BRANCH = 1).
        za, zb = z + hza + kla * t, z + hzb + klb * t
        dx, dy, dz = a1x - x, a1y - y, a1z - za
        F1 = dx * dx + dy * dy + dz * dz - ll
        if s1 * (dx * w1x + dy * w1y) + c1 * dz < 0.0:
            return _ELBOW
        dx, dy, dz = a2x - x, a2y - y, a2z - za
        F2 = dx * dx + dy * dy + dz * dz - ll
        if s2 * (dx * w2x + dy * w2y) + c2 * dz < 0.0:
            return _ELBOW
        dx, dy, dz = a3x - x, a3y - y, a3z - zb
        F3 = dx * dx + dy * dy + dz * dz - ll
        if s3 * (dx * w3x + dy * w3y) + c3 * dz < 0.0:
            return _ELBOW
        dx, dy, dz = a4x - x, a4y - y, a4z - zb
        F4 = dx * dx + dy * dy + dz * dz - ll
        if s4 * (dx * w4x + dy * w4y) + c4 * dz < 0.0:
            return _ELBOW
        if not (
            -tol2l <= F1 <= tol2l
            and -tol2l <= F2 <= tol2l
            and -tol2l <= F3 <= tol2l
            and -tol2l <= F4 <= tol2l
        ):  # |‖d‖ − l| ≈ |F| / 2l
            return _CLOSURE
        return (x, y, z, t, it, F1, F2, F3, F4)

    return dgm_fast


# ---- workspace -------------------------------------------------------------------------------


def _window_ok(kin: Heli4Kinematics, ws: Workspace) -> bool:
    """Whether the cylinder ``ws`` is reachable within the joint limits, off singularities."""
    X = nominal_workspace_samples(replace(kin.config, workspace=ws), n_angle=24, n_theta=5)
    rep = kin.igm_report(X)
    if not np.all(rep.ok):
        return False
    m = kin.singularity_margins(X, rep.q)
    return bool(
        np.min(m.internal) > INTERNAL_MARGIN_MIN and np.min(m.parallel) > PARALLEL_MARGIN_MIN
    )


def heli4_workspace(
    config: RobotConfig,
    geometry: Heli4Geometry | None = None,
    *,
    theta_range: tuple[float, float] = (-math.pi, math.pi),
    step: float = 0.005,
    max_shift: float = 0.3,
) -> Workspace:
    """A cylinder the Héli4 reaches within the joint limits, for tool angles in ``theta_range``.

    The config's nominal cylinder (diameter, height) is kept and moved up or down in ``step``
    [m] increments; among the positions where every pose (grid of ``nominal_workspace_samples``,
    five tool angles) is reachable within the joint limits with internal margin >
    ``INTERNAL_MARGIN_MIN`` and parallel margin > ``PARALLEL_MARGIN_MIN``, the middle of the
    feasible range nearest the nominal one is returned. If none, the diameter is reduced by 5 cm
    until one fits. The Par4's default tool range (yaw ±π) is the default θ range.

    For the default robot (``config/par4.yaml``'s arms and limits, ``Heli4Geometry()``): ⌀1.0 m,
    z ∈ [−0.925, −0.575] m. The Par4's nominal z ∈ [−0.80, −0.45] m is not all reachable (the
    half-plates sit 3–10 cm above D, the nut travels ±25 mm, and near the base the forearms
    cannot fold closer than l − L to the motors): the fit range is [−0.15, −0.10] m of shift.

    Raises:
        ConfigError: no cylinder of diameter ≥ 0.1 m fits (the message names the geometry).
    """
    ws0 = config.workspace
    lo_t, hi_t = theta_range
    cfg = replace(config, workspace=replace(ws0, theta_min=lo_t, theta_max=hi_t))
    kin = Heli4Kinematics(cfg, geometry)
    shifts = np.round(np.arange(-max_shift, max_shift + 0.5 * step, step), 9)
    shifts = shifts[np.argsort(np.abs(shifts), kind="stable")]
    diameter = ws0.diameter
    while diameter >= 0.1 - 1e-12:

        def window(s: float, d: float = diameter) -> Workspace:
            return Workspace(d, ws0.z_min + s, ws0.z_max + s, lo_t, hi_t)

        for s in shifts:
            if ws0.z_max + s > 0.0 or not _window_ok(kin, window(s)):
                continue
            lo = hi = float(s)  # grow the feasible interval around the nearest fit
            while lo - step >= -max_shift and _window_ok(kin, window(lo - step)):
                lo -= step
            while (
                hi + step <= max_shift
                and ws0.z_max + hi + step <= 0.0
                and _window_ok(kin, window(hi + step))
            ):
                hi += step
            return window(round(0.5 * (lo + hi) / step) * step)
        diameter = round(diameter - 0.05, 9)
    g = kin.geometry
    raise ConfigError(
        f"heli4: no cylinder of height {ws0.z_max - ws0.z_min:.3f} m and diameter >= 0.1 m is "
        f"reachable within the joint limits for tool angles [{lo_t:.3f}, {hi_t:.3f}] rad "
        f"(arm_length = {config.geometry.arm_length} m, forearm_length = "
        f"{config.geometry.forearm_length} m, heli4.height = {g.height} m, gap = {g.gap} m)"
    )


def heli4_workspace_map(
    config: RobotConfig,
    geometry: Heli4Geometry | None = None,
    *,
    z: float | None = None,
    theta: float = 0.0,
    half_width: float | None = None,
    n: int = 81,
) -> WorkspaceMap:
    """``workspace.workspace_map`` for the Héli4: an n×n slice at height z [m], tool angle θ."""
    ws = config.workspace
    z = 0.5 * (ws.z_min + ws.z_max) if z is None else z
    half = 0.75 * ws.diameter if half_width is None else half_width
    xs = np.linspace(-half, half, n)
    Xg, Yg = np.meshgrid(xs, xs)
    X = np.stack([Xg.ravel(), Yg.ravel(), np.full(Xg.size, z), np.full(Xg.size, theta)], axis=1)
    kin = Heli4Kinematics(config, geometry)
    rep = kin.igm_report(X)
    ok = rep.ok
    lim = config.joint_limits
    margin = np.min(np.minimum(rep.q - lim.position_min, lim.position_max - rep.q), axis=1)
    fields = {
        k: np.full(X.shape[0], np.nan) for k in ("serial", "parallel", "internal", "condition")
    }
    if np.any(ok):
        m = kin.singularity_margins(X[ok], rep.q[ok])
        for k in fields:
            fields[k][ok] = getattr(m, k)
    shape = Xg.shape
    return WorkspaceMap(
        x=xs,
        y=xs.copy(),
        z=z,
        theta=theta,
        reachable=ok.reshape(shape),
        joint_limit_margin=np.where(ok, margin, np.nan).reshape(shape),
        serial=fields["serial"].reshape(shape),
        parallel=fields["parallel"].reshape(shape),
        internal=fields["internal"].reshape(shape),
        condition=fields["condition"].reshape(shape),
        nominal_radius=ws.diameter / 2,
    )
