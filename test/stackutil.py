"""What the stack tests share: the params file of a test stack and the planner's ledger checked
against the world's verdicts (test/conveyor/test_stack_ros.py, test/bags)."""

from __future__ import annotations

import collections
from collections.abc import Sequence
from dataclasses import dataclass

import yaml
from rosutil import REPO

FINAL = {"picked", "missed", "rejected", "aborted"}


def stack_params(tmp_path, fidelity: str, sim: dict, planner: dict | None = None) -> str:
    """config/nodes.yaml for a test stack: the driver started and tolerant of this loaded
    machine's stalls, publishing joint_states at 100 Hz, the mock at ``fidelity``, the world
    with ``sim`` and the planner with ``planner`` on top."""
    data = yaml.safe_load((REPO / "config" / "nodes.yaml").read_text())
    data["par4_planner"]["ros__parameters"].update(planner or {})
    d = data["par4_driver"]["ros__parameters"]
    d["auto_start"] = True
    d["max_period"] = 0.2  # the loop watchdog is tested on its own (2 shared cores here)
    d["max_overruns_per_s"] = 1000
    d["hardware"]["fidelity"] = fidelity
    # joint_states at 100 Hz, not 250: three Python processes take every one of them (driver,
    # world, and the state node where it runs) on this machine's two shared cores, whose host
    # takes a varying share of them (a 0.85 s CPU-bound loop took 1.06-1.21 s of wall time
    # on the idle machine); the world judges a grasp on the first joint state after the
    # vacuum closes, which at 10 ms spacing is inside the dwell (bench/bench_judge.py)
    d["joint_states_rate"] = 100.0
    # the world judges a grasp from the joint states around it: on this loaded machine the
    # 250 Hz stream arrives with gaps beyond the default 20 ms (the grasp is then not judged)
    w = data["par4_conveyor_sim"]["ros__parameters"]
    w.update({"max_joint_gap": 0.05, "grasp_wait": 0.5})
    w.update(sim)
    out = tmp_path / "nodes.yaml"
    out.write_text(yaml.safe_dump(data))
    return str(out)


@dataclass(frozen=True)
class Ledger:
    """The world's verdict and the planner's final outcome per object.

    Attributes:
        world: object id → the world's last verdict name (placed, dropped, passed ...).
        final: object id → the planner's final outcome name (picked, missed ...).
        seen: the ids the planner reported detected.
        disagree: placed by the world but not picked by the planner's account.
        wrong: picked by the planner's account but not placed by the world.
    """

    world: dict[str, str]
    final: dict[str, str]
    seen: set[str]
    disagree: list[str]
    wrong: list[str]

    @property
    def placed(self) -> int:
        """Objects the world says were placed."""
        return sum(v == "placed" for v in self.world.values())

    def summary(self) -> str:
        """Counts of both sides, one line."""
        return (
            f"world: {collections.Counter(self.world.values())}; planner: "
            f"{collections.Counter(self.final.values())}"
        )


def ledger(events: Sequence, outcomes: Sequence) -> Ledger:
    """Compare the planner's ``pick_events`` with the world's ``conveyor_sim/outcomes``."""
    world = {o.object_id: o.outcome_name for o in outcomes}
    final = {e.object_id: e.outcome_name for e in events if e.outcome_name in FINAL}
    seen = {e.object_id for e in events if e.outcome_name == "detected"}
    disagree = sorted(o for o, v in world.items() if v == "placed" and final.get(o) != "picked")
    wrong = sorted(o for o, f in final.items() if f == "picked" and world.get(o) != "placed")
    return Ledger(world, final, seen, disagree, wrong)


def last_events(events: Sequence) -> dict:
    """Each object's newest ``pick_events`` event (a re-target is one more ``accepted`` of the
    same object: count states per object, not events)."""
    last: dict = {}
    for e in list(events):  # a copy: the subscription appends meanwhile
        last[e.object_id] = e
    return last


def explain(events: Sequence, outcomes: Sequence, object_ids: Sequence[str]) -> str:
    """Each object's story, for a failure message that can be read in a CI log: the world's
    verdicts with their reasons and errors, and the planner's events with theirs."""

    def t_of(stamp) -> float:
        return stamp.sec + stamp.nanosec * 1e-9

    lines = []
    for oid in object_ids:
        lines.append(f"{oid}:")
        for o in outcomes:
            if o.object_id == oid:
                lines.append(
                    f"  world {o.outcome_name} at {t_of(o.header.stamp):.3f}: {o.reason!r} "
                    f"(error {o.interception_error * 1e3:.2f} mm)"
                )
        for e in events:
            if e.object_id == oid:
                lines.append(
                    f"  planner {e.outcome_name} at {t_of(e.header.stamp):.3f}: {e.reason!r}"
                )
    return "\n".join(lines)
