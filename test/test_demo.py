"""README command 1: ``make demo`` runs the conveyor demo (shortened here by --duration)."""

from __future__ import annotations

import subprocess
import sys

from rosutil import REPO

from par4_planner.report import load_run

FIGURES = (
    "Picks over time by outcome",
    "Cycle-time histogram",
    "Joint torques against the drive limits",
    "Tool path with pick and place points",
    "True interception error per pick",
)


def run_demo(report) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "par4_planner.tools.demo",
            "--duration",
            "8",
            "--report",
            str(report),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )


def test_the_demo_picks_the_bundled_bag_and_writes_its_report_twice_alike(tmp_path) -> None:
    """The whole stack (servo mock) on 8 s of the bundled bag: exit 0, the summary printed, the
    report's files there and non-empty, the page naming its figures with every image embedded;
    a second run on the same bag gives the same outcome for every object."""
    outcomes = []
    for k in range(2):
        report = tmp_path / f"report{k}"
        res = run_demo(report)
        text = res.stdout + res.stderr
        assert res.returncode == 0, text
        assert "== summary" in text
        assert "placed (world)" in text
        assert "picks/min" in text  # the progress line
        for name in ("index.html", "summary.md", "picks.png", "cycle_time.png", "torques.png",
                     "tool_path.png", "interception_error.png"):  # fmt: skip
            path = report / name
            assert path.is_file(), name
            assert path.stat().st_size > 1000, name
        html = (report / "index.html").read_text()
        for k_fig, title in enumerate(FIGURES, start=1):
            assert f"<h2>Figure {k_fig}: {title}".lower() in html.lower(), title
        assert html.count("data:image/png;base64,") == 5
        run = load_run(report / "run_bag")
        world = {o.object_id: o.outcome_name for o in run.outcomes}
        assert len(world) >= 15, world  # 8 s at 150 per minute, and the last ones judged
        placed = sum(v == "placed" for v in world.values())
        assert placed >= len(world) - 1, world
        outcomes.append(world)
    assert outcomes[0] == outcomes[1]
