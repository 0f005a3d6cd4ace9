"""Hardware plugins: the interface the driver's control loop calls, the registry, the mock.

Plugins are found through the Python entry-point group ``par4_driver.hardware`` (name → class),
so a third party adds an EtherCAT or CANopen plugin without touching the driver.
"""

from par4_driver.hardware.interface import (
    HardwareInterface,
    JointCommand,
    JointReading,
    ReturnType,
    available_plugins,
    load_plugin,
)

__all__ = [
    "HardwareInterface",
    "JointCommand",
    "JointReading",
    "ReturnType",
    "available_plugins",
    "load_plugin",
]
