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


def run_demo(report, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "par4_planner.tools.demo", "--report", str(report), *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )


def check_report(res: subprocess.CompletedProcess, report) -> tuple[dict[str, str], set[str]]:
    """The demo ended well and wrote its whole report; the world's verdict per object, and the
    objects of a cycle the driver refused as late (see below)."""
    text = res.stdout + res.stderr
    assert res.returncode == 0, text
    assert "== summary" in text
    assert "placed (world)" in text
    assert "picks/min" in text  # the progress line
    tail = text[-4000:]  # the summary and the processes' ends: why a figure had no data
    for name in ("index.html", "summary.md", "picks.png", "cycle_time.png", "torques.png",
                 "tool_path.png", "interception_error.png"):  # fmt: skip
        path = report / name
        assert path.is_file(), f"{name}\n{tail}"
        assert path.stat().st_size > 1000, f"{name}\n{tail}"
    assert "outcome obj1:" in (report / "logs" / "conveyor_sim.log").read_text()
    html = (report / "index.html").read_text()
    for k_fig, title in enumerate(FIGURES, start=1):
        assert f"<h2>Figure {k_fig}: {title}".lower() in html.lower(), title
    assert html.count("data:image/png;base64,") == 5
    run = load_run(report / "run_bag")
    world = {o.object_id: o.outcome_name for o in run.outcomes}
    assert len(world) >= 15, world  # 8 s at 150 per minute, and the last ones judged
    placed = sum(v == "placed" for v in world.values())
    why = {
        o.object_id: (o.outcome_name, o.reason) for o in run.outcomes if o.outcome_name != "placed"
    }
    story = {
        oid: [(e.outcome_name, e.reason) for e in run.pick_events if e.object_id == oid]
        for oid in why
    }
    # Counted apart, at most 2: objects whose cycle the driver refused as starting late
    # (LATE_START: the loop woke more than the 2 ms start tolerance late at its start, a host
    # stall; bench_driver measures this VM's floor) and that could not be fitted in again before
    # they left the window. Every other object is placed but at most one.
    late = {oid for oid, ev in story.items() if any("LATE_START" in r for _, r in ev)}
    # and the grasps and releases the world could not judge (no joint state around them: the
    # loop stalled with the host), which it says in the verdict
    late |= {oid for oid, (_, r) in why.items() if "could not be judged" in r or "unknown" in r}
    assert len(late) <= 2, f"{late}\n{story}"
    assert placed >= len(world) - 1 - len(late), f"{why}\n{story}\n{text[-3000:]}"
    return world, late


def test_the_demo_runs_live_and_its_bag_replays_to_the_same_outcomes(tmp_path) -> None:
    """The whole stack (servo mock) for 8 s of live objects from conveyor_sim; then twice on
    the bag that run recorded (its camera, belt and truth replayed into a fresh stack): each
    run exits 0 with its summary and a whole report (the page names its five figures, all
    embedded), and every object but at most one has the same outcome in all three."""
    live, late = check_report(
        run_demo(tmp_path / "live", "--live", "--duration", "8"), tmp_path / "live"
    )
    bag = tmp_path / "live" / "run_bag"
    for k in range(2):
        other, late_k = check_report(
            run_demo(tmp_path / f"r{k}", "--bag", str(bag)), tmp_path / f"r{k}"
        )
        # Same objects, and the same outcome for each but at most one, not counting the objects
        # of a cycle refused as late in either run (a timing outcome, not the bag's: on this
        # VM a start slips past the 2 ms tolerance now and then, and a last object re-planned
        # late can pass; seen in 1 of 3 fresh-clone runs, one object of 20).
        assert set(other) == set(live)
        differ = {o: (live[o], other[o]) for o in live if other[o] != live[o]}
        assert len(set(differ) - late - late_k) <= 1, (differ, late, late_k)


def test_the_demo_refuses_a_path_that_is_not_a_bag(tmp_path) -> None:
    res = run_demo(tmp_path / "r", "--bag", str(tmp_path))
    assert res.returncode == 2
    assert "not a rosbag2 directory" in res.stderr
