"""Rewrite the build machine's include paths in the ROS wheels' exported CMake files.

The ROS 2 Jazzy wheels were built in a manylinux container; their exported targets
(``share/*/cmake/*Export*.cmake``) name ``/opt/python/cp3XX-cp3XX/include/python3.XX`` and that
interpreter's numpy include directory. CMake refuses imported targets with non-existent include
paths, so building ``par4_msgs`` against the wheels fails until they point at this interpreter's
directories. Safe to run repeatedly; must run again after any further wheel is installed.

Usage: python fix_cmake_paths.py <venv prefix>
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

_PY_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+[a-z]?/include/python3\.\d+[a-z]?")
_NP_INCLUDE = re.compile(
    r"/opt/python/cp3\d+-cp3\d+[a-z]?/lib/python3\.\d+[a-z]?/site-packages/numpy/(?:_core|core)/include"
)


def main(prefix: str) -> int:
    """Rewrite every exported CMake file under ``prefix/share``; print how many changed."""
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = 0
    for path in Path(prefix, "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        new = _NP_INCLUDE.sub(np_include, text)
        new = _PY_INCLUDE.sub(py_include, new)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f"[setup] fixed include paths in {changed} CMake files -> {py_include}, {np_include}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1]))
