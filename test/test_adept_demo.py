"""The Adept-cycle demo starts driver and state, cycles, summarises, plots."""

from __future__ import annotations

import subprocess
import sys

from rosutil import REPO


def test_demo_runs_cycles_and_writes_summary_and_plot(tmp_path) -> None:
    out = tmp_path / "demo.png"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "par4_planner.tools.adept_demo",
            "--duration",
            "2",
            "--fidelity",
            "ideal",
            "--out",
            str(out),
            # this machine's host stalls reach 25-200 ms (bench_driver's bare loop): the demo's
            # 20 ms watchdog stopped it in CI; the watchdog is tested on its own
            "--max-period",
            "0.2",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    text = res.stdout + res.stderr
    assert res.returncode == 0, text
    assert "== summary" in text
    assert "cycles/min" in text
    assert "round trip        0.24" in text
    assert "peak torque" in text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
