"""The numbered examples run as a user runs them (``examples/*.py``) and say what they did."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rosutil import REPO

EXAMPLES = sorted((REPO / "examples").glob("[0-9][0-9]_*.py"))
#: what each example must print (besides exiting 0)
EXPECT = {
    "01_model.py": ["IGM   q =", "round trip error", "% of the nominal disc reachable"],
    "02_plan_move.py": ["time_optimal:", "adaptive:", "peak torques", "duration"],
    "03_adept_cycle_on_the_mock.py": ["home -> pick: SUCCESSFUL", "cycle 3 place->pick: SUCC"],
}


def test_every_example_is_numbered_documented_and_expected() -> None:
    assert [p.name for p in EXAMPLES] == sorted(EXPECT)
    for path in EXAMPLES:
        text = path.read_text()
        assert text.startswith('"""Example ' + path.name[:2]), path.name
        assert "Run: ``tools/run python examples/" in text, path.name


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(path, tmp_path) -> None:
    # 03 on the ideal mock: the servo mock on a loaded 2-core machine (the loop unscheduled for
    # tens of ms) can exceed a path tolerance, which the example then reports, as it should
    args = {
        "01_model.py": [str(tmp_path / "out.png")],
        "03_adept_cycle_on_the_mock.py": ["3", "ideal"],
    }.get(path.name, [])
    res = subprocess.run(
        [sys.executable, str(path), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    for words in EXPECT[path.name]:
        assert words in out, (words, out)
    if path.name == "01_model.py":
        assert (tmp_path / "out.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
