"""The messages between the driver node and its control loop process (ROS-free, typed).

Two ``multiprocessing`` pipes (``process.py``): on the command pipe the node sends a command and
the loop answers each with ``Ok(value)`` or ``Err(kind, code, message)``; on the event pipe the
loop sends events the node never answers (joint states, output switches, goal feedback, goal
ends, log lines). SI units; times are monotonic (``time.monotonic()``, shared by both
processes) unless named ``stamp_ns`` (wall clock [ns], for ROS headers).

Every message is a small dataclass. On a pipe it travels as a plain tuple, its tag and then its
fields (``encode`` / ``decode``): pickling a tuple of lists costs a quarter of pickling the
dataclass (which names its class in every frame), and the loop writes a joint state every few
periods of 1 ms. The dataclasses are picklable as well. They are not frozen: a frozen
dataclass's ``__init__`` costs twice as much, and nothing keeps a message after reading it.

Commands (node → loop) and what ``Ok`` carries back:

- ``Activate`` → ``CommandResult`` (of enabling the controller), ``Deactivate`` / ``Shutdown`` →
  None (answered once the controlled stop is over);
- ``Enable``, ``Reset`` → ``ModeResult``; ``Stop(reason)`` → ``Mode``;
  ``Home(joints)`` → ``CommandResult``;
- ``Stage(offset, total, part)`` → points staged so far; ``Submit(plan, now)`` →
  ``Submitted(goal_id, start)`` (``Err`` with kind ``GoalRejected`` and the result code when
  refused); ``Cancel(goal_id)`` → None;
- ``SetParams(params)``, ``Inject(params)`` → None; ``Status`` → the status dict.

Events (loop → node): ``JointStateEvent``, ``OutputEvent``, ``FeedbackEvent``,
``GoalDoneEvent``, ``LogEvent``; and ``ExitEvent``, made by the node's reader when the loop
process ends unasked.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from par4_driver.control.controller import ControllerParams, Mode
from par4_driver.control.execution import JointTrajectoryPlan
from par4_driver.control.outcomes import CommandResult

__all__ = [
    "Activate",
    "Cancel",
    "Command",
    "Deactivate",
    "Enable",
    "Err",
    "Event",
    "ExitEvent",
    "FeedbackEvent",
    "GoalDoneEvent",
    "Home",
    "Inject",
    "JointStateEvent",
    "LogEvent",
    "Message",
    "ModeResult",
    "Ok",
    "OutputEvent",
    "Reset",
    "SetParams",
    "Shutdown",
    "Stage",
    "Status",
    "Stop",
    "Submit",
    "Submitted",
    "decode",
    "encode",
]


class Message:
    """Base of every message: ``TAG`` names its type on the wire."""

    __slots__ = ()
    TAG: ClassVar[str]


class Command(Message):
    """A command from the node; the loop answers each with ``Ok`` or ``Err``."""

    __slots__ = ()
    #: refused while the loop is inactive (lifecycle): a goal accepted then would start from a
    #: stale state at activation
    NEEDS_ACTIVE: ClassVar[bool] = False


class Event(Message):
    """An event from the loop (never answered)."""

    __slots__ = ()


# ---- commands ------------------------------------------------------------------------------


@dataclass(slots=True)
class Activate(Command):
    """Activate the hardware, read the joint state and enable the controller on it."""

    TAG: ClassVar[str] = "activate"


@dataclass(slots=True)
class Deactivate(Command):
    """Stop the robot (controlled), then deactivate the hardware."""

    TAG: ClassVar[str] = "deactivate"


@dataclass(slots=True)
class Shutdown(Command):
    """Stop the robot (controlled), deactivate, and end the loop process."""

    TAG: ClassVar[str] = "shutdown"


@dataclass(slots=True)
class Enable(Command):
    """Clear a fault if there is one (reset), then enable: hold the position, accept goals."""

    TAG: ClassVar[str] = "enable"
    NEEDS_ACTIVE: ClassVar[bool] = True


@dataclass(slots=True)
class Reset(Command):
    """Leave FAULT (or re-synchronise an idle robot) on the measured position."""

    TAG: ClassVar[str] = "reset"
    NEEDS_ACTIVE: ClassVar[bool] = True


@dataclass(slots=True)
class Stop(Command):
    """Controlled (Ruckig) stop; ``reason`` is what the stopped goal reports."""

    reason: str
    TAG: ClassVar[str] = "stop"


@dataclass(slots=True)
class Home(Command):
    """Move slowly to ``joints`` [rad] (chains 1..4)."""

    joints: list[float]
    TAG: ClassVar[str] = "home"
    NEEDS_ACTIVE: ClassVar[bool] = True


@dataclass(slots=True)
class Stage(Command):
    """One part of a large plan (``LoopClient.submit``): arrays by name, rows from ``offset``.

    Attributes:
        offset: first point of this part; total: points of the whole plan.
        part: name → array of rows (``t``, ``q``, ``qd``, ``qdd``, ``effort``, the
            interpolation coefficients ``C`` and ``E``); the first part also carries ``meta``,
            the plan without its arrays.
    """

    offset: int
    total: int
    part: dict[str, Any]
    TAG: ClassVar[str] = "stage"  # taken while inactive too: the ``Submit`` that follows is not


@dataclass(slots=True)
class Submit(Command):
    """Start or queue a goal; ``plan`` None: the plan just staged. ``now``: monotonic [s]."""

    plan: JointTrajectoryPlan | None
    now: float
    TAG: ClassVar[str] = "submit"
    NEEDS_ACTIVE: ClassVar[bool] = True


@dataclass(slots=True)
class Cancel(Command):
    """Cancel a goal (the running one by a controlled stop, a queued one at once)."""

    goal_id: int
    TAG: ClassVar[str] = "cancel"


@dataclass(slots=True)
class SetParams(Command):
    """Apply new controller parameters (same period and outputs)."""

    params: ControllerParams
    TAG: ClassVar[str] = "params"


@dataclass(slots=True)
class Inject(Command):
    """Change the hardware plugin's live parameters (``HardwareInterface.inject``)."""

    params: dict[str, Any]
    TAG: ClassVar[str] = "inject"


@dataclass(slots=True)
class Status(Command):
    """Controller mode and reason, goal ends, faults, hardware status, loop statistics."""

    TAG: ClassVar[str] = "status"


# ---- replies -------------------------------------------------------------------------------


@dataclass(slots=True)
class Ok(Message):
    """The command was carried out; ``value`` as the command says."""

    value: Any = None
    TAG: ClassVar[str] = "ok"


@dataclass(slots=True)
class Err(Message):
    """The command failed: the exception's class name, its result code (``GoalRejected``) and
    message."""

    kind: str
    code: int | None
    message: str
    TAG: ClassVar[str] = "err"


@dataclass(slots=True)
class ModeResult:
    """What ``Enable`` and ``Reset`` did, and the controller's mode after it."""

    result: CommandResult
    mode: Mode


@dataclass(slots=True)
class Submitted:
    """A goal accepted by the loop: its id and monotonic start time [s] (may slip later)."""

    goal_id: int
    start: float


# ---- events --------------------------------------------------------------------------------


@dataclass(slots=True)
class JointStateEvent(Event):
    """The measured joints at the joint_states rate (the only event dropped when the node lags).

    Attributes:
        stamp_ns: wall-clock time of the hardware read [ns].
        position, velocity, effort: chains 1..4 [rad, rad/s, N·m].
    """

    stamp_ns: int
    position: list[float]
    velocity: list[float]
    effort: list[float]
    TAG: ClassVar[str] = "js"


@dataclass(slots=True)
class OutputEvent(Event):
    """A timed digital output switched.

    Attributes:
        stamp_ns: wall-clock instant of the switch [ns]; time_from_start: in the goal [s].
    """

    stamp_ns: int
    name: str
    value: bool
    time_from_start: float
    TAG: ClassVar[str] = "out"


@dataclass(slots=True)
class FeedbackEvent(Event):
    """Feedback of the active goal every ``feedback_period``.

    Attributes:
        goal_id: the goal; desired: (q, q̇, q̈) lists; actual: (q, q̇, effort) lists;
        progress: fraction of the trajectory's duration elapsed [0, 1].
    """

    goal_id: int
    desired: tuple[list[float], list[float], list[float]]
    actual: tuple[list[float], list[float], list[float]]
    progress: float
    TAG: ClassVar[str] = "fb"


@dataclass(slots=True)
class GoalDoneEvent(Event):
    """A goal ended (once per goal).

    Attributes:
        goal_id: the goal; status: ``GoalStatus`` value; code: ``ResultCode`` value;
        message: why it ended so; max_error, final_error: per joint [rad];
        started_at: monotonic time its trajectory started [s] (None: it never started).
    """

    goal_id: int
    status: str
    code: int
    message: str
    max_error: list[float]
    final_error: list[float]
    started_at: float | None
    TAG: ClassVar[str] = "done"


@dataclass(slots=True)
class LogEvent(Event):
    """A line for the node's log; ``level``: "info", "warning" or "error"."""

    level: str
    text: str
    TAG: ClassVar[str] = "log"


@dataclass(slots=True)
class ExitEvent(Event):
    """The loop process ended without being asked to (made on the node's side)."""

    exitcode: int | None
    TAG: ClassVar[str] = "exit"


# ---- wire form -----------------------------------------------------------------------------

_WIRE: tuple[type[Message], ...] = (
    Activate,
    Deactivate,
    Shutdown,
    Enable,
    Reset,
    Stop,
    Home,
    Stage,
    Submit,
    Cancel,
    SetParams,
    Inject,
    Status,
    Ok,
    Err,
    JointStateEvent,
    OutputEvent,
    FeedbackEvent,
    GoalDoneEvent,
    LogEvent,
    ExitEvent,
)
_BY_TAG: dict[str, type[Message]] = {cls.TAG: cls for cls in _WIRE}


def _encoder(cls: type[Message]) -> Callable[[Message], tuple[Any, ...]]:
    """``lambda m: (TAG, m.field_1, ..., m.field_n)`` for ``cls``, compiled once: half the cost
    of a generic getter (the loop encodes a joint state every few periods)."""
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    body = "".join(f" m.{n}," for n in names)
    return eval(f"lambda m: ({cls.TAG!r},{body})")  # type: ignore[no-any-return]


_ENCODERS = {cls: _encoder(cls) for cls in _WIRE}


def encode(msg: Message) -> tuple[Any, ...]:
    """The wire form of ``msg``: ``(TAG, *fields)`` in declaration order."""
    return _ENCODERS[type(msg)](msg)


def decode(wire: tuple[Any, ...]) -> Message:
    """The message of a wire tuple (``encode``'s inverse).

    Raises:
        ValueError: an unknown tag (the two ends run different code).
    """
    cls = _BY_TAG.get(wire[0])
    if cls is None:
        raise ValueError(f"unknown loop message tag {wire[0]!r} (known: {sorted(_BY_TAG)})")
    return cls(*wire[1:])
