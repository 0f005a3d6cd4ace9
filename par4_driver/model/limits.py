"""The joint limits a motion is held to: one type for validation, Ruckig moves and the planner.

``JointLimitSet`` is what the robot can do at its joints, the same for the four joints: the
configured joint limits (``config.JointLimits``, the robot file's ``joint_limits`` section)
capped by the drives' ratings (``config.Drives``: speed, peak torque), with an optional jerk
bound. Users:

- the driver's goal validation (``control.validation.MotionChecker``: position, velocity,
  acceleration of the interpolated motion, model torque);
- Ruckig joint moves (``control.moves.joint_move`` / ``stop_move``: velocity, acceleration,
  jerk; the controller's stop and home limits are ``ControllerParams.stop_limits`` /
  ``home_limits``);
- the planner's limit check (``par4_planner.motion.limits.check_limits``) and its time-optimal
  law (``par4_planner.motion.topp.ToppLimits.joints``: velocity, acceleration, torque).

A bound that does not apply is ``math.inf`` (a stop move has no position bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from par4_driver.errors import ConfigError
from par4_driver.model.config import RobotConfig

__all__ = ["JointLimitSet"]


@dataclass(frozen=True, slots=True)
class JointLimitSet:
    """Joint limits, the same for every joint; ``math.inf``: not bounded.

    Attributes:
        position_min, position_max: joint angle range [rad].
        velocity: |q̇| bound [rad/s].
        acceleration: |q̈| bound [rad/s²].
        torque: |τ| bound at the arm (after the gear) [N·m].
        jerk: |q⃛| bound [rad/s³] (Ruckig moves).

    Raises:
        ConfigError: a NaN, ``position_min >= position_max``, or a bound <= 0.
    """

    position_min: float = -math.inf
    position_max: float = math.inf
    velocity: float = math.inf
    acceleration: float = math.inf
    torque: float = math.inf
    jerk: float = math.inf

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v):
                raise ConfigError(f"joint limit {f.name} = {v!r}: must be a number")
        if not self.position_min < self.position_max:
            raise ConfigError(
                f"joint limits: position_min = {self.position_min} rad must be < position_max "
                f"= {self.position_max} rad"
            )
        for name in ("velocity", "acceleration", "torque", "jerk"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"joint limit {name} = {getattr(self, name)!r}: must be > 0")

    @classmethod
    def from_config(
        cls, config: RobotConfig, *, torque: float | None = None, jerk: float = math.inf
    ) -> JointLimitSet:
        """The robot's joint limits: speed capped by the drives, torque their peak rating.

        Args:
            config: the robot.
            torque: a lower torque bound [N·m] (None: the drives' ``torque_peak``; a value
                above it does not raise it: the drive cannot give more).
            jerk: jerk bound [rad/s³] (the robot file has none).
        """
        jl, dr = config.joint_limits, config.drives
        return cls(
            jl.position_min,
            jl.position_max,
            min(jl.velocity_max, dr.speed_max),
            jl.acceleration_max,
            dr.torque_peak if torque is None else min(torque, dr.torque_peak),
            jerk,
        )

    @property
    def speed(self) -> float:
        """``velocity`` [rad/s] (the planner's name for it)."""
        return self.velocity
