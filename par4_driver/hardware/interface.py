"""The hardware interface, modelled on ros2_control's SystemInterface lifecycle.

Lifecycle (the driver calls these, in this order):

1. ``configure(config, params)``: open communication, check the parameters; no motion, no
   commands accepted. Raise ``HardwareError`` to fail (the driver stays unconfigured).
2. ``activate()``: power the drives; from now on ``write`` commands are executed.
3. In the control loop only ``read(now)`` and ``write(now, command)`` are called; each returns a
   ``ReturnType``: OK, ERROR (fault: the driver stops safely and reports), or DEACTIVATE (the
   hardware asks to be deactivated, e.g. an emergency stop button).
4. ``deactivate()``: remove power (after the driver has stopped the motion).

Optional, with defaults here: ``recover()`` (the driver's reset asks the plugin to clear its
fault), ``inject(**params)`` (change the ``live_parameters()`` while active: the mock's fault
injection), ``status()``, ``parameter_defaults()`` / ``check_parameters()``.

Units: rad, rad/s, rad/s², N·m at the arm (after the gear), times in seconds of the monotonic
clock.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from importlib.metadata import entry_points
from typing import Any

import numpy as np
from numpy.typing import NDArray

from par4_driver.errors import HardwareError
from par4_driver.model.config import RobotConfig

__all__ = [
    "ENTRY_POINT_GROUP",
    "HardwareInterface",
    "JointCommand",
    "JointReading",
    "ReturnType",
    "available_plugins",
    "load_plugin",
]

ENTRY_POINT_GROUP = "par4_driver.hardware"
F64 = NDArray[np.float64]


class ReturnType(Enum):
    """Outcome of a read/write call (ros2_control's return_type plus DEACTIVATE)."""

    OK = "ok"
    ERROR = "error"
    DEACTIVATE = "deactivate"


@dataclass(slots=True)
class JointReading:
    """Measured state of the four joints: position [rad], velocity [rad/s], effort [N·m]."""

    position: F64
    velocity: F64
    effort: F64


@dataclass(slots=True)
class JointCommand:
    """Set-point for the four joints; ``effort`` is a feed-forward torque [N·m] (0 = none)."""

    position: F64
    velocity: F64 = field(default_factory=lambda: np.zeros(4))
    acceleration: F64 = field(default_factory=lambda: np.zeros(4))
    effort: F64 = field(default_factory=lambda: np.zeros(4))
    outputs: dict[str, bool] = field(default_factory=dict)  # digital outputs to set now
    #: the set-point trajectory beyond this command: ``ahead(t)`` → (q, q̇, q̈, effort) at
    #: monotonic time t, for a drive that interpolates on its own when the master's next
    #: command is late (a buffered / PVT mode gets the next segment); None: it extrapolates
    ahead: Callable[[float], tuple[F64, F64, F64, F64]] | None = None


class HardwareInterface(abc.ABC):
    """Base class of every hardware plugin (see the module docstring for the lifecycle)."""

    #: human-readable reason of the last ERROR/DEACTIVATE (shown in diagnostics)
    error: str = ""

    @abc.abstractmethod
    def configure(self, config: RobotConfig, params: dict[str, Any]) -> None:
        """Prepare communication; raise ``HardwareError`` naming what is wrong."""

    @abc.abstractmethod
    def activate(self) -> None:
        """Power the drives; commands are accepted afterwards."""

    @abc.abstractmethod
    def deactivate(self) -> None:
        """Remove power; commands are ignored afterwards."""

    @abc.abstractmethod
    def read(self, now: float) -> tuple[ReturnType, JointReading | None]:
        """Read the joint state at monotonic time ``now`` [s]."""

    @abc.abstractmethod
    def write(self, now: float, command: JointCommand) -> ReturnType:
        """Send the set-point for the next period."""

    def status(self) -> dict[str, str]:
        """Key/values for diagnostics (override to add plugin-specific state)."""
        return {"error": self.error}

    @classmethod
    def parameter_defaults(cls) -> dict[str, Any]:
        """The plugin's parameters and defaults; the driver declares them as ``hardware.<k>``."""
        return {}

    @classmethod
    def check_parameters(cls, params: dict[str, Any]) -> None:
        """Validate parameters without configuring; raise ``HardwareError`` naming the bad one."""
        return None

    @classmethod
    def live_parameters(cls) -> frozenset[str]:
        """Parameters ``inject`` may change while active (the others need a new configure)."""
        return frozenset()

    def recover(self) -> str:
        """Try to clear a fault (the driver's reset/enable); return "" or why it cannot."""
        return "" if not self.error else self.error

    def inject(self, **params: Any) -> None:
        """Change ``live_parameters`` while active (optional; a simulator's fault injection).

        The driver calls it when a ``hardware.<name>`` parameter in ``live_parameters()``
        changes at run time; the mock injects its faults this way (stalled axis, encoder
        dropout, latency, reduced torque, a slow bus). A plugin with live parameters overrides
        it; this default changes nothing and refuses.

        Raises:
            HardwareError: a parameter that cannot change at run time, or a bad value (nothing
                changes then).
        """
        raise HardwareError(
            f"{type(self).__name__} takes no run-time parameters (asked to change "
            f"{sorted(params)})"
        )


def available_plugins() -> dict[str, Any]:
    """Installed hardware plugins: entry-point name → entry point."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def load_plugin(name: str) -> HardwareInterface:
    """Instantiate the plugin registered as ``name``.

    Raises:
        HardwareError: unknown name (the message lists the installed ones), or a plugin that
            fails to import or to construct.
    """
    plugins = available_plugins()
    if name not in plugins:
        raise HardwareError(
            f"hardware plugin '{name}' is not installed (entry-point group '{ENTRY_POINT_GROUP}'"
            f"; installed: {sorted(plugins) or 'none'})"
        )
    try:
        cls = plugins[name].load()
        plugin = cls()
    except Exception as err:  # a broken plugin must not take the driver down with a traceback
        raise HardwareError(f"hardware plugin '{name}' failed to load: {err!r}") from err
    if not isinstance(plugin, HardwareInterface):
        raise HardwareError(
            f"hardware plugin '{name}' ({type(plugin).__name__}) does not implement "
            "par4_driver.hardware.HardwareInterface"
        )
    return plugin
