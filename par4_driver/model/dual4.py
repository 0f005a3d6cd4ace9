"""Dual4 kinematics (thesis §2.4): IGM, closed-form DGM, velocity and acceleration models.

The Dual4 is the SCARA-like member of the family: four motors on one vertical axis (the column,
hollow-shaft direct drives), in two levels. The variant modelled is the *modified* one of
Fig. 2.19, with the parameters of Fig. 2.21:

- level I (motors 1, 2, arms in horizontal planes at z_P1): a planar five-bar (arms L_1, L_2,
  forearms l_1, l_2, revolute joints) that positions the point B_1 in the plane z = z_P1;
- level II (motors 3, 4 at z_P3, z_P4): arms L_3, L_4 carrying *spatial parallelograms*
  l_3, l_4 (ball joints) down to the point B_2, which therefore moves in 3D and keeps its
  orientation (the "circular translation" of §2.4.1);
- the connecting leg C_1 C_2 (length λ): C_1 = B_1 − δ_B1C1 e_z, C_2 = B_2 + δ_B2C2 e_z; it
  turns about vertical axes at both ends and carries the tool shaft, which turns in a bearing at
  B_2: the end effector D = B_2 − δ_B2D e_z turns with the leg's azimuth.

Frames and coordinates (the project's conventions, ROBOT_MODEL.md, where they apply):

- base frame z up, SI units; the column (P_1 = P_2 of (2.81)) stands at ``column_position``
  (x_c, y_c) with the motors at P_i = (x_c, y_c, z_Pi). The thesis puts its origin on the column;
  here the origin is the centre of the nominal workspace cylinder (``config.Workspace`` is a
  cylinder about the base z axis, and the Dual4 cannot reach its own column: its workspace is
  the "fraction of a cylinder pierced in its centre" of Fig. 2.25), so x_c = −0.42 m by default.
- joints: q_i is the absolute azimuth of arm i about the column, from the base +x axis,
  counter-clockwise seen from above (2.82): A_i = P_i + L_i (cos q_i, sin q_i, 0).
  Joints 1, 2 drive level I, joints 3, 4 level II.
- pose X = (x, y, z, θ) [m, m, m, rad]: (x, y, z) = D, the tool point; θ = azimuth of the leg's
  horizontal projection from C_1 to C_2 (2.88): C_2 − C_1 = (α cos θ, α sin θ, −g).
- tool yaw = θ: the leg turns the tool shaft directly (``yaw_gain`` = 1; the config's Par4
  pulley ``amplifier`` does not exist on this robot and is ignored).

Inverse geometric model (2.83)–(2.90), with the gap g between the leg's ends:

    B_2 = (x, y, z + δ_B2D)
    g = C_1z − C_2z = z_P1 − δ_B1C1 − δ_B2C2 − δ_B2D − z                       (2.86)
    α = √(λ² − g²)                     horizontal length of the leg               (2.86)
    B_1 = (x − α cos θ, y − α sin θ, z_P1)                                      (2.89)
    chain i: I_i sin q_i + J_i cos q_i + K_i = 0 with B = B_1 (i = 1, 2, in the plane) or
             B_2 (i = 3, 4): w = P_i − B, I = 2 L w_y, J = 2 L w_x, K = ‖w_h‖² + L² − l_h²,
             l_h² = l² − (z_Pi − B_z)²,  Δ_i = I² + J² − K²                      (2.84), (2.90)

    q_i = ψ_i + σ_i atan2(√Δ_i, K_i),  ψ_i = azimuth of B seen from the column,
    the same roots as (2.85) q = 2 atan((−I ± √Δ)/(K − J)) without its division by K − J.

Working mode (the IGM branch σ = (+1, −1, +1, −1)): in each level the odd arm leads
counter-clockwise of its point and the even arm trails it (the "diamond" five-bar, elbows out);
equivalently sign J_q[i, i] = σ_i (``BRANCH``).

Direct geometric model, closed form (2.91)–(2.109), rewritten (see the errata below):

1. level I (2.102)–(2.104): B_1 is an intersection of the circles (A_1, l_1), (A_2, l_2), on the
   side s_I of the line A_1 A_2 (sign of (A_1 − B_1) × (A_2 − B_1)·e_z: the level-I
   parallel-singularity determinant);
2. level II and the leg (2.91)–(2.108): B_2 is an intersection of the spheres (A_3, l_3),
   (A_4, l_4) (the circle (C_I) of (2.96)–(2.97a, b)) with the sphere (S_II) of centre
   B_1' = B_1 − (δ_B1C1 + δ_B2C2) e_z and radius λ ((2.97c), the leg written on B_2), taken on the
   side s_II of the plane (A_3, A_4, B_1') (sign of det[A_3 − B_2, A_4 − B_2, C_2 − C_1]: the
   level-II parallel-singularity determinant);
3. (x, y, z) = B_2 − δ_B2D e_z, θ = atan2 of C_2 − C_1 (2.109, sign corrected).

s_I, s_II are the assembly modes of the home pose (mid-workspace), computed at construction; the
IGM refuses a pose in another assembly (it lies beyond a parallel singularity, where the robot
cannot go), so IGM∘DGM and DGM∘IGM are identities wherever the IGM answers.

Turn count: the joints fix θ only modulo 2π (B_1 turns around B_2 without the arms winding
about the column: unlimited rotation with bounded joints). The DGM takes the turn count from the
seed (the θ nearest the seed's θ: the tracking case; a sample may turn by less than π between
calls) and, without a seed, returns θ in (θ_c − π, θ_c + π] around the workspace's θ centre.
``theta_range`` is (−∞, ∞): every θ is a pose.

Velocity model (2.110)–(2.120), written chain by chain as for the Par4: d_i = A_i − B_i,
J_x[i] = d_iᵀ ∂B_i/∂X, J_q = diag(d_i · ∂A_i/∂q_i), J_x Ẋ = J_q q̇ (2.116). The thesis combines
the level-I rows through the velocity of B_1 ((2.117)–(2.118), J_q not diagonal); the product
J = J_x⁻¹ J_q (2.120) is the same. The rotation rate is α θ̇ = (V_C2 − V_C1)·(e_z × C_1C_2)/α
((2.115), corrected below). ``level_margins``: serial (J_q) and parallel (J_x) margins per
level, and the vertical leg (α → 0: θ uncontrolled); det J_x = −det_I det_II (tested), so J_x is
singular exactly at a level's parallel singularity. ``singularity_margins`` condenses them into
the stack's ``SingularityMargins`` (serial, parallel, internal, condition).

Thesis errata and ambiguities (resolved here):

- (2.83): B_2z = z + δ_B2D + δ_B2C2 is C_2z of (2.87); B_2 lies δ_B2C2 below C_2: z + δ_B2D.
- (2.86): α is the projection of the leg on the horizontal plane (e_x, e_y), not (e_x, e_z).
- (2.109): θ = atan2(y_B1 − y_C2, x_B1 − x_C2) is θ + π of (2.88)–(2.89); used: C_2 − C_1.
- (2.92)–(2.95): M_0 at angle q_3 + q_2/2 and δ = ‖A_2 A_3‖ are typos for (q_3 + q_4)/2 and
  ‖A_3 A_4‖; they also assume L_3 = L_4, l_3 = l_4, z_P3 = z_P4, and (2.97c) drops the δ offsets.
  Replaced by the three-sphere intersection above, exact for any parameters.
- (2.102)–(2.104) use q_0, q_1 for q_1, q_2, and (2.103) divides by cos q_2 − cos q_1, which
  vanishes on every pose symmetric about the column's x axis; replaced by the chord form.
- (2.98) picks the lower of the two intersections; that is not an assembly mode (the two can
  swap heights without a singularity): on the default robot it picks the other assembly at
  about 1 in 2500 nominal-workspace poses (test_dual4). The side of the plane of centres is used.
- (2.115), (2.117): (V_C1 − V_C2)·(C_1C_2 × z) is α² θ̇ (‖C_1C_2 × z‖ = α), not λ α θ̇: the
  division by λ (and the λ in (2.117)'s θ column) should be α (checked numerically).
- (2.117): the last row A_4 B_3 is A_4 B_2 (there is no B_3). (2.118): the first two columns
  multiply q̇_1, q̇_2, which drive B_1: J_IxB2, J_IIxB2 stand for the columns of level I's
  J_xB1⁻¹ J_qB1 (2.111), not of level II's J_xB2.
- (2.108): the φα term is φα_1.
- The thesis gives no dimensions of the demonstrator besides its workspace (⌀1.2 m × 0.05 m,
  Fig. 2.25); ``Dual4Geometry``'s defaults are chosen to fit it (see their comments).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from par4_driver.errors import ConfigError, KinematicsError
from par4_driver.model.config import (
    DynamicParameters,
    JointLimits,
    RobotConfig,
    RobotType,
    Workspace,
    _magnitude,
)
from par4_driver.model.kinematics import (
    _F64,
    ClosureMotion,
    DgmResult,
    IgmReport,
    _as_batch,
    _check_finite,
    _four,
)
from par4_driver.model.singularity import SingularityMargins

__all__ = [
    "Dual4Geometry",
    "Dual4Kinematics",
    "Dual4Margins",
    "dual4_config",
    "dual4_joint_limits",
    "dual4_workspace",
]

F64 = NDArray[np.float64]
Quad = tuple[float, float, float, float]

TWO_PI = 2.0 * math.pi
# Default margin [rad] beyond the joint limits within which the DGM accepts measured joints.
JOINT_MARGIN = 0.2
# Closure residual [m] the DGM accepts (the closed form gives ~1e-16 m away from singularities).
TOLERANCE = 1e-9
# A leg shorter than this in the horizontal plane [m] leaves θ undefined (vertical leg).
MIN_ALPHA = 1e-9
# [m] how far inside its working mode an elbow must be (|d_i| sin of the arm-forearm angle, the
# sign test of J_q[i, i]): with arms as long as their forearms, the folded five-bar (B_1 on the
# column, both forearms pointing back at P) closes the chains of *swapped* joints exactly, with
# that sign 0 up to rounding (~1e-17 m); the working mode keeps it >= 0.2 l in the workspace.
MODE_MARGIN = 1e-6

# Module-level names for the scalar DGM's hot path (no attribute lookup per call).
_cos, _sin, _sqrt, _atan2 = math.cos, math.sin, math.sqrt, math.atan2
_floor, _isfinite = math.floor, math.isfinite

# DGM failure codes (batch) and their explanations.
_OK, _NONFINITE, _LEVEL1, _LEVEL2, _MODE1, _MODE2, _VERTICAL, _RESIDUAL = range(8)
_WHY = {
    _NONFINITE: "non-finite joint value",
    _LEVEL1: "level I does not close: arms 1 and 2 are too far apart (or too close) for the "
    "forearms l_1, l_2 (2.102)",
    _LEVEL2: "level II and the leg do not close: no point B_2 at l_3, l_4 from the arm tips A_3, "
    "A_4 and at λ from the leg's upper end (2.97)",
    _MODE1: "level I is not in the working mode (an elbow of arm 1 or 2 on the wrong side)",
    _MODE2: "level II is not in the working mode (an elbow of arm 3 or 4 on the wrong side)",
    _VERTICAL: "the leg C1C2 is vertical: θ is undefined (parallel singularity, (2.115))",
    _RESIDUAL: "the closed form lost accuracy (closure residual above tolerance): too close to a "
    "singularity",
}


def _real_numbers(key: str, value: Any, n: int) -> tuple[float, ...] | None:
    """``value`` as n floats if it is a sequence of n numbers (not a string, whose characters
    would pass for digits, nor quoted numbers or bools), else None."""
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != n:
        return None
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        return None
    for v in value:
        _magnitude(f"dual4.{key}", v)
    return tuple(float(v) for v in value)


def _quad(key: str, value: Any, *, positive: bool) -> Quad:
    got = _real_numbers(key, value, 4)
    bad = got is None
    vals = got or ()
    if bad or not all(math.isfinite(v) and (v > 0 or not positive) for v in vals):
        rule = "4 finite numbers > 0" if positive else "4 finite numbers"
        raise ConfigError(f"dual4.{key} = {value!r}: must be {rule}")
    return vals  # type: ignore[return-value]  # length checked above


def _number(key: str, value: Any, *, allow_zero: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"dual4.{key} = {value!r}: must be a number")
    _magnitude(f"dual4.{key}", value)
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rule = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ConfigError(f"dual4.{key} = {value!r}: must be {rule}")
    return v


@dataclass(frozen=True, slots=True)
class Dual4Geometry:
    """Geometric parameters of a Dual4 (Fig. 2.21), base frame, [m].

    The thesis gives no dimension of its demonstrator (§2.4.2.5) but its workspace (a pierced
    cylinder ⌀1.2 m × 0.05 m, Fig. 2.25); the defaults are chosen for about that size (B_2 from
    0.16 to 0.69 m from the column at every tool angle with all singularity margins >= 0.2, at
    z = −0.30 m), a 0.04 m z stroke and full tool rotation over the nominal ⌀0.40 m cylinder
    centred 0.42 m from the column (``dual4_workspace``).

    Attributes:
        arm_lengths: L_1..L_4 (‖P_i A_i‖). Level I 0.40 m, level II 0.35 m (chosen): level I
            must reach around B_2 by the leg's horizontal length α for unlimited rotation.
        forearm_lengths: l_1..l_4 (‖A_i B_j‖), chosen equal to the arms ("diamond" five-bars,
            whose only singularities are fully folded or stretched).
        leg_length: λ, ‖C_1 C_2‖ (chosen 0.16 m: α from 0.077 to 0.125 m over the z stroke,
            |∂z/∂α| = α/g ≤ 1.25, the z sensitivity of §2.4.2.5 kept moderate).
        motor_heights: z_P1..z_P4 of the motors on the column (2.81). Level I is planar: B_1
            lies at z_P1 (z_P2 only places arm 2's drawing). Thesis origin on P_1 = P_2: z_P1 = 0;
            level II 0.15 m lower (chosen).
        delta_b1c1: δ_B1C1, C_1 below B_1 (chosen 0.03 m: the leg's upper pivot).
        delta_b2c2: δ_B2C2, C_2 above B_2 (chosen 0.03 m: the leg's lower pivot).
        delta_b2d: δ_B2D, the tool point D below B_2 (chosen 0.10 m: the tool shaft).
        column_position: (x_c, y_c), the motor axis in the base frame ((0, 0): the thesis's
            frame; default −0.42 m so that the nominal workspace cylinder is centred on the base
            z axis).
    """

    arm_lengths: Quad = (0.40, 0.40, 0.35, 0.35)
    forearm_lengths: Quad = (0.40, 0.40, 0.35, 0.35)
    leg_length: float = 0.16
    motor_heights: Quad = (0.0, 0.0, -0.15, -0.15)
    delta_b1c1: float = 0.03
    delta_b2c2: float = 0.03
    delta_b2d: float = 0.10
    column_position: tuple[float, float] = (-0.42, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "arm_lengths", _quad("arm_lengths", self.arm_lengths, positive=True))
        set_(
            self, "forearm_lengths", _quad("forearm_lengths", self.forearm_lengths, positive=True)
        )
        set_(self, "motor_heights", _quad("motor_heights", self.motor_heights, positive=False))
        set_(self, "leg_length", _number("leg_length", self.leg_length, allow_zero=False))
        for key in ("delta_b1c1", "delta_b2c2", "delta_b2d"):
            set_(self, key, _number(key, getattr(self, key), allow_zero=True))
        cp = self.column_position
        got = _real_numbers("column_position", cp, 2)
        col = got or (math.nan, math.nan)
        ok = got is not None and all(math.isfinite(v) for v in col)
        if not ok:
            raise ConfigError(f"dual4.column_position = {cp!r}: must be 2 finite numbers [m]")
        set_(self, "column_position", col)
        for lvl, (i, j) in (("I", (0, 1)), ("II", (2, 3))):
            L, l = self.arm_lengths, self.forearm_lengths
            if L[i] + l[i] <= abs(L[j] - l[j]) or L[j] + l[j] <= abs(L[i] - l[i]):
                raise ConfigError(
                    f"dual4: level {lvl} arms/forearms L = ({L[i]}, {L[j]}), l = ({l[i]}, {l[j]}) "
                    "cannot reach a common point"
                )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Dual4Geometry:
        """Build from a mapping (the ``dual4:`` section of a robot file); missing keys: defaults.

        Raises:
            ConfigError: an unknown key (the message lists the allowed ones) or a bad value.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(f"dual4 = {d!r}: must be a mapping")
        allowed = [f.name for f in fields(cls)]
        for key in d:
            if key not in allowed:
                raise ConfigError(
                    f"unknown key 'dual4.{key}' (allowed here: {', '.join(sorted(allowed))})"
                )
        return cls(**dict(d))

    @property
    def tool_depth(self) -> float:
        """h_0 = z_P1 − δ_B1C1 − δ_B2C2 − δ_B2D [m]: the tool height where the leg is horizontal.

        The gap between the leg's ends is g = h_0 − z (2.86).
        """
        return self.motor_heights[0] - self.delta_b1c1 - self.delta_b2c2 - self.delta_b2d


def dual4_workspace() -> Workspace:
    """The nominal workspace of the default ``Dual4Geometry``: ⌀0.40 m, z ∈ [−0.30, −0.26] m,
    θ ∈ [−4π, 4π] (tool yaw = θ; any θ is a pose, the range only bounds goals).

    It holds the Adept cycle (305 mm across, 25 mm up) in every direction through its centre and
    at every tool angle, inside the demonstrator's workspace (Fig. 2.25: outer ⌀1.2 m, 0.05 m
    high). At z = −0.30 m B_2 hangs 0.05 m below the level-II arms, at −0.26 m 0.01 m.
    """
    return Workspace(
        diameter=0.40, z_min=-0.30, z_max=-0.26, theta_min=-4 * math.pi, theta_max=4 * math.pi
    )


def dual4_joint_limits() -> JointLimits:
    """Joint limits for the default Dual4: azimuths within ±140° of the base x axis, 30 rad/s,
    2000 rad/s² (direct-drive hollow-shaft motors; the thesis gives no ratings: chosen).

    The nominal workspace at every θ needs q_1 ∈ [10.2°, 123.9°], q_2 ∈ [−123.9°, −10.2°],
    q_3 ∈ [19.3°, 90.7°], q_4 ∈ [−90.7°, −19.3°]; ``JointLimits`` has one range for all four.
    """
    return JointLimits(
        position_min=math.radians(-140.0),
        position_max=math.radians(140.0),
        velocity_max=30.0,
        acceleration_max=2000.0,
    )


def dual4_config(name: str = "dual4", geometry: Dual4Geometry | None = None) -> RobotConfig:
    """A ``RobotConfig`` for the Dual4: its joint limits and workspace (above), robot type
    ``dual4`` with ``geometry``'s parameters; arm gravity moment 0 (vertical motor axes). The
    Par4's drives, dynamics and amplifier sections keep their defaults (unused by this model)."""
    geo = geometry if geometry is not None else Dual4Geometry()
    params = tuple(sorted((f.name, getattr(geo, f.name)) for f in fields(Dual4Geometry)))
    return RobotConfig(
        name=name,
        joint_limits=dual4_joint_limits(),
        workspace=dual4_workspace(),
        dynamics=DynamicParameters(gravity_moment=0.0),
        robot_type=RobotType.DUAL4,
        model_parameters=params,
    )


@dataclass(frozen=True, slots=True)
class Dual4Margins:
    """Normalised distances to the Dual4's singularities, each shape (n,) (or scalar), in [0, 1].

    Attributes:
        serial_1, serial_2: min over the level's chains of |J_q[i, i]| / (L_i l_i): |sin| of the
            angle between arm and forearm seen from above (times the forearm's horizontal share
            for level II); 0 when an arm and its forearm align (a level folded or stretched).
        parallel_1: |(A_1 − B_1) × (A_2 − B_1)| / (l_1 l_2): 0 when level I's forearms align
            (B_1 moves with the motors locked).
        parallel_2: |det[A_3 − B_2, A_4 − B_2, C_2 − C_1]| / (l_3 l_4 λ): 0 when the two forearms
            of level II and the leg are coplanar (B_2 moves with the motors locked; with nearly
            horizontal forearms it is small when the leg is nearly horizontal too).
        leg: α / λ, the leg's horizontal share; 0 when the leg is vertical (θ uncontrolled).
    """

    serial_1: F64
    serial_2: F64
    parallel_1: F64
    parallel_2: F64
    leg: F64

    @property
    def serial(self) -> F64:
        """The smaller serial margin of the two levels."""
        return np.minimum(self.serial_1, self.serial_2)

    @property
    def parallel(self) -> F64:
        """The smallest parallel margin (level I, level II with the leg, vertical leg)."""
        return np.minimum(np.minimum(self.parallel_1, self.parallel_2), self.leg)

    @property
    def overall(self) -> F64:
        """The smallest of all margins."""
        return np.minimum(self.serial, self.parallel)


class Dual4Kinematics(ClosureMotion):
    """Geometric and velocity models of one Dual4 (vectorised over samples).

    A drop-in alternative to ``Kinematics`` (same methods, shapes, batch rules and errors).

    Args:
        config: the robot; its joint limits and workspace are used (``dual4_config`` gives
            suitable ones: the Par4's make no sense for azimuth joints).
        geometry: the Dual4's parameters (default ``Dual4Geometry()``).
        tolerance: closure residual accepted by the DGM [m].
        joint_margin: how far [rad] beyond the joint limits a measured joint is still accepted
            by the DGM (a joint outside is an error, never taken modulo 2π).

    Raises:
        ConfigError: the workspace's home pose (its centre) is not reachable within the joint
            limits with this geometry (e.g. a Par4 config given to a Dual4).
    """

    # Sign of J_q[i, i] = d_i · ∂A_i/∂q_i in the working mode (q_i = ψ_i + σ_i γ_i).
    BRANCH: Quad = (1.0, -1.0, 1.0, -1.0)

    def __init__(
        self,
        config: RobotConfig,
        geometry: Dual4Geometry | None = None,
        *,
        tolerance: float = TOLERANCE,
        joint_margin: float = JOINT_MARGIN,
    ) -> None:
        self.config = config
        self.geometry = g = geometry if geometry is not None else Dual4Geometry()
        if not (math.isfinite(tolerance) and tolerance > 0.0):
            raise KinematicsError(f"tolerance = {tolerance} m: need a finite number > 0")
        if not 0.0 <= joint_margin < math.pi:
            raise KinematicsError(f"joint_margin = {joint_margin} rad: need 0 <= margin < pi")
        self.dgm_tolerance = tolerance
        self.joint_margin = joint_margin
        self.L = np.array(g.arm_lengths)
        self.l = np.array(g.forearm_lengths)
        self.lam = g.leg_length
        xc, yc = g.column_position
        self.P = np.column_stack([np.full(4, xc), np.full(4, yc), np.array(g.motor_heights)])
        self.yaw_gain = 1.0
        self.sigma = np.array(self.BRANCH)
        lim, ws = config.joint_limits, config.workspace
        self.q_min, self.q_max = lim.position_min, lim.position_max
        self._q_centre = 0.5 * (self.q_min + self.q_max)
        self.joint_range = (
            np.full(4, self.q_min - joint_margin),
            np.full(4, self.q_max + joint_margin),
        )
        self._joint_lo, self._joint_hi = self.q_min - joint_margin, self.q_max + joint_margin
        # Unlimited rotation: every θ is a pose; the turn count comes from the seed.
        self.theta_range = (-math.inf, math.inf)
        self._theta_centre = 0.5 * (ws.theta_min + ws.theta_max)
        self.home_pose = np.array([0.0, 0.0, 0.5 * (ws.z_min + ws.z_max), self._theta_centre])
        # Plain floats for the scalar DGM (no numpy overhead per operation).
        self._xc, self._yc = xc, yc
        self._Lf = tuple(float(v) for v in g.arm_lengths)
        self._l2f = tuple(float(v) ** 2 for v in g.forearm_lengths)
        self._zp = tuple(float(v) for v in g.motor_heights)
        self._h0 = g.tool_depth
        self._zb = g.motor_heights[0] - g.delta_b1c1 - g.delta_b2c2  # B_1'z (sphere S_II)
        self._lam2 = self.lam**2
        self._inv2l = (*(0.5 / float(v) for v in g.forearm_lengths), 0.5 / self.lam)
        self._db2d = g.delta_b2d
        # The scalar DGM's constants, unpacked at once (``_dgm_core``); s_I, s_II set below.
        self._cs = (xc, yc, *self._Lf, *self._l2f, self._zp[2], self._zp[3], self._zb,
                    self._lam2, 1.0, 1.0, self._joint_lo, self._joint_hi, self._inv2l[1],
                    self._inv2l[3], self._inv2l[4], tolerance, g.delta_b2d)  # fmt: skip
        # Assembly modes of the robot: those of the home pose (module docstring).
        self._s1, self._s2 = 1.0, 1.0
        X0 = self.home_pose[None]
        q0, why, _ = self._igm(X0, check_assembly=False)
        if why[0].any():
            raise ConfigError(
                f"{config.name}: the workspace centre {self.home_pose.tolist()} is not reachable "
                f"by this Dual4 ({self._igm_message(X0, q0, why, 0)}): give a workspace and joint "
                "limits for it (dual4.dual4_config())"
            )
        s1, s2 = self._assembly_dets(X0, q0)
        self._s1, self._s2 = float(np.sign(s1[0])), float(np.sign(s2[0]))
        self._cs = (*self._cs[:14], self._s1, self._s2, *self._cs[16:])
        if self._s1 == 0.0 or self._s2 == 0.0:
            raise ConfigError(f"{config.name}: the home pose is a parallel singularity")
        if not np.all((q0 >= self.q_min) & (q0 <= self.q_max)):
            raise ConfigError(
                f"{config.name}: the workspace centre needs joints {np.round(q0[0], 4).tolist()} "
                f"rad, outside the joint limits [{self.q_min:.3f}, {self.q_max:.3f}] rad: give "
                "joint limits for this Dual4 (dual4.dual4_joint_limits())"
            )

    # ---- points --------------------------------------------------------------------------------

    def _leg(self, Xb: F64) -> tuple[F64, F64, F64, F64]:
        """g, α², cos θ, sin θ for poses (n, 4), each (n,)."""
        gap = self._h0 - Xb[:, 2]
        return gap, self._lam2 - gap * gap, np.cos(Xb[:, 3]), np.sin(Xb[:, 3])

    def linkage_points(self, X: ArrayLike) -> F64:
        """B_1, C_1, C_2, B_2 and D (2.87)–(2.89), shape (n, 5, 3) or (5, 3) [m], base frame.

        Raises:
            KinematicsError: bad shape, non-finite, or a z the leg cannot span (|g| > λ).
        """
        Xb, single = _as_batch(X, "pose")
        _check_finite(Xb, "pose")
        gap, a2, c, s = self._leg(Xb)
        if np.any(a2 < 0.0):
            k = int(np.argmax(a2 < 0.0))
            raise KinematicsError(
                f"pose {Xb[k].tolist()}: the leg (λ = {self.lam} m) cannot span the gap "
                f"g = {gap[k]:.4f} m between C1 and C2 (2.86)"
            )
        alpha = np.sqrt(a2)
        g = self.geometry
        out = np.empty((Xb.shape[0], 5, 3))
        out[:, 0, 0] = Xb[:, 0] - alpha * c
        out[:, 0, 1] = Xb[:, 1] - alpha * s
        out[:, 0, 2] = g.motor_heights[0]
        out[:, 1, :2] = out[:, 0, :2]
        out[:, 1, 2] = g.motor_heights[0] - g.delta_b1c1
        out[:, 2, :2] = Xb[:, :2]
        out[:, 2, 2] = Xb[:, 2] + g.delta_b2d + g.delta_b2c2
        out[:, 3, :2] = Xb[:, :2]
        out[:, 3, 2] = Xb[:, 2] + g.delta_b2d
        out[:, 4] = Xb[:, :3]
        return out[0] if single else out

    def plate_points(self, X: ArrayLike) -> F64:
        """Forearm ends B_i of each chain, shape (n, 4, 3) or (4, 3) [m], base frame.

        The Dual4 has no plate: chains 1, 2 end at B_1 (at the height z_Pi of their arm, level I
        being planar), chains 3, 4 at B_2, so that ``arm_points − plate_points`` are the
        forearms, of lengths l_i. See ``linkage_points`` for the leg and the tool point.
        """
        Xb, single = _as_batch(X, "pose")
        pts = self.linkage_points(Xb)
        B = np.empty((Xb.shape[0], 4, 3))
        B[:, :2] = pts[:, None, 0]
        B[:, :2, 2] = self.P[:2, 2]
        B[:, 2:] = pts[:, None, 3]
        return B[0] if single else B

    def arm_points(self, q: ArrayLike) -> F64:
        """Arm tips A_i (2.82), shape (n, 4, 3) or (4, 3) [m], base frame."""
        qb, single = _as_batch(q, "joints")
        A = np.empty((qb.shape[0], 4, 3))
        A[..., 0] = self.P[:, 0] + self.L * np.cos(qb)
        A[..., 1] = self.P[:, 1] + self.L * np.sin(qb)
        A[..., 2] = self.P[:, 2]
        return A[0] if single else A

    def tool_yaw(self, theta: ArrayLike) -> F64:
        """Tool yaw [rad] about +z for the leg angle θ: the same angle (no amplifier)."""
        return self.yaw_gain * np.asarray(theta, dtype=float)

    def plate_angle(self, tool_yaw: ArrayLike) -> F64:
        """Leg angle θ [rad] that gives the tool yaw [rad] (inverse of ``tool_yaw``)."""
        return np.asarray(tool_yaw, dtype=float) / self.yaw_gain

    def mass_offsets(self, theta: ArrayLike) -> tuple[F64, F64, F64]:
        """Lumped end-effector masses relative to D and their θ-derivatives, each (n, 2, 3).

        m'_1 at B_2 (the level-II platform: r = δ_B2D e_z); m'_2 at B_1 (level I's distal joint
        and the leg's top), with the leg's horizontal length frozen at the home pose's α: the
        ``RobotModel`` interface gives offsets as functions of θ only, while on the Dual4 B_1 − D
        also depends on z (α(z), (2.86)): a lumped approximation (the thesis gives the Dual4
        no dynamic model).
        """
        th = np.atleast_1d(np.asarray(theta, dtype=float))
        gap0 = self._h0 - self.home_pose[2]
        a0 = math.sqrt(max(self._lam2 - gap0 * gap0, 0.0))
        s, c, zero = np.sin(th), np.cos(th), np.zeros_like(th)
        r = np.zeros((th.shape[0], 2, 3))
        r[:, 0, 2] = self.geometry.delta_b2d
        r[:, 1, 0] = -a0 * c
        r[:, 1, 1] = -a0 * s
        r[:, 1, 2] = self._zp[0] - self.home_pose[2]
        r1 = np.zeros_like(r)
        r1[:, 1] = np.stack([a0 * s, -a0 * c, zero], axis=-1)
        r2 = np.zeros_like(r)
        r2[:, 1] = np.stack([a0 * c, a0 * s, zero], axis=-1)
        return r, r1, r2

    # ---- IGM -----------------------------------------------------------------------------------

    def _igm(self, Xb: F64, *, check_assembly: bool = True) -> tuple[F64, NDArray[np.int_], F64]:
        """Solve (2.84)–(2.90): q (n, 4) (NaN where a chain fails), a reason code per chain
        (0 ok, 1 leg, 2 chain cannot close, 3 other assembly) and Δ_i/(I_i² + J_i²) (n, 4)."""
        n = Xb.shape[0]
        _, a2, c, s = self._leg(Xb)
        leg_ok = a2 > 0.0
        alpha = np.sqrt(np.where(leg_ok, a2, 0.0))
        Bx = np.empty((n, 4))
        By = np.empty((n, 4))
        Bz = np.empty((n, 4))
        Bx[:, :2] = (Xb[:, 0] - alpha * c)[:, None]
        By[:, :2] = (Xb[:, 1] - alpha * s)[:, None]
        Bz[:, :2] = self.P[:2, 2]  # level I is planar: each forearm in its arm's plane
        Bx[:, 2:] = Xb[:, 0:1]
        By[:, 2:] = Xb[:, 1:2]
        Bz[:, 2:] = (Xb[:, 2] + self.geometry.delta_b2d)[:, None]
        wx = Bx - self._xc  # column → B, horizontal
        wy = By - self._yc
        dz = self.P[:, 2] - Bz
        rho2 = wx * wx + wy * wy
        lh2 = self.l**2 - dz * dz
        K = rho2 + self.L**2 - lh2  # K_i of (2.84) (with w = B − P: J, I change sign)
        two_l_rho2 = 4.0 * self.L**2 * rho2  # I² + J²
        disc = two_l_rho2 - K * K  # Δ_i of (2.85)
        with np.errstate(divide="ignore", invalid="ignore"):
            norm_disc = disc / two_l_rho2
        closes = (disc >= 0.0) & (lh2 > 0.0) & (rho2 > 0.0)
        gamma = np.arctan2(np.sqrt(np.where(closes, disc, 0.0)), K)
        q = np.arctan2(wy, wx) + self.sigma * gamma
        q = self._q_centre - np.mod(self._q_centre - q + math.pi, TWO_PI) + math.pi
        why = np.zeros((n, 4), dtype=int)
        why[~closes] = 2
        why[~leg_ok] = 1
        q[why > 0] = np.nan
        if check_assembly and np.any(why == 0):
            ok = np.all(why == 0, axis=1)
            d1, d2 = self._assembly_dets(Xb[ok], q[ok])
            bad1 = np.zeros(n, dtype=bool)
            bad2 = np.zeros(n, dtype=bool)
            bad1[ok] = d1 * self._s1 <= 0.0
            bad2[ok] = d2 * self._s2 <= 0.0
            why[bad1, :2] = 3
            why[bad2, 2:] = 3
            q[why > 0] = np.nan
        return q, why, norm_disc

    def _assembly_dets(self, Xb: F64, qb: F64) -> tuple[F64, F64]:
        """Level-I and level-II parallel-singularity determinants (n,) each [m², m³]:
        (A_1 − B_1) × (A_2 − B_1) · e_z and det[A_3 − B_2, A_4 − B_2, C_2 − C_1]."""
        d = self.arm_points(qb).reshape(-1, 4, 3) - self.plate_points(Xb).reshape(-1, 4, 3)
        pts = self.linkage_points(Xb).reshape(-1, 5, 3)
        leg = pts[:, 2] - pts[:, 1]
        det1 = d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]
        det2 = np.einsum("nc,nc->n", np.cross(d[:, 2], d[:, 3]), leg)
        return det1, det2

    def _igm_message(self, Xb: F64, q: F64, why: NDArray[np.int_], k: int) -> str:
        codes = why[k]
        level = ("level I", "level I", "level II", "level II")
        if codes[0] == 1:
            gap = self._h0 - Xb[k, 2]
            return (
                f"the leg C1C2 (λ = {self.lam} m) cannot span the gap g = {gap:.4f} m between "
                f"its ends at z = {Xb[k, 2]:.4f} m (2.86): |g| must be < λ, i.e. z in "
                f"({self._h0 - self.lam:.4f}, {self._h0 + self.lam:.4f}) m"
            )
        for i in range(4):
            if codes[i] == 2:
                which = "B_1" if i < 2 else "B_2"
                return (
                    f"chain {i + 1} ({level[i]}) cannot close: {which} is out of reach of arm "
                    f"L_{i + 1} = {self.L[i]} m with forearm l_{i + 1} = {self.l[i]} m (Δ < 0, "
                    "(2.85))"
                )
        for i in (0, 2):
            if codes[i] == 3:
                what = "level I's forearms" if i == 0 else "level II's forearms and the leg"
                return (
                    f"{level[i]} would be in another assembly, beyond the parallel singularity "
                    f"where {what} align: not a pose of this robot"
                )
        return "ok"  # pragma: no cover

    def igm_report(self, X: ArrayLike) -> IgmReport:
        """Solve the IGM for every sample and chain and report reachability; never raises on reach.

        Args:
            X: poses (x, y, z, θ) [m, rad], shape (4,) or (n, 4), base frame.

        Returns:
            IgmReport, arrays (n, 4): q (NaN where unreachable), reachable (the chain closes, the
            leg spans its gap and the level is in the robot's assembly), within_limits,
            discriminant Δ_i/(I_i² + J_i²) = sin² of the angle between arm and PB (< 0:
            unreachable).
        """
        Xb, _ = _as_batch(X, "pose")
        _check_finite(Xb, "pose")
        q, why, disc = self._igm(Xb)
        reachable = why == 0
        within = reachable & (q >= self.q_min) & (q <= self.q_max)
        return IgmReport(q=q, reachable=reachable, within_limits=within, discriminant=disc)

    def joints_from_pose(self, X: ArrayLike, *, check_limits: bool = True) -> F64:
        """IGM (2.84)–(2.90): joint angles [rad] for poses X (x, y, z, θ) [m, rad], base frame.

        Args:
            X: shape (4,) or (n, 4); any θ (no wrapping: θ and θ + 2π give the same joints).
            check_limits: also require every joint inside the configured position limits.

        Returns:
            q, same leading shape as X, in (q_c − π, q_c + π] around the joint limits' centre.

        Raises:
            KinematicsError: wrong shape, non-finite input, a pose the leg or a chain cannot
                reach or in another assembly, or (with ``check_limits``) a joint outside its
                limits; names the sample, the level and chain, and why.
        """
        Xb, single = _as_batch(X, "pose")
        _check_finite(Xb, "pose")
        q, why, _ = self._igm(Xb)
        if np.any(why):
            k = int(np.argmax(np.any(why > 0, axis=1)))
            raise KinematicsError(
                f"pose {np.round(Xb[k], 6).tolist()} (sample {k}) is unreachable: "
                + self._igm_message(Xb, q, why, k)
            )
        if check_limits:
            out = (q < self.q_min) | (q > self.q_max)
            if np.any(out):
                k, i = np.argwhere(out)[0]
                raise KinematicsError(
                    f"pose {np.round(Xb[k], 6).tolist()} (sample {k}) needs joint_{i + 1} = "
                    f"{math.degrees(q[k, i]):.3f} deg, outside the limits "
                    f"[{math.degrees(self.q_min):.1f}, {math.degrees(self.q_max):.1f}] deg"
                )
        return q[0] if single else q

    # ---- velocity model ------------------------------------------------------------------------

    def _terms(self, Xb: F64, qb: F64) -> tuple[F64, F64, F64, F64, F64, F64, F64, F64]:
        """Chain vectors for the velocity and acceleration models, one pass.

        Returns d = A − B (n, 4, 3), ∂A/∂q (n, 4, 3), ∂²A/∂q² (n, 4, 3), J_x (n, 4, 4),
        g, α (n,), u = (cos θ, sin θ), u' = (−sin θ, cos θ) (n, 2).
        """
        if qb.shape != Xb.shape:
            raise KinematicsError(f"pose shape {Xb.shape} and joints shape {qb.shape} differ")
        gap, a2, c, s = self._leg(Xb)
        if np.any(a2 <= 0.0):
            k = int(np.argmax(a2 <= 0.0))
            raise KinematicsError(
                f"pose {Xb[k].tolist()}: the leg (λ = {self.lam} m) cannot span the gap "
                f"g = {gap[k]:.4f} m, or is vertical (2.86)"
            )
        alpha = np.sqrt(a2)
        A = self.arm_points(qb)
        B = self.plate_points(Xb)
        d = A - B
        cq, sq = np.cos(qb), np.sin(qb)
        dA = np.zeros_like(d)
        dA[..., 0] = -self.L * sq
        dA[..., 1] = self.L * cq
        ddA = np.zeros_like(d)
        ddA[..., 0] = -self.L * cq
        ddA[..., 1] = -self.L * sq
        u = np.stack([c, s], axis=1)
        up = np.stack([-s, c], axis=1)
        Jx = np.zeros((Xb.shape[0], 4, 4))
        # Level I: ∂B_1/∂(x, y) = I, ∂B_1/∂z = −(g/α) u, ∂B_1/∂θ = −α u'   ((2.86), (2.89))
        d1 = d[:, :2, :2]
        Jx[:, :2, :2] = d1
        Jx[:, :2, 2] = -(gap / alpha)[:, None] * np.einsum("nic,nc->ni", d1, u)
        Jx[:, :2, 3] = -alpha[:, None] * np.einsum("nic,nc->ni", d1, up)
        # Level II: B_2 = (x, y, z + δ_B2D)
        Jx[:, 2:, :3] = d[:, 2:]
        return d, dA, ddA, Jx, gap, alpha, u, up

    def jacobians(self, X: ArrayLike, q: ArrayLike) -> tuple[F64, F64]:
        """J_x and J_q of J_x Ẋ = J_q q̇ (2.116), written chain by chain.

        Args:
            X: poses, shape (4,) or (n, 4); q: matching joints, same shape.

        Returns:
            (J_x, J_q), each (4, 4) or (n, 4, 4); rows are chains; J_q is diagonal.
        """
        Xb, single = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        _check_finite(Xb, "pose")
        _check_finite(qb, "joints")
        d, dA, _, Jx, *_ = self._terms(Xb, qb)
        Jq = np.zeros_like(Jx)
        idx = np.arange(4)
        Jq[:, idx, idx] = np.einsum("nic,nic->ni", d, dA)
        return (Jx[0], Jq[0]) if single else (Jx, Jq)

    def pose_velocity(self, X: ArrayLike, q: ArrayLike, qd: ArrayLike) -> F64:
        """Ẋ = J q̇ [m/s, rad/s] from joint speeds q̇ [rad/s]; shape like X."""
        Xb, _ = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        qdb, single = _as_batch(qd, "joint velocity")
        d, dA, _, Jx, *_ = self._terms(Xb, qb)
        jq = np.einsum("nic,nic->ni", d, dA)
        out = np.linalg.solve(Jx, (jq * qdb)[..., None])[..., 0]
        return out[0] if single else out

    def joint_velocity(self, X: ArrayLike, q: ArrayLike, Xd: ArrayLike) -> F64:
        """q̇ = J_q⁻¹ J_x Ẋ [rad/s] from the pose velocity Ẋ [m/s, rad/s]; shape like X."""
        Xb, _ = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        Xdb, single = _as_batch(Xd, "pose velocity")
        d, dA, _, Jx, *_ = self._terms(Xb, qb)
        jq = np.einsum("nic,nic->ni", d, dA)
        out: F64 = np.einsum("nij,nj->ni", Jx, Xdb) / jq
        return out[0] if single else out

    def _accel_term(
        self, Xb: F64, qb: F64, Xdb: F64, qdb: F64 | None
    ) -> tuple[F64, F64, F64, F64]:
        """J_x, diag J_q, c of the second-order closure J_q q̈ − J_x Ẍ + c = 0, and q̇.

        Differentiating d_i·ḋ_i = 0: c_i = ‖ḋ_i‖² + d_i·(A_i'' q̇_i² − B_i''(Ẋ, Ẋ)), with
        B_2'' = 0 and, from B_1 = (x, y) − α(z) u(θ) (2.89), α' = g/α, α'' = −λ²/α³:
        B_1'' = (λ² ż²/α³ + α θ̇²) u − 2 (g/α) ż θ̇ u'. With ``qdb`` None, q̇ = J_q⁻¹ J_x Ẋ.
        """
        d, dA, ddA, Jx, gap, alpha, u, up = self._terms(Xb, qb)
        jq = np.einsum("nic,nic->ni", d, dA)
        if qdb is None:
            qdb = np.einsum("nij,nj->ni", Jx, Xdb) / jq
        zd, td = Xdb[:, 2], Xdb[:, 3]
        # Ḃ_i = ∂B_i/∂X Ẋ; level I planar (z-component 0)
        Bd = np.zeros((Xb.shape[0], 4, 3))
        vb1 = Xdb[:, :2] - ((gap / alpha) * zd)[:, None] * u - (alpha * td)[:, None] * up
        Bd[:, :2, :2] = vb1[:, None, :]
        Bd[:, 2:] = Xdb[:, None, :3]
        dd = dA * qdb[..., None] - Bd
        B1pp = ((self._lam2 * zd**2 / alpha**3 + alpha * td**2)[:, None] * u) - (
            (2.0 * gap / alpha * zd * td)[:, None] * up
        )
        Bpp = np.zeros_like(Bd)
        Bpp[:, :2, :2] = B1pp[:, None, :]
        second = ddA * (qdb**2)[..., None] - Bpp
        c = np.einsum("nic,nic->ni", dd, dd) + np.einsum("nic,nic->ni", d, second)
        return Jx, jq, c, qdb

    def level_margins(self, X: ArrayLike, q: ArrayLike) -> Dual4Margins:
        """Serial and parallel singularity margins of each level (``Dual4Margins``), in [0, 1].

        Args:
            X: poses, shape (4,) or (n, 4); q: matching joints. Fields are (n,) or scalars.
        """
        Xb, single = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        d, dA, _, _, _, alpha, _, _ = self._terms(Xb, qb)
        jq = np.abs(np.einsum("nic,nic->ni", d, dA)) / (self.L * self.l)
        det1, det2 = self._assembly_dets(Xb, qb)
        m = Dual4Margins(
            serial_1=np.min(jq[:, :2], axis=1),
            serial_2=np.min(jq[:, 2:], axis=1),
            parallel_1=np.abs(det1) / (self.l[0] * self.l[1]),
            parallel_2=np.abs(det2) / (self.l[2] * self.l[3] * self.lam),
            leg=alpha / self.lam,
        )
        if single:  # scalars for one pose, as ``singularity.singularity_margins``
            return Dual4Margins(*(getattr(m, f.name)[0] for f in fields(Dual4Margins)))
        return m

    def singularity_margins(self, X: ArrayLike, q: ArrayLike) -> SingularityMargins:
        """The stack's margins (``model.singularity.SingularityMargins``), in [0, 1].

        serial, parallel: the smallest of ``level_margins``' serial and parallel margins (the
        vertical leg counts as parallel); internal: 1 (Fig. 2.21 gives no parallelogram bar
        spacing, so the internal singularities of §2.2.3 are not modelled); condition: of
        J = J_x⁻¹ J_q with rows of J_x scaled by 1/l_i, its θ column by 1/λ, rows of J_q by
        1/(L_i l_i).
        """
        Xb, single = _as_batch(X, "pose")
        qb, _ = _as_batch(q, "joints")
        _check_finite(Xb, "pose")
        _check_finite(qb, "joints")
        m = self.level_margins(Xb, qb)
        Jx, Jq = self.jacobians(Xb, qb)
        Jxs = Jx / self.l[:, None] * np.array([1.0, 1.0, 1.0, 1.0 / self.lam])
        with np.errstate(divide="ignore"):
            Js = np.linalg.solve(Jxs, Jq / (self.L * self.l)[:, None])
            sv = np.linalg.svd(Js, compute_uv=False)
            condition = sv[:, 0] / sv[:, -1]
        out = SingularityMargins(m.serial, m.parallel, np.ones(Xb.shape[0]), condition)
        if single:
            first = [float(a[0]) for a in (out.serial, out.parallel, out.internal, condition)]
            return SingularityMargins(*first)  # type: ignore[arg-type]  # scalars for one pose
        return out

    # ---- DGM -----------------------------------------------------------------------------------

    def _dgm_core(self, qs: list[float], ref: float) -> tuple[float, float, float, float, float]:
        """Closed-form DGM of one sample: (x, y, z, θ, residual), θ nearest ``ref``.

        The steps of the module docstring in pure floats (at this size numpy's per-call
        overhead would dominate; this is the state node's hot path). Joints that are NaN or out
        of range fail the first test and are explained by ``_check_joint_range``.

        Raises:
            KinematicsError: the joints give no pose in the robot's assembly (says why).
        """
        q0, q1, q2, q3 = qs
        (xc, yc, L0, L1, L2, L3, k0, k1, k2, k3, zp3, zp4, zb, lam2, s1, s2, lo, hi, il1, il3,
         ilam, tol, db2d) = self._cs  # fmt: skip
        if not (lo <= q0 <= hi and lo <= q1 <= hi and lo <= q2 <= hi and lo <= q3 <= hi):
            self._check_joint_range(qs)
        c0, s0, c1, s1_ = _cos(q0), _sin(q0), _cos(q1), _sin(q1)
        c2, s2_, c3, s3 = _cos(q2), _sin(q2), _cos(q3), _sin(q3)
        # Level I (2.102): B_1 on the circles (A_1, l_1), (A_2, l_2), side s_I of A_1A_2.
        a1x = xc + L0 * c0
        a1y = yc + L0 * s0
        a2x = xc + L1 * c1
        a2y = yc + L1 * s1_
        ux = a2x - a1x
        uy = a2y - a1y
        dd = ux * ux + uy * uy
        if dd < 1e-24:
            raise self._dgm_error(qs, _LEVEL1)
        f = 0.5 + 0.5 * (k0 - k1) / dd  # foot of B_1 on A_1A_2, as a fraction of ‖A_1A_2‖
        h2 = k0 / dd - f * f
        if h2 <= 0.0:
            raise self._dgm_error(qs, _LEVEL1)
        h = s1 * _sqrt(h2)
        b1x = a1x + f * ux - h * uy
        b1y = a1y + f * uy + h * ux
        # Working mode: sign J_q[i, i] = (A_i − B_1)·∂A_i/∂q_i = σ_i.
        d0x, d0y, d1x, d1y = a1x - b1x, a1y - b1y, a2x - b1x, a2y - b1y
        if d0y * c0 - d0x * s0 <= MODE_MARGIN or d1y * c1 - d1x * s1_ >= -MODE_MARGIN:
            raise self._dgm_error(qs, _MODE1)
        # Level II + leg (2.97): B_2 on the spheres (A_3, l_3), (A_4, l_4), (B_1', λ):
        # trilateration in the frame p_1 = A_3, e_x ∥ A_4 − A_3, e_y in the plane of the centres.
        p1x = xc + L2 * c2
        p1y = yc + L2 * s2_
        p2x = xc + L3 * c3
        p2y = yc + L3 * s3
        ex = p2x - p1x
        ey = p2y - p1y
        ez = zp4 - zp3
        d2 = ex * ex + ey * ey + ez * ez
        vx = b1x - p1x
        vy = b1y - p1y
        vz = zb - zp3
        if d2 < 1e-24:
            raise self._dgm_error(qs, _LEVEL2)
        i_ = (ex * vx + ey * vy + ez * vz) / d2  # (p_3 − p_1)·e_x / d
        wx = vx - i_ * ex  # the part of p_3 − p_1 normal to e_x (= j e_y)
        wy = vy - i_ * ey
        wz = vz - i_ * ez
        j2 = wx * wx + wy * wy + wz * wz
        if j2 < 1e-24:
            raise self._dgm_error(qs, _LEVEL2)
        xx = 0.5 + 0.5 * (k2 - k3) / d2  # B_2 along e_x, per unit d
        yy = (0.5 * (k2 - lam2 + i_ * i_ * d2 + j2) - i_ * xx * d2) / j2  # along e_y, per unit j
        zz2 = k2 - xx * xx * d2 - yy * yy * j2
        if zz2 <= 0.0:
            raise self._dgm_error(qs, _LEVEL2)
        zf = s2 * _sqrt(zz2 / (d2 * j2))  # along e_z = e_x × e_y, per unit d j
        b2x = p1x + xx * ex + yy * wx + zf * (ey * wz - ez * wy)
        b2y = p1y + xx * ey + yy * wy + zf * (ez * wx - ex * wz)
        b2z = zp3 + xx * ez + yy * wz + zf * (ex * wy - ey * wx)
        d3x, d3y, d3z = p2x - b2x, p2y - b2y, zp4 - b2z
        if (p1y - b2y) * c2 - (
            p1x - b2x
        ) * s2_ <= MODE_MARGIN or d3y * c3 - d3x * s3 >= -MODE_MARGIN:
            raise self._dgm_error(qs, _MODE2)
        lx = b2x - b1x
        ly = b2y - b1y
        a2 = lx * lx + ly * ly
        if a2 < MIN_ALPHA * MIN_ALPHA:
            raise self._dgm_error(qs, _VERTICAL)
        # Closure residuals |‖v‖² − ℓ²| / 2ℓ ≈ |‖v‖ − ℓ| of chains 2, 4 and the leg. Chains 1
        # and 3 close by construction (B = A + components whose squares sum to l², rounding
        # only: ~1e-17 m); the others carry the errors of f, xx, yy where the construction is
        # ill-conditioned (arms nearly on top of each other, B_1' near the line A_3A_4).
        r = abs(d1x * d1x + d1y * d1y - k1) * il1
        r3 = abs(d3x * d3x + d3y * d3y + d3z * d3z - k3) * il3
        r4 = abs(a2 + (zb - b2z) * (zb - b2z) - lam2) * ilam
        if r3 > r:
            r = r3
        if r4 > r:
            r = r4
        if not r <= tol:
            raise self._dgm_error(qs, _RESIDUAL, f" ({r:.3g} m)")
        t = _atan2(ly, lx)
        t += TWO_PI * _floor((ref - t) / TWO_PI + 0.5)  # the turn count from ``ref``
        return b2x, b2y, b2z - db2d, t, r

    def _dgm_error(self, q: ArrayLike, code: int, extra: str = "") -> KinematicsError:
        qq = np.asarray(q, dtype=float).tolist()
        return KinematicsError(
            f"DGM: no pose for joints {qq} rad: {_WHY[code]}{extra}; the joints are not a "
            "configuration of this robot (encoder fault, wrong joint order or offsets?)"
        )

    def _check_joint_range(self, qs: list[float]) -> None:
        """Measured joints must be finite and within the joint limits widened by
        ``joint_margin``: the closure sees q only modulo 2π, so a joint a turn off (or corrupt)
        is an error, not the pose of another angle."""
        if not all(map(math.isfinite, qs)):
            raise KinematicsError(f"joints {qs}: non-finite value")
        lo, hi = self._joint_lo, self._joint_hi
        for i, v in enumerate(qs):
            if not lo <= v <= hi:
                raise KinematicsError(
                    f"DGM: joint_{i + 1} = {v:.6g} rad is outside its mechanical range "
                    f"[{lo:.3f}, {hi:.3f}] rad (joint limits ± {self.joint_margin} rad): "
                    "encoder fault, a wrapped or unreferenced encoder, or wrong offsets?"
                )

    def _seed_theta(self, seed: Any) -> float:
        """θ of one seed pose (4,), which must be finite in full: only θ is read, but a seed
        with a non-finite x, y or z is a caller's bug (a corrupt pose), refused as the Par4's
        and the Héli4's DGM refuse it."""
        return _four(seed, "seed")[3]

    def dgm_one(self, q: ArrayLike, seed: ArrayLike) -> DgmResult:
        """DGM for one sample, closed form; the seed gives only θ's turn count.

        The result is the robot's assembly (s_I, s_II of the home pose) in the IGM's working
        mode, with the θ nearest the seed's θ (tracking: θ stays continuous while the leg turns
        by less than π between calls). ``iterations`` is 0 (nothing iterates), ``residual`` the
        closure residual [m].

        Raises:
            KinematicsError: wrong length, non-finite values, joints outside their mechanical
                range, or no pose in the robot's assembly (says which level and why).
        """
        qs = _four(q, "joints")
        x, y, z, t, r = self._dgm_core(qs, self._seed_theta(seed))
        return DgmResult(np.array([x, y, z, t]), 0, r)

    def dgm_cold(self, q: ArrayLike) -> DgmResult:
        """DGM for one sample without a seed: θ in (θ_c − π, θ_c + π] around the workspace's θ
        centre θ_c (the turn count is unknown: a restart, a jump or a reset)."""
        x, y, z, t, r = self._dgm_core(_four(q, "joints"), self._theta_centre)
        return DgmResult(np.array([x, y, z, t]), 0, r)

    def _dgm_vec(self, qb: F64, ref: F64) -> tuple[F64, NDArray[np.int_], F64]:
        """Closed-form DGM of a batch (the same steps as ``_dgm_core``): poses (n, 4), a
        failure code per sample (0: ok) and the closure residual (n,); never raises."""
        n = qb.shape[0]
        code = np.zeros(n, dtype=int)
        finite = np.all(np.isfinite(qb), axis=1)
        code[~finite] = _NONFINITE
        q = np.where(finite[:, None], qb, 0.0)
        c, s = np.cos(q), np.sin(q)
        Ax = self._xc + self.L * c
        Ay = self._yc + self.L * s
        k0, k1, k2, k3 = self._l2f
        with np.errstate(divide="ignore", invalid="ignore"):
            # level I
            ux, uy = Ax[:, 1] - Ax[:, 0], Ay[:, 1] - Ay[:, 0]
            dd = ux * ux + uy * uy
            f = 0.5 + 0.5 * (k0 - k1) / dd
            h2 = k0 / dd - f * f
            bad = ~(h2 > 0.0) | ~(dd >= 1e-24)
            code[(code == 0) & bad] = _LEVEL1
            h = self._s1 * np.sqrt(np.where(bad, 0.0, h2))
            b1x = Ax[:, 0] + f * ux - h * uy
            b1y = Ay[:, 0] + f * uy + h * ux
            jq0 = (Ay[:, 0] - b1y) * c[:, 0] - (Ax[:, 0] - b1x) * s[:, 0]
            jq1 = (Ay[:, 1] - b1y) * c[:, 1] - (Ax[:, 1] - b1x) * s[:, 1]
            code[(code == 0) & ((jq0 <= MODE_MARGIN) | (jq1 >= -MODE_MARGIN))] = _MODE1
            # level II + leg
            zp3, zp4 = self._zp[2], self._zp[3]
            p1x, p1y = Ax[:, 2], Ay[:, 2]
            ex, ey, ez = Ax[:, 3] - p1x, Ay[:, 3] - p1y, zp4 - zp3
            d2 = ex * ex + ey * ey + ez * ez
            vx, vy, vz = b1x - p1x, b1y - p1y, self._zb - zp3
            i_ = (ex * vx + ey * vy + ez * vz) / d2
            wx, wy, wz = vx - i_ * ex, vy - i_ * ey, vz - i_ * ez
            j2 = wx * wx + wy * wy + wz * wz
            xx = 0.5 + 0.5 * (k2 - k3) / d2
            yy = 0.5 * (k2 - self._lam2 + i_ * i_ * d2 + j2) / j2 - i_ * xx * d2 / j2
            zz2 = k2 - xx * xx * d2 - yy * yy * j2
            bad = ~(zz2 > 0.0) | ~(d2 >= 1e-24) | ~(j2 >= 1e-24)
            code[(code == 0) & bad] = _LEVEL2
            zf = self._s2 * np.sqrt(np.where(bad, 0.0, zz2 / (d2 * j2)))
            b2x = p1x + xx * ex + yy * wx + zf * (ey * wz - ez * wy)
            b2y = p1y + xx * ey + yy * wy + zf * (ez * wx - ex * wz)
            b2z = zp3 + xx * ez + yy * wz + zf * (ex * wy - ey * wx)
            jq2 = (p1y - b2y) * c[:, 2] - (p1x - b2x) * s[:, 2]
            jq3 = (Ay[:, 3] - b2y) * c[:, 3] - (Ax[:, 3] - b2x) * s[:, 3]
            code[(code == 0) & ((jq2 <= MODE_MARGIN) | (jq3 >= -MODE_MARGIN))] = _MODE2
            lx, ly = b2x - b1x, b2y - b1y
            code[(code == 0) & (lx * lx + ly * ly < MIN_ALPHA * MIN_ALPHA)] = _VERTICAL
            r = np.max(
                np.stack(
                    [
                        np.abs((Ax[:, 0] - b1x) ** 2 + (Ay[:, 0] - b1y) ** 2 - k0)
                        * self._inv2l[0],
                        np.abs((Ax[:, 1] - b1x) ** 2 + (Ay[:, 1] - b1y) ** 2 - k1)
                        * self._inv2l[1],
                        np.abs((p1x - b2x) ** 2 + (p1y - b2y) ** 2 + (zp3 - b2z) ** 2 - k2)
                        * self._inv2l[2],
                        np.abs(
                            (Ax[:, 3] - b2x) ** 2 + (Ay[:, 3] - b2y) ** 2 + (zp4 - b2z) ** 2 - k3
                        )
                        * self._inv2l[3],
                        np.abs(lx * lx + ly * ly + (self._zb - b2z) ** 2 - self._lam2)
                        * self._inv2l[4],
                    ]
                ),
                axis=0,
            )
        code[(code == 0) & ~(r <= self.dgm_tolerance)] = _RESIDUAL
        t = np.arctan2(ly, lx)
        t += TWO_PI * np.floor((ref - t) / TWO_PI + 0.5)
        X = np.column_stack([b2x, b2y, b2z - self._db2d, t])
        X[code > 0] = np.nan
        return X, code, r

    def pose_from_joints(self, q: ArrayLike, seed: ArrayLike | None = None) -> F64:
        """DGM (2.91)–(2.109), closed form: pose X (x, y, z, θ) [m, rad] for joints q [rad].

        Args:
            q: shape (4,) or (n, 4).
            seed: pose(s), shape (4,) or like q, finite: only its θ is read, for the turn count
                (the θ nearest the seed's); default: θ around the workspace's θ centre.

        Raises:
            KinematicsError: bad shape, non-finite input, joints outside their mechanical range,
                or no pose in the robot's assembly (names the sample and why).
        """
        if type(q) is np.ndarray and q.shape == (4,) and q.dtype is _F64:  # the scalar fast path
            qs = q.tolist()
            ref = self._theta_centre if seed is None else self._seed_theta(seed)
            x, y, z, t, _ = self._dgm_core(qs, ref)
            return np.array([x, y, z, t])
        qb, single = _as_batch(q, "joints")
        _check_finite(qb, "joints")
        if single:
            return self.pose_from_joints(qb[0], seed)
        n = qb.shape[0]
        if seed is None:
            refs = np.full(n, self._theta_centre)
        else:
            sb, _ = _as_batch(seed, "seed")
            _check_finite(sb, "seed")  # only θ is read, but a corrupt seed is a caller's bug
            if sb.shape[0] not in (1, n):
                raise KinematicsError(f"seed: shape {sb.shape} for {n} joint vectors")
            refs = np.broadcast_to(sb[:, 3], (n,))
        lo, hi = self.joint_range
        out = np.any((qb < lo) | (qb > hi), axis=1)
        if np.any(out):
            k = int(np.argmax(out))
            raise KinematicsError(
                f"DGM: sample {k}, joints {qb[k].tolist()} rad: outside the joints' mechanical "
                f"range (joint limits ± {self.joint_margin} rad)"
            )
        X, code, _ = self._dgm_vec(qb, refs)
        if np.any(code):
            k = int(np.argmax(code > 0))
            raise KinematicsError(
                f"DGM: no pose in the robot's assembly for {int(np.count_nonzero(code))} of {n} "
                f"samples (first: sample {k}, joints {qb[k].tolist()} rad: {_WHY[int(code[k])]})"
            )
        return X

    def assemble(self, q: ArrayLike) -> tuple[F64, NDArray[np.bool_]]:
        """Robust DGM for checking joint vectors: poses (n, 4) and a mask of the assembled ones.

        A sample is assembled when the closed form gives a pose in the robot's assembly and
        working mode; θ is taken around the workspace's θ centre and must lie in the workspace's
        θ range. Never raises for non-finite or impossible joints: they are simply not assembled.
        """
        qb, _ = _as_batch(q, "joints")
        X, code, _ = self._dgm_vec(qb, np.full(qb.shape[0], self._theta_centre))
        ws = self.config.workspace
        ok = code == 0
        ok &= (X[:, 3] >= ws.theta_min - 1e-9) & (X[:, 3] <= ws.theta_max + 1e-9)
        return X, ok

    def closure_residual(self, X: ArrayLike, q: ArrayLike) -> F64:
        """max_i |‖A_i − B_i‖ − l_i| [m] per sample: how far (X, q) is from closing the chains
        (the leg closes by construction of B_1 from X, (2.86))."""
        A = self.arm_points(q)
        B = self.plate_points(X)
        r: F64 = np.max(np.abs(np.linalg.norm(A - B, axis=-1) - self.l), axis=-1)
        return r


def _time_dgm(kin: Any, config: RobotConfig) -> list[float]:  # pragma: no cover
    """Per-call times of ``kin``'s DGM on 1000 random workspace poses: one sample cold, seeded
    0.1 mm / 0.1 mrad off (tracking: the Par4 then needs 2 Newton iterations), ``dgm_one``
    seeded [µs]; a batch of 1000 cold, seeded [ms]."""
    import timeit

    from par4_driver.model.workspace import random_workspace_poses

    X = random_workspace_poses(config, 1000, 1)
    q = kin.joints_from_pose(X)
    S = X + 1e-4
    qs, ss = list(q[:200]), list(S[:200])

    def per_call(fn: Any, calls: int) -> float:
        return min(timeit.repeat(fn, number=5, repeat=7)) / (5 * calls)

    return [
        per_call(lambda: [kin.pose_from_joints(a) for a in qs], 200) * 1e6,
        per_call(lambda: [kin.pose_from_joints(a, b) for a, b in zip(qs, ss, strict=True)], 200)
        * 1e6,
        per_call(lambda: [kin.dgm_one(a, b) for a, b in zip(qs, ss, strict=True)], 200) * 1e6,
        per_call(lambda: kin.pose_from_joints(q), 1) * 1e3,
        per_call(lambda: kin.pose_from_joints(q, S), 1) * 1e3,
    ]


def _benchmark() -> None:  # pragma: no cover - a measurement, run by hand
    """Time this closed-form DGM against the Par4's Newton DGM (``Kinematics``) on this machine
    and print the table. Run: ``tools/run python -m par4_driver.model.dual4``."""
    from par4_driver.model.config import load_robot_config
    from par4_driver.model.kinematics import Kinematics

    par4_config = load_robot_config()
    dual4 = Dual4Kinematics(dual4_config())
    rows = {
        "par4": _time_dgm(Kinematics(par4_config), par4_config),
        "dual4": _time_dgm(dual4, dual4.config),
    }
    rows["ratio"] = [a / b for a, b in zip(rows["par4"], rows["dual4"], strict=True)]
    heads = ("1, cold [µs]", "1, seeded [µs]", "dgm_one [µs]", "1000, cold [ms]", "1000, seeded")
    print(f"{'pose_from_joints':16}" + "".join(f"{h:>17}" for h in heads))
    for name, t in rows.items():
        print(f"{name:16}" + "".join(f"{v:17.3f}" for v in t))


if __name__ == "__main__":  # pragma: no cover
    _benchmark()
