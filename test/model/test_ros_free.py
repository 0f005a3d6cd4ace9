"""The model and motion layers import no ROS package (they run without a ROS environment)."""

from __future__ import annotations

import subprocess
import sys


def test_model_and_motion_do_not_import_rclpy() -> None:
    code = (
        "import sys, importlib, pkgutil\n"
        "import par4_driver, par4_planner\n"
        "mods = ['par4_driver.config', 'par4_driver.kinematics', 'par4_driver.singularity',\n"
        "        'par4_driver.workspace', 'par4_driver.dynamics', 'par4_driver.identification']\n"
        "mods += [m.name for m in pkgutil.iter_modules(par4_planner.__path__, 'par4_planner.')\n"
        "         if m.name.split('.')[-1] not in ('nodes', 'tools')]\n"
        "for m in mods: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in\n"
        "             ('rclpy', 'rosidl_runtime_py', 'par4_msgs', 'std_msgs', 'sensor_msgs'))\n"
        "print(len(mods), bad)\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert int(res.stdout.split()[0]) >= 6
