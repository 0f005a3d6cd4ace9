"""The hardware plugin registry (hardware/interface.py): entry points found, loaded, refused.

The entry points are patched (``importlib.metadata.entry_points`` as the registry sees it), so
each case is a registry of its own: a third-party plugin, a broken one, one that is not a
``HardwareInterface``; the installed registry is checked once for the ``mock``.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint
from typing import Any
from unittest.mock import patch

import pytest

from par4_driver.errors import HardwareError
from par4_driver.hardware import interface
from par4_driver.hardware.interface import (
    ENTRY_POINT_GROUP,
    HardwareInterface,
    JointReading,
    ReturnType,
    available_plugins,
    load_plugin,
)
from par4_driver.hardware.mock import MockHardware


class NullPlugin(HardwareInterface):
    """A minimal third-party plugin: implements the abstract methods, nothing optional."""

    def configure(self, config, params: dict[str, Any]) -> None:
        self.params = params

    def activate(self) -> None:
        pass

    def deactivate(self) -> None:
        pass

    def read(self, now: float) -> tuple[ReturnType, JointReading | None]:
        return ReturnType.ERROR, None

    def write(self, now: float, command) -> ReturnType:
        return ReturnType.OK


class Exploding(NullPlugin):
    def __init__(self) -> None:
        raise RuntimeError("no fieldbus adapter")


def registry(**targets: str):
    """Patch the registry's entry points: name → ``module:attribute``."""
    eps = [EntryPoint(name, value, ENTRY_POINT_GROUP) for name, value in targets.items()]

    def entry_points(*, group: str):
        assert group == ENTRY_POINT_GROUP
        return eps

    return patch.object(interface, "entry_points", entry_points)


HERE = __name__  # this test module, importable by name (pytest put its folder on sys.path)


def test_the_installed_registry_has_the_mock() -> None:
    plugins = available_plugins()
    assert "mock" in plugins
    assert isinstance(load_plugin("mock"), MockHardware)


def test_a_third_party_plugin_is_found_and_loaded_by_name() -> None:
    with registry(null=f"{HERE}:NullPlugin", mock="par4_driver.hardware.mock:MockHardware"):
        assert sorted(available_plugins()) == ["mock", "null"]
        plugin = load_plugin("null")
    assert isinstance(plugin, NullPlugin)


def test_an_unknown_name_lists_the_installed_plugins() -> None:
    with registry(null=f"{HERE}:NullPlugin"), pytest.raises(HardwareError) as err:
        load_plugin("ethercat")
    assert "'ethercat' is not installed" in str(err.value)
    assert "installed: ['null']" in str(err.value)
    with registry(), pytest.raises(HardwareError, match="installed: none"):
        load_plugin("mock")


@pytest.mark.parametrize(
    ("target", "words"),
    [
        ("par4_no_such_module:Plugin", "failed to load: ModuleNotFoundError"),
        (f"{HERE}:Missing", "failed to load: AttributeError"),
        (f"{HERE}:Exploding", "no fieldbus adapter"),
    ],
)
def test_a_broken_plugin_is_a_hardware_error_not_a_traceback(target, words) -> None:
    with registry(broken=target), pytest.raises(HardwareError) as err:
        load_plugin("broken")
    assert "hardware plugin 'broken'" in str(err.value)
    assert words in str(err.value)


def test_a_class_that_is_not_a_hardware_interface_is_refused() -> None:
    with registry(odd="collections:OrderedDict"), pytest.raises(HardwareError) as err:
        load_plugin("odd")
    assert "(OrderedDict) does not implement par4_driver.hardware.HardwareInterface" in str(
        err.value
    )


def test_the_optional_methods_have_documented_defaults() -> None:
    plugin = NullPlugin()
    assert plugin.recover() == ""
    plugin.error = "drive 3 in fault"
    assert plugin.recover() == "drive 3 in fault"  # nothing cleared it
    assert plugin.status() == {"error": "drive 3 in fault"}
    assert NullPlugin.parameter_defaults() == {}
    assert NullPlugin.live_parameters() == frozenset()
    NullPlugin.check_parameters({"anything": 1})
    with pytest.raises(HardwareError, match=r"NullPlugin takes no run-time parameters"):
        plugin.inject(stall_axis=1)
