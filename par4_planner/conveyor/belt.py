"""The conveyor belt as the planner knows it: position, velocity and their age (ROS-free).

The belt reports its travel ``position`` [m] along a fixed unit ``direction`` in ``par4_base``
(``conveyor/state``), measured at a stamp. An encoder that counts in a fixed-width register
rolls over: ``rollover`` [m] (0 = none) is the travel after which the reported position wraps
to 0; it is unwrapped here into a continuous travel. The velocity is the encoder's reported
one when it has one, else a least-squares slope over a sliding window of measurements (the
slope's standard error is the uncertainty).

An object seen at capture time t_c with the belt at b(t_c) is at
    p(t) = p(t_c) + direction · (b(t) − b(t_c))
at any later t (latency compensation); ``BeltEstimator.travel(t)`` gives b(t) by extrapolating
the newest measurement with the belt's velocity.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from par4_driver.errors import Par4Error

__all__ = ["BeltConfig", "BeltEstimator", "BeltUnusableError"]


class BeltUnusableError(Par4Error):
    """No pick may be planned on the belt state now (the message says why)."""


@dataclass(frozen=True, slots=True)
class BeltConfig:
    """How belt measurements are read and when they are trusted. SI units.

    Attributes:
        direction: unit vector of belt motion in par4_base [-] (normalised here).
        rollover: reported position wraps to 0 after this travel [m] (0 = never).
        max_age: a belt state older than this is not planned on [s].
        window: velocity filter length [s] (least-squares slope over it).
        min_speed: below this speed [m/s] the belt counts as stopped.
        max_speed: a measured speed above this is refused as implausible [m/s].
    """

    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    rollover: float = 0.0
    max_age: float = 0.1
    window: float = 0.2
    min_speed: float = 1e-3
    max_speed: float = 5.0

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=float)
        n = float(np.linalg.norm(d))
        if d.shape != (3,) or not np.all(np.isfinite(d)) or n < 1e-9:
            raise ValueError(f"belt direction {self.direction} must be a non-zero 3-vector")
        if abs(d[2]) > 1e-6 * n:
            raise ValueError(f"belt direction {self.direction} must be horizontal (z = 0)")
        object.__setattr__(self, "direction", tuple(float(x) for x in d / n))
        for name in ("rollover", "max_age", "window", "min_speed", "max_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"belt {name} = {v} must be finite and >= 0")
        if self.max_age <= 0 or self.window <= 0:
            raise ValueError("belt max_age and window must be > 0")


@dataclass(frozen=True, slots=True)
class BeltSample:
    """One belt measurement after unwrapping: stamp [s], travel [m], reported velocity [m/s]."""

    stamp: float
    travel: float
    velocity: float
    running: bool


class BeltEstimator:
    """Unwraps, filters and extrapolates the belt travel (times in seconds, ROS clock)."""

    def __init__(self, config: BeltConfig = BeltConfig()) -> None:
        self.config = config
        self.direction = np.asarray(config.direction)
        self.samples: deque[BeltSample] = deque()
        self._raw_last: float | None = None
        self._offset = 0.0  # rollovers unwrapped so far [m]
        self.rejected = 0
        self._slope_key: tuple[int, float] | None = None
        self._slope_value = (math.nan, math.inf)

    # ---- measurements ------------------------------------------------------------------

    def update(self, stamp: float, position: float, velocity: float, running: bool) -> None:
        """Add a measurement (``conveyor/state``). Raises ValueError for a bad one (kept out)."""
        if not (math.isfinite(stamp) and math.isfinite(position)):
            self.rejected += 1
            raise ValueError(f"belt state stamp {stamp} / position {position} must be finite")
        if not math.isfinite(velocity):
            velocity = float("nan")  # a belt without a velocity field: the filter gives it
        if self.samples and stamp <= self.samples[-1].stamp:
            self.rejected += 1
            raise ValueError(
                f"belt state at {stamp:.6f} s is not newer than the last one "
                f"({self.samples[-1].stamp:.6f} s): out of order, ignored"
            )
        roll = self.config.rollover
        if roll > 0 and self._raw_last is not None:
            jump = position - self._raw_last
            if jump < -0.5 * roll:
                self._offset += roll
            elif jump > 0.5 * roll:
                self._offset -= roll  # a belt running backwards through the wrap
        self._raw_last = position
        self.samples.append(BeltSample(stamp, position + self._offset, velocity, bool(running)))
        while len(self.samples) > 2 and stamp - self.samples[0].stamp > self.config.window:
            self.samples.popleft()

    # ---- estimates ---------------------------------------------------------------------

    @property
    def last(self) -> BeltSample | None:
        return self.samples[-1] if self.samples else None

    def velocity(self) -> tuple[float, float]:
        """Belt speed along ``direction`` and its standard error [m/s]: the encoder's own
        velocity when it reports one (a least-squares slope lags a speed change by half its
        window: at a belt start the first object was predicted 30 mm short), else the slope
        over the window, with the slope's scatter as the error either way."""
        s = self.samples
        slope, sigma = self._slope()
        if s and math.isfinite(s[-1].velocity):
            return s[-1].velocity, sigma
        return slope, sigma

    def _slope(self) -> tuple[float, float]:
        s = self.samples
        key = (len(s), s[-1].stamp) if s else None
        if key is not None and key == self._slope_key:
            return self._slope_value  # unchanged since the last call (planning asks often)
        value = self._fit()
        self._slope_key, self._slope_value = key, value
        return value

    def _fit(self) -> tuple[float, float]:
        s = self.samples
        if len(s) >= 3:
            t = np.array([x.stamp for x in s])
            b = np.array([x.travel for x in s])
            t = t - t.mean()
            den = float(t @ t)
            if den > 0:
                slope = float(t @ (b - b.mean())) / den
                res = b - b.mean() - slope * t
                sigma = math.sqrt(float(res @ res) / max(len(s) - 2, 1) / den)
                return slope, sigma
        return float("nan"), float("inf")

    def age(self, now: float) -> float:
        """Seconds since the newest measurement (inf without any)."""
        return now - self.samples[-1].stamp if self.samples else math.inf

    def check(self, now: float) -> float:
        """The belt speed to plan with [m/s]; raises ``BeltUnusableError`` saying why not."""
        last = self.last
        if last is None:
            raise BeltUnusableError("no conveyor/state received yet")
        age = now - last.stamp
        if age > self.config.max_age:
            raise BeltUnusableError(
                f"belt state is {age * 1e3:.0f} ms old "
                f"(max_age {self.config.max_age * 1e3:.0f} ms)"
            )
        if not last.running:
            raise BeltUnusableError("the belt reports running = false")
        v, _ = self.velocity()
        if not math.isfinite(v):
            raise BeltUnusableError("belt velocity unknown (one measurement, no velocity)")
        if v < -self.config.min_speed:
            raise BeltUnusableError(f"the belt runs backwards ({v:.3f} m/s)")
        if v < self.config.min_speed:
            raise BeltUnusableError(f"the belt is stopped ({v:.4f} m/s)")
        if v > self.config.max_speed:
            raise BeltUnusableError(
                f"belt speed {v:.3f} m/s is above max_speed {self.config.max_speed} m/s"
            )
        return v

    def travel(self, t: float) -> float:
        """Belt travel at time ``t`` [m]: the newest measurement extrapolated with the filter."""
        last = self.last
        if last is None:
            raise BeltUnusableError("no conveyor/state received yet")
        v, _ = self.velocity()
        if not math.isfinite(v):
            v = 0.0
        return last.travel + v * (t - last.stamp)

    def unwrap(self, position: float) -> float:
        """A reported position (e.g. latched in a detection) as a continuous travel [m]: the
        unwrapped value nearest the current travel."""
        roll = self.config.rollover
        last = self.last
        if roll <= 0 or last is None:
            return position
        k = round((last.travel - position) / roll)
        return position + k * roll
