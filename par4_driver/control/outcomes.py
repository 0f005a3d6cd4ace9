"""What the controller's commands and faults tell their callers, as types (ROS-free).

A command (``Controller.enable``, ``reset``, ``home``) answers with a ``CommandResult``: an
``Outcome`` to branch on and the message a person reads (the driver's Trigger services return
it as is). A fault is a ``Fault``: its ``FaultCause`` decides what happens (a hardware cause
aborts the goal with ``HARDWARE_ERROR``, a watchdog cause with ``STOPPED``) and its text is what
diagnostics and the log show. Goal results keep their own codes (``execution.ResultCode``,
the action's values).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

__all__ = ["CommandResult", "Fault", "FaultCause", "Outcome"]


class Outcome(str, Enum):
    """How a controller command ended."""

    DONE = "done"  # it took effect, or there was nothing to do
    IN_FAULT = "in_fault"  # enable refused: the controller is in FAULT (reset first)
    NO_JOINT_STATE = "no_joint_state"  # enable refused: the hardware gave no joint state
    BUSY = "busy"  # home refused: the controller is not IDLE
    FAULT_PERSISTS = "fault_persists"  # reset refused: the hardware could not clear its fault
    READ_FAILED = "read_failed"  # reset refused: the hardware read still fails
    NOT_ASSEMBLED = "not_assembled"  # reset refused: the measured joints close no mechanism
    INACTIVE = "inactive"  # refused by the loop: the driver is inactive (lifecycle)


@dataclass(frozen=True, slots=True)
class CommandResult:
    """The answer to a controller command.

    Attributes:
        outcome: what happened (``Outcome.DONE`` unless refused).
        message: why it was refused, naming the state or the hardware's error ("" when done).
    """

    outcome: Outcome = Outcome.DONE
    message: str = ""

    @property
    def ok(self) -> bool:
        """The command took effect (``Outcome.DONE``)."""
        return self.outcome is Outcome.DONE


#: the answer of a command that took effect
DONE = CommandResult()


class FaultCause(str, Enum):
    """Why the controller went to FAULT."""

    HARDWARE_READ = "hardware_read"  # the plugin's read returned ERROR/DEACTIVATE or no state
    HARDWARE_WRITE = "hardware_write"  # the plugin's write returned ERROR/DEACTIVATE
    FOLLOWING_ERROR = "following_error"  # watchdog: |desired − measured| beyond its limit

    @property
    def hardware(self) -> bool:
        """The hardware reported it (the active goal ends ``HARDWARE_ERROR``, else ``STOPPED``)."""
        return self in (FaultCause.HARDWARE_READ, FaultCause.HARDWARE_WRITE)


@dataclass(frozen=True, slots=True)
class Fault:
    """One fault: its cause, what was seen, and when.

    Attributes:
        cause: the kind of fault.
        detail: what was seen, e.g. ``hardware read failed: encoder dropout: ...``.
        time: monotonic time of the period that detected it [s].
    """

    cause: FaultCause
    detail: str
    time: float

    def __str__(self) -> str:
        """The reason as the controller reports it: ``fault: <detail>``."""
        return f"fault: {self.detail}"
