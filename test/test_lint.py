"""Lint is part of the suite: ruff check (99 columns) and ruff format must be clean."""

from __future__ import annotations

import shutil
import subprocess

from rosutil import REPO


def _ruff(*args: str) -> subprocess.CompletedProcess[str]:
    ruff = shutil.which("ruff")
    assert ruff, "ruff is not installed in the environment (tools/requirements-py.txt)"
    return subprocess.run([ruff, *args], cwd=REPO, capture_output=True, text=True, check=False)


def test_ruff_check_clean() -> None:
    res = _ruff("check", ".")
    assert res.returncode == 0, res.stdout + res.stderr


def test_ruff_format_clean() -> None:
    res = _ruff("format", "--check", ".")
    assert res.returncode == 0, res.stdout + res.stderr
