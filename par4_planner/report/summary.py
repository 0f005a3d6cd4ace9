"""The figures of a run: counts, rates, cycle times, interception error, torque, agreement.

``summarize(run, config)`` computes a ``RunSummary``; ``summary_rows`` turns it into (label, value)
rows that the terminal (``format_summary``), the Markdown and the HTML report all print. A section
whose topic is missing is ``None`` in the summary and its row says "no data on <topic>".

Definitions:

- planner ledger (pick_events): *seen* = objects with a DETECTED event; picked / missed /
  rejected / aborted = final events of that outcome; *queued* = seen objects without a final
  event. The ledger balances when seen = picked + missed + rejected + aborted + queued, which fails
  when an object has two final events or a final event without being detected.
- world (conveyor_sim/outcomes): one verdict per object; % placed = placed / judged objects.
- agreement: per object id (the world's id is the first camera id, which the planner's id equals
  for an ideal camera), the planner's last final outcome against the world's verdict: they agree
  when the planner says picked and the world says placed, or the planner says anything else and
  the world says anything but placed.
- active span: from the first object seen (first vision frame reporting an object, or the first
  ledger event) to the last verdict (world, else the last final ledger event) [s]; placed per
  minute = placed / active span × 60.
- interception error: the world's true |tool − object| at each grasp (placed, dropped and failed
  grasps) [m]; percentiles by linear interpolation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from par4_driver.model.config import RobotConfig

from .data import (
    JOINT_STATES,
    OUTCOMES,
    PICK_EVENTS,
    TCP_POSE,
    VISION,
    RunData,
)

__all__ = [
    "Agreement",
    "Ledger",
    "RunSummary",
    "Stats",
    "TorqueSummary",
    "WorldCounts",
    "final_outcomes",
    "format_summary",
    "no_data",
    "summarize",
    "summary_rows",
]

FINAL = ("picked", "missed", "rejected", "aborted")
WORLD = ("placed", "dropped", "passed", "failed_grasp")


def no_data(topic: str) -> str:
    """The note a section shows when its topic has no message."""
    return f"no data on {topic}"


@dataclass(frozen=True, slots=True)
class Stats:
    """Mean, median, 99th percentile and maximum of ``n`` samples (the samples' unit)."""

    n: int
    mean: float
    p50: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: list[float] | np.ndarray) -> Stats | None:
        """Return the statistics of the finite values, or None when there is none."""
        v = np.asarray(values, dtype=np.float64)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return None
        return cls(
            n=int(v.size),
            mean=float(v.mean()),
            p50=float(np.percentile(v, 50)),
            p99=float(np.percentile(v, 99)),
            max=float(v.max()),
        )


@dataclass(frozen=True, slots=True)
class Ledger:
    """The planner's ledger (pick_events): objects seen and their final outcomes."""

    seen: int
    picked: int
    missed: int
    rejected: int
    aborted: int
    queued: int
    problems: tuple[str, ...] = ()

    @property
    def balanced(self) -> bool:
        """Whether seen = picked + missed + rejected + aborted + queued."""
        total = self.picked + self.missed + self.rejected + self.aborted + self.queued
        return self.seen == total


@dataclass(frozen=True, slots=True)
class WorldCounts:
    """The world's verdicts (conveyor_sim/outcomes) by outcome."""

    judged: int
    placed: int
    dropped: int
    passed: int
    failed_grasp: int

    @property
    def placed_percent(self) -> float:
        """Placed objects in % of the judged ones (NaN when none was judged)."""
        return 100.0 * self.placed / self.judged if self.judged else math.nan


@dataclass(frozen=True, slots=True)
class Agreement:
    """Planner (last final outcome) against world (verdict), per object id."""

    agree: int
    disagree: int
    world_only: int  # a world verdict with no final planner outcome for that id
    planner_only: int  # a final planner outcome with no world verdict for that id
    disagreements: tuple[tuple[str, str, str], ...] = ()  # (object id, planner, world)


@dataclass(frozen=True, slots=True)
class TorqueSummary:
    """Peak |motor torque| per joint from joint_states' effort, against the drive limits [N·m]."""

    joint_names: tuple[str, ...]
    peak: tuple[float, ...]
    limit: float  # drives.torque_peak: the drives saturate there
    nominal: float  # drives.torque_nominal: the continuous rating

    @property
    def peak_percent(self) -> tuple[float, ...]:
        """Each joint's peak in % of the drive limit."""
        return tuple(100.0 * p / self.limit for p in self.peak)


@dataclass(frozen=True, slots=True)
class RunSummary:
    """The summary figures of one run; a section is None when its topic had no data."""

    bag: str
    duration: float  # [s], first to last message
    topic_counts: dict[str, int]
    camera_objects: int | None  # distinct ids in vision/objects
    ledger: Ledger | None
    world: WorldCounts | None
    active_span: float  # [s], NaN without objects
    placed_per_minute: float | None
    cycle_time: Stats | None  # [s], planner, picked cycles
    interception_error: Stats | None  # [m], world's true error at each grasp
    torque: TorqueSummary | None
    agreement: Agreement | None
    notes: tuple[str, ...] = field(default=())


def final_outcomes(run: RunData) -> dict[str, str]:
    """Object id → the planner's last final outcome name (picked/missed/rejected/aborted)."""
    out: dict[str, str] = {}
    for ev in run.pick_events:
        if ev.outcome_name in FINAL:
            out[ev.object_id] = ev.outcome_name
    return out


def _ledger(run: RunData) -> Ledger:
    detected = {e.object_id for e in run.pick_events if e.outcome_name == "detected"}
    finals: dict[str, list[str]] = {}
    for e in run.pick_events:
        if e.outcome_name in FINAL:
            finals.setdefault(e.object_id, []).append(e.outcome_name)
    counts = dict.fromkeys(FINAL, 0)
    problems = []
    for oid, names in finals.items():
        for n in names:
            counts[n] += 1
        if len(names) > 1:
            problems.append(f"{oid}: {len(names)} final outcomes ({', '.join(names)})")
        if oid not in detected:
            problems.append(f"{oid}: final outcome {names[-1]} without a detected event")
    return Ledger(
        seen=len(detected),
        queued=len(detected - set(finals)),
        problems=tuple(problems),
        **counts,
    )


def _world(run: RunData) -> WorldCounts:
    verdict = {r.object_id: r.outcome_name for r in run.outcomes}
    names = list(verdict.values())
    return WorldCounts(judged=len(verdict), **{n: names.count(n) for n in WORLD})


def _agreement(run: RunData) -> Agreement:
    planner = final_outcomes(run)
    world = {r.object_id: r.outcome_name for r in run.outcomes}
    agree = disagree = 0
    bad = []
    for oid in sorted(set(planner) & set(world)):
        if (planner[oid] == "picked") == (world[oid] == "placed"):
            agree += 1
        else:
            disagree += 1
            bad.append((oid, planner[oid], world[oid]))
    return Agreement(
        agree=agree,
        disagree=disagree,
        world_only=len(set(world) - set(planner)),
        planner_only=len(set(planner) - set(world)),
        disagreements=tuple(bad),
    )


def _active_span(run: RunData) -> float:
    starts = list(run.vision_first_seen.values()) + [e.t for e in run.pick_events[:1]]
    if run.outcomes:
        ends = [run.outcomes[-1].t]
    else:
        ends = [e.t for e in run.pick_events if e.outcome_name in FINAL][-1:]
    if not starts or not ends:
        return math.nan
    return max(ends) - min(starts)


def _torque(run: RunData, config: RobotConfig) -> TorqueSummary | None:
    eff = np.abs(run.joint_effort)
    if eff.size == 0 or not np.isfinite(eff).any():
        return None
    peak = [
        float(col[np.isfinite(col)].max()) if np.isfinite(col).any() else math.nan for col in eff.T
    ]
    return TorqueSummary(
        joint_names=run.joint_names,
        peak=tuple(peak),
        limit=config.drives.torque_peak,
        nominal=config.drives.torque_nominal,
    )


def summarize(run: RunData, config: RobotConfig) -> RunSummary:
    """Compute the summary figures of a run (definitions in this module's docstring).

    Args:
        run: the run, from ``load_run``.
        config: the robot's configuration (its ``drives`` give the torque limits).
    """
    notes = [no_data(t) for t in run.missing]
    has_picks, has_world = run.has(PICK_EVENTS), run.has(OUTCOMES)
    world = _world(run) if has_world else None
    span = _active_span(run)
    placed_rate = None
    if world is not None and math.isfinite(span) and span > 0:
        placed_rate = world.placed / span * 60.0
    torque = _torque(run, config) if run.has(JOINT_STATES) else None
    if run.has(JOINT_STATES) and torque is None:
        notes.append(f"{JOINT_STATES} carry no effort (no torque figures)")
    return RunSummary(
        bag=str(run.path),
        duration=run.duration,
        topic_counts=dict(run.topic_counts),
        camera_objects=len(run.vision_first_seen) if run.has(VISION) else None,
        ledger=_ledger(run) if has_picks else None,
        world=world,
        active_span=span,
        placed_per_minute=placed_rate,
        cycle_time=Stats.of([e.cycle_time for e in run.pick_events if e.outcome_name == "picked"])
        if has_picks
        else None,
        interception_error=Stats.of([r.interception_error for r in run.outcomes])
        if has_world
        else None,
        torque=torque,
        agreement=_agreement(run) if has_picks and has_world else None,
        notes=tuple(notes),
    )


def _f(x: float | None, fmt: str = ".1f", unit: str = "") -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:{fmt}}{unit}"


def summary_rows(s: RunSummary) -> list[tuple[str, str]]:
    """The summary as (label, value) rows, in the order every format prints them."""
    rows: list[tuple[str, str]] = [
        ("bag", s.bag),
        ("duration", _f(s.duration, ".1f", " s")),
        ("active span", _f(s.active_span, ".1f", " s")),
        (
            "camera objects",
            no_data(VISION) if s.camera_objects is None else str(s.camera_objects),
        ),
    ]
    if s.ledger is None:
        rows.append(("planner ledger", no_data(PICK_EVENTS)))
    else:
        g = s.ledger
        rows += [
            ("objects seen (planner)", str(g.seen)),
            ("picked (planner)", str(g.picked)),
            ("missed / rejected / aborted", f"{g.missed} / {g.rejected} / {g.aborted}"),
            ("still queued", str(g.queued)),
            (
                "ledger balance",
                f"{'ok' if g.balanced else 'BROKEN'}: {g.seen} seen = {g.picked} + {g.missed} + "
                f"{g.rejected} + {g.aborted} + {g.queued} (picked + missed + rejected + aborted "
                "+ queued)" + ("" if not g.problems else "; " + "; ".join(g.problems)),
            ),
        ]
    if s.world is None:
        rows.append(("world verdicts", no_data(OUTCOMES)))
    else:
        w = s.world
        rows += [
            ("objects judged (world)", str(w.judged)),
            ("placed (world)", f"{w.placed} ({_f(w.placed_percent, '.1f', ' %')})"),
            (
                "dropped / passed / failed grasp",
                f"{w.dropped} / {w.passed} / {w.failed_grasp}",
            ),
            ("placed per minute", _f(s.placed_per_minute, ".1f", " /min")),
        ]
    if s.agreement is not None:
        a = s.agreement
        text = (
            f"{a.agree} agree, {a.disagree} disagree, {a.world_only} judged by the world only, "
            f"{a.planner_only} in the ledger only"
        )
        if a.disagreements:
            text += "; " + ", ".join(f"{o}: planner {p}, world {w}" for o, p, w in a.disagreements)
        rows.append(("planner vs world", text))
    if s.ledger is not None:
        c = s.cycle_time
        rows.append(
            (
                "cycle time mean / p50 / p99",
                "no picked cycle"
                if c is None
                else f"{c.mean:.3f} / {c.p50:.3f} / {c.p99:.3f} s (n = {c.n})",
            )
        )
    if s.world is not None:
        e = s.interception_error
        rows.append(
            (
                "interception error p50 / p99 / max",
                "no grasp"
                if e is None
                else f"{e.p50 * 1e3:.2f} / {e.p99 * 1e3:.2f} / {e.max * 1e3:.2f} mm (n = {e.n})",
            )
        )
    if s.torque is None:
        missing = no_data(JOINT_STATES) in s.notes
        rows.append(("peak |torque|", no_data(JOINT_STATES) if missing else "no effort"))
    else:
        t = s.torque
        for name, peak, pct in zip(t.joint_names, t.peak, t.peak_percent, strict=True):
            rows.append(
                (
                    f"peak |torque| {name}",
                    f"{_f(peak, '.1f')} N·m ({_f(pct, '.0f')} % of the {t.limit:.1f} N·m limit)",
                )
            )
    if no_data(TCP_POSE) in s.notes:
        rows.append(("tool path", no_data(TCP_POSE)))
    return rows


def format_summary(summary: RunSummary) -> str:
    """Return the summary as aligned text lines for a terminal."""
    rows = summary_rows(summary)
    width = max(len(label) for label, _ in rows)
    lines = [f"{label:<{width}}  {value}" for label, value in rows]
    lines += [f"note: {n}" for n in summary.notes]
    return "\n".join(lines)
