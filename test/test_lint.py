"""Lint is part of the suite: ruff check (99 columns) and ruff format must be clean, and mypy
passes on the ROS-free packages ([tool.mypy] in pyproject.toml; ~5 s with its cache)."""

from __future__ import annotations

import shutil
import subprocess

from rosutil import REPO


def _tool(name: str, *args: str) -> subprocess.CompletedProcess[str]:
    exe = shutil.which(name)
    assert exe, f"{name} is not installed in the environment (tools/requirements-py.txt)"
    return subprocess.run([exe, *args], cwd=REPO, capture_output=True, text=True, check=False)


def _ruff(*args: str) -> subprocess.CompletedProcess[str]:
    return _tool("ruff", *args)


def test_ruff_check_clean() -> None:
    res = _ruff("check", ".")
    assert res.returncode == 0, res.stdout + res.stderr


def test_ruff_format_clean() -> None:
    res = _ruff("format", "--check", ".")
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_clean_on_the_ros_free_packages() -> None:
    res = _tool("mypy")
    assert res.returncode == 0, res.stdout + res.stderr
