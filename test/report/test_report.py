"""The run report on real rosbag2 (mcap) files: known inputs give known figures, missing topics
are said, a path that is no bag is refused, and the files written are what a user opens."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from report_bags import EXPECTED, Factory, write_bag, write_run_bag

from par4_driver.model.config import default_config_path, load_robot_config
from par4_planner.report import (
    NotABagError,
    format_summary,
    load_run,
    summarize,
    write_report,
)

CONFIG = load_robot_config(default_config_path())


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run_bag(tmp_path_factory.mktemp("run") / "bag")


def test_load_run_reads_every_topic(run_bag: Path) -> None:
    run = load_run(run_bag)
    assert run.missing == []
    assert run.joint_t.shape == (5000,)
    assert run.joint_effort.shape == (5000, 4)
    assert run.joint_t[0] == 0.0
    assert run.joint_t[-1] == pytest.approx(19.996)
    # the messages list the joints in reverse order: the arrays follow JOINT_NAMES
    assert run.joint_effort[125] == pytest.approx((*EXPECTED["peak"][:3], 85.0))
    assert run.tcp_position.shape == (2000, 3)
    assert len(run.pick_events) == 40
    assert [r.object_id for r in run.outcomes] == [f"o{i}" for i in range(10)]
    assert run.vision_first_seen["o0"] == pytest.approx(1.0)
    assert run.conveyor_velocity.shape == (200,)
    assert run.diagnostics_worst == {"par4_driver: loop": 0}
    assert run.topic_counts["diagnostics"] == 20  # recorded as /diagnostics


def test_summary_figures_of_the_reference_run(run_bag: Path) -> None:
    s = summarize(load_run(run_bag), CONFIG)
    e = EXPECTED
    assert s.notes == ()
    assert s.camera_objects == e["camera_objects"]
    assert s.ledger is not None
    assert s.world is not None
    assert s.agreement is not None
    assert s.ledger.seen == e["seen"]
    assert s.ledger.picked == e["picked"]
    assert (s.ledger.missed, s.ledger.rejected, s.ledger.aborted, s.ledger.queued) == (0,) * 4
    assert s.ledger.balanced
    assert s.world.judged == 10
    assert s.world.placed == e["placed"]
    assert s.world.passed == e["passed"]
    assert s.world.placed_percent == pytest.approx(e["placed_percent"])
    assert s.active_span == pytest.approx(e["active_span"])
    assert s.placed_per_minute == pytest.approx(e["placed_per_minute"])
    assert s.cycle_time is not None
    assert s.interception_error is not None
    assert s.cycle_time.n == 10
    assert s.cycle_time.mean == pytest.approx(e["cycle_mean"])
    assert s.cycle_time.p50 == pytest.approx(e["cycle_p50"])
    assert s.cycle_time.p99 == pytest.approx(e["cycle_p99"])
    assert s.interception_error.n == 9  # o9 was never grasped (NaN)
    assert s.interception_error.p50 == pytest.approx(e["error_p50"])
    assert s.interception_error.p99 == pytest.approx(e["error_p99"])
    assert s.interception_error.max == pytest.approx(e["error_max"])
    assert s.torque is not None
    assert s.torque.peak == pytest.approx(e["peak"])
    assert s.torque.limit == CONFIG.drives.torque_peak
    assert s.torque.peak_percent[3] == pytest.approx(100 * 150 / CONFIG.drives.torque_peak)
    # o9: the planner says picked, the world says passed
    assert (s.agreement.agree, s.agreement.disagree) == (9, 1)
    assert s.agreement.disagreements == e["disagreements"]
    text = format_summary(s)
    assert re.search(r"placed \(world\)\s+9 \(90\.0 %\)", text)
    assert "o9: planner picked, world passed" in text
    assert "ledger balance" in text
    assert "ok: 10 seen" in text


def _ledger_bag(path: Path, finals: dict[str, list[str]]) -> Path:
    """A bag with only pick_events: each object detected at 1 s, then its final events."""
    f = Factory()
    events = []
    for k, (oid, names) in enumerate(finals.items()):
        events.append((1.0 + k, f.pick_event(1.0 + k, oid, "detected")))
        for j, name in enumerate(names):
            t = 1.5 + k + 0.1 * j
            events.append((t, f.pick_event(t, oid, name, cycle_time=0.5, pick_t=t)))
    return write_bag(path, {"pick_events": events}, f.store)


def test_ledger_counts_every_outcome_and_balances(tmp_path: Path) -> None:
    bag = _ledger_bag(
        tmp_path / "bag",
        {"a": ["missed"], "b": ["rejected"], "c": ["aborted"], "d": ["queued"], "e": ["picked"]},
    )
    s = summarize(load_run(bag), CONFIG)
    g = s.ledger
    assert g is not None
    assert (g.seen, g.picked, g.missed, g.rejected, g.aborted, g.queued) == (5, 1, 1, 1, 1, 1)
    assert g.balanced
    assert g.problems == ()
    assert s.world is None
    assert s.agreement is None


def test_ledger_with_two_final_outcomes_does_not_balance(tmp_path: Path) -> None:
    bag = _ledger_bag(tmp_path / "bag", {"a": ["picked"], "b": ["picked", "aborted"]})
    s = summarize(load_run(bag), CONFIG)
    assert s.ledger is not None
    assert (s.ledger.seen, s.ledger.picked, s.ledger.aborted) == (2, 2, 1)
    assert not s.ledger.balanced
    assert s.ledger.problems == ("b: 2 final outcomes (picked, aborted)",)
    assert "BROKEN: 2 seen = 2 + 0 + 0 + 1 + 0" in format_summary(s)


def test_missing_topics_are_said_not_crashed_on(tmp_path: Path) -> None:
    bag = write_run_bag(
        tmp_path / "bag", drop=("pick_events", "conveyor_sim/outcomes", "tcp_pose")
    )
    run = load_run(bag)
    assert run.missing == ["tcp_pose", "pick_events", "conveyor_sim/outcomes"]
    out = tmp_path / "report"
    s = write_report(run, out)
    assert s.ledger is None
    assert s.world is None
    assert s.cycle_time is None
    assert s.torque is not None  # joint_states are there
    assert "no data on pick_events" in s.notes
    text = format_summary(s)
    for topic in ("pick_events", "conveyor_sim/outcomes", "tcp_pose"):
        assert f"no data on {topic}" in text
    page = (out / "index.html").read_text()
    sections = dict(re.findall(r'<section id="(\w+)">(.*?)</section>', page, re.S))
    assert "no data on pick_events" in sections["picks"]
    assert "no data on pick_events" in sections["cycle_time"]
    assert "no data on tcp_pose" in sections["tool_path"]
    assert "no data on conveyor_sim/outcomes" in sections["interception_error"]
    assert "<img" in sections["torques"]
    assert "<img" not in sections["picks"]
    assert sorted(p.name for p in out.glob("*.png")) == ["torques.png"]
    assert "no data on tcp_pose" in (out / "summary.md").read_text()


def test_an_empty_bag_gives_a_report_of_notes(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", {})
    s = write_report(load_run(bag), tmp_path / "report")
    assert len(s.notes) == 8
    assert s.torque is None
    assert s.camera_objects is None
    assert "no data on joint_states" in format_summary(s)
    assert list((tmp_path / "report").glob("*.png")) == []


def test_a_path_that_is_not_a_bag_is_refused(tmp_path: Path) -> None:
    with pytest.raises(NotABagError, match="no such file"):
        load_run(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(NotABagError, match=r"empty is not a rosbag2 directory.*metadata\.yaml"):
        load_run(tmp_path / "empty")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("not: a bag\n")
    with pytest.raises(NotABagError, match="junk is not a readable rosbag2 bag"):
        load_run(junk)
    (tmp_path / "file.mcap").write_bytes(b"\x00" * 64)
    with pytest.raises(NotABagError, match=r"file\.mcap"):
        load_run(tmp_path / "file.mcap")


def test_report_files_are_written_and_self_contained(run_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    write_report(load_run(run_bag), out)
    pngs = ["picks", "cycle_time", "torques", "tool_path", "interception_error"]
    for name in [*(f"{p}.png" for p in pngs), "index.html", "summary.md"]:
        assert (out / name).stat().st_size > 1000, name
    for p in pngs:
        assert (out / f"{p}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "index.html").read_text()
    titles = re.findall(r"<h2>Figure \d: ([^<]+)</h2>", page)
    assert titles == [
        "Picks over time by outcome",
        "Cycle-time histogram",
        "Joint torques against the drive limits",
        "Tool path with pick and place points",
        "True interception error per pick",
    ]
    # every image is an embedded PNG under a heading that names it, with a caption naming it
    imgs = re.findall(r'<img src="([^"]+)" alt="([^"]+)">', page)
    assert [alt for _, alt in imgs] == titles
    assert all(src.startswith("data:image/png;base64,") for src, _ in imgs)
    for t in titles:
        assert re.search(rf"<figcaption>Figure \d: {re.escape(t)}\.", page)
    # nothing external: no URL outside the data URIs, no src/href other than data URIs
    text = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
    assert not re.search(r"(https?:|ftp:|//[a-z0-9.-]+/|url\()", text, re.I)
    assert not re.search(r'(src|href)="(?!data:)', page)
    assert "<script" not in page
    assert "<link" not in page
    md = (out / "summary.md").read_text()
    assert "| placed (world) | 9 (90.0 %) |" in md
    for p in pngs:
        assert f"]({p}.png)" in md


def test_cli_prints_the_summary_and_refuses_a_non_bag(run_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "r"
    res = subprocess.run(
        [sys.executable, "-m", "par4_planner.report", str(run_bag), "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert re.search(r"placed \(world\)\s+9 \(90\.0 %\)", res.stdout)
    assert (out / "index.html").is_file()
    bad = subprocess.run(
        [sys.executable, "-m", "par4_planner.report", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert "nope: no such file" in bad.stderr


def test_report_imports_no_ros() -> None:
    code = (
        "import sys, par4_planner.report, par4_planner.report.__main__\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')"
        " or m.split('.')[0].endswith('_msgs')]\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
