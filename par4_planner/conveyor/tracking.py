"""Objects on the belt: detections checked, merged into tracks, predicted (ROS-free).

A detection gives an object's grasp point p_c at its image capture time t_c and, when the
camera latched it, the belt travel b_c at that instant (else the belt estimator's travel at
t_c). In belt coordinates the object sits at r = p_c − d·b_c (d: belt direction), which does
not change while it rides the belt; at any time t it is at p(t) = r + d·b(t). A track's r is the
mean over its recent detections (the detection noise averages out).

The same object seen in many frames is one track: matched by the tracker's id, or, when the
id is new (absent, or changed by the tracker), by distance in belt coordinates within
``merge_distance``. A track keeps the freshest detection (the newest capture) for its stamp,
yaw and class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from par4_driver.errors import Par4Error
from par4_planner.conveyor.belt import BeltEstimator

__all__ = ["Detection", "InvalidDetectionError", "Track", "Tracker", "TrackerConfig"]


class InvalidDetectionError(Par4Error):
    """A detection that cannot be used (the message names the field and the rule)."""


@dataclass(frozen=True, slots=True)
class Detection:
    """One object in one image (TrackedObject), SI units, par4_base.

    Attributes:
        id: the tracker's id ("" = none: matched by position).
        class_name: object class ("" = unknown).
        stamp: image capture time [s], ROS clock.
        position: grasp point (x, y, z) at ``stamp`` [m].
        yaw: object yaw about +z [rad].
        belt_position: belt position latched at capture [m] (NaN = not latched).
        confidence: [0, 1].
    """

    id: str
    class_name: str
    stamp: float
    position: tuple[float, float, float]
    yaw: float
    belt_position: float = math.nan
    confidence: float = 1.0

    def validate(self, now: float, frame_ok: bool = True, max_age: float = 2.0) -> None:
        """Raise ``InvalidDetectionError`` naming what is wrong (NaN, confidence, stamp, frame)."""
        if not frame_ok:
            raise InvalidDetectionError("the detection's frame is not par4_base")
        if len(self.position) != 3:
            raise InvalidDetectionError(f"position {self.position!r} must be (x, y, z)")
        for name, v in (
            ("position.x", self.position[0]),
            ("position.y", self.position[1]),
            ("position.z", self.position[2]),
            ("yaw", self.yaw),
            ("stamp", self.stamp),
        ):
            if not math.isfinite(v):
                raise InvalidDetectionError(f"{name} = {v} is not finite")
        if math.isinf(self.belt_position):
            raise InvalidDetectionError(f"belt_position = {self.belt_position} (NaN = unknown)")
        if not 0.0 <= self.confidence <= 1.0:
            raise InvalidDetectionError(f"confidence {self.confidence} is outside [0, 1]")
        if self.stamp > now + 0.05:
            raise InvalidDetectionError(
                f"capture stamp {self.stamp:.3f} s is {self.stamp - now:.3f} s in the future"
            )
        if now - self.stamp > max_age:
            raise InvalidDetectionError(
                f"capture stamp is {now - self.stamp:.2f} s old (max {max_age:.2f} s)"
            )


@dataclass(slots=True)
class Track:
    """An object followed across frames: belt coordinates of the freshest detection."""

    id: str
    detection: Detection
    r: np.ndarray  # belt-frame position (x, y, z) [m]: p(t) = r + d·b(t)
    first_seen: float  # [s] capture stamp of the first detection
    frames: int = 1
    aliases: set[str] = field(default_factory=set)
    samples: list[np.ndarray] = field(default_factory=list)  # belt-frame positions averaged

    def position(self, belt: BeltEstimator, t: float) -> np.ndarray:
        """Predicted grasp point at time ``t`` [m], par4_base."""
        return self.r + belt.direction * belt.travel(t)

    def along(self, belt: BeltEstimator, t: float) -> float:
        """Coordinate along the belt direction at ``t`` [m] (for the pick window)."""
        return float(self.position(belt, t) @ belt.direction)


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """merge_distance: detections closer than this in belt coordinates are one object [m];
    max_detection_age: older detections are refused [s]."""

    merge_distance: float = 0.02
    max_detection_age: float = 2.0


class Tracker:
    """Tracks by id and by position; ``update`` returns the tracks that are new."""

    #: detections averaged into a track's belt-frame position
    MEAN_OF = 20

    def __init__(self, belt: BeltEstimator, config: TrackerConfig = TrackerConfig()) -> None:
        self.belt = belt
        self.config = config
        self.tracks: dict[str, Track] = {}
        self._alias: dict[str, str] = {}  # any id seen -> the track's id
        self._anon = 0
        # belt-frame (x, y) of the tracks, one row each (NaN once removed), for ``match``
        self._R = np.empty((64, 2))
        self._rows: list[str] = []
        self._row_of: dict[str, int] = {}

    def belt_coordinates(self, det: Detection) -> np.ndarray:
        b = det.belt_position
        b = self.belt.unwrap(b) if math.isfinite(b) else self.belt.travel(det.stamp)
        return np.asarray(det.position, dtype=float) - self.belt.direction * b

    def match(self, det: Detection, r: np.ndarray) -> Track | None:
        """The track this detection belongs to: same id, else nearest within merge_distance."""
        if det.id and det.id in self._alias:
            return self.tracks.get(self._alias[det.id])
        if not self._rows:
            return None
        # one vectorised distance over every track (a Python loop made 1000 detections in a
        # second cost seconds: the node answered requests 4 s late)
        R = self._R[: len(self._rows)]
        d = np.hypot(R[:, 0] - r[0], R[:, 1] - r[1])
        k = int(np.argmin(d))
        if not d[k] < self.config.merge_distance:
            return None
        return self.tracks.get(self._rows[k])

    def update(self, det: Detection) -> tuple[Track | None, bool]:
        """Merge one (validated) detection; return its track and whether the track is new.

        A detection of an object already finished (picked, missed, rejected: its id is known
        but its track removed) returns (None, False): it is not a new object.
        """
        if det.id and det.id in self._alias and self._alias[det.id] not in self.tracks:
            return None, False
        r = self.belt_coordinates(det)
        tr = self.match(det, r)
        if tr is None:
            tid = det.id
            if not tid:
                self._anon += 1
                tid = f"anon-{self._anon}"
            tr = Track(tid, det, r, det.stamp, samples=[r])
            self.tracks[tid] = tr
            self._alias[tid] = tid
            if len(self._rows) == len(self._R):
                self._R = np.concatenate([self._R, np.empty_like(self._R)])
            self._row_of[tid] = len(self._rows)
            self._rows.append(tid)
            self._R[self._row_of[tid]] = r[:2]
            return tr, True
        tr.frames += 1
        if det.id and det.id not in self._alias:
            self._alias[det.id] = tr.id
            tr.aliases.add(det.id)
        if det.stamp >= tr.detection.stamp:  # the freshest detection (yaw, class, stamp)
            tr.detection = det
        # the belt-frame position does not change while the object rides the belt: the mean of
        # the last MEAN_OF detections (noise / √n; a detection far off restarts it: slipped)
        if np.linalg.norm((r - tr.r)[:2]) > self.config.merge_distance:
            tr.samples = [r]
        else:
            tr.samples = [*tr.samples[-(self.MEAN_OF - 1) :], r]
        tr.r = np.mean(tr.samples, axis=0)
        self._R[self._row_of[tr.id]] = tr.r[:2]
        return tr, False

    def remove(self, tid: str) -> None:
        """Forget a track (picked, missed, rejected); its ids stay known (no re-detection)."""
        if self.tracks.pop(tid, None) is not None:
            self._R[self._row_of.pop(tid)] = np.nan
            if len(self._row_of) < len(self._rows) // 2:  # compact
                self._rows = [t for t in self._rows if t in self._row_of]
                R = np.array([self.tracks[t].r[:2] for t in self._rows]).reshape(-1, 2)
                self._R = np.concatenate([R, np.empty((max(64, len(R)), 2))])
                self._row_of = {t: i for i, t in enumerate(self._rows)}

    def finish(self, det_id: str) -> None:
        """An id refused at first sight: its later frames are not a new object."""
        if det_id and det_id not in self._alias:
            self._alias[det_id] = det_id  # no track under it: ``update`` ignores it

    def known(self, det_id: str) -> str | None:
        """The track id an id belongs to (also for tracks already removed)."""
        return self._alias.get(det_id)
