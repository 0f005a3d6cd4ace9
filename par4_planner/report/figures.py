"""The report's plots, rendered to PNG bytes with matplotlib's Agg canvas (no display, no pyplot).

Each ``Plot`` names its figure (title, caption, file name) and holds its PNG, or, when the topic
it needs has no data, ``png = None`` and a note "no data on <topic>". Times are seconds from the
run start, positions metres (plotted in mm where said) in ``par4_base``, torques N·m at the arm.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .data import JOINT_STATES, OUTCOMES, PICK_EVENTS, TCP_POSE, RunData
from .summary import FINAL, WORLD, RunSummary, no_data

__all__ = ["Plot", "make_plots"]

DPI = 90
COLORS = {
    "placed": "tab:green",
    "dropped": "tab:red",
    "passed": "tab:gray",
    "failed_grasp": "tab:purple",
    "picked": "tab:green",
    "missed": "tab:gray",
    "rejected": "tab:orange",
    "aborted": "tab:red",
}


@dataclass(frozen=True, slots=True)
class Plot:
    """One figure of the report.

    Attributes:
        key: short identifier ("picks", "cycle_time", ...).
        title: the heading the report gives it.
        caption: one or two sentences saying what it shows (units, frames).
        filename: the PNG's file name in the report directory.
        png: the rendered PNG, or None when there was no data (then ``note`` says why).
        note: "no data on <topic>" (or similar) when ``png`` is None.
    """

    key: str
    title: str
    caption: str
    filename: str
    png: bytes | None
    note: str = ""


def _render(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _cumulative(ax: Axes, times: list[float], end: float, **kw: object) -> None:
    t = np.sort(np.asarray(times, dtype=np.float64))
    n = np.arange(1, t.size + 1)
    ax.step(np.r_[0.0, t, max(end, t[-1])], np.r_[0, n, n[-1]], where="post", **kw)  # type: ignore[arg-type]


def _picks(run: RunData, s: RunSummary) -> bytes | str:
    if not run.has(PICK_EVENTS) and not run.has(OUTCOMES):
        return f"{no_data(PICK_EVENTS)} and {no_data(OUTCOMES)}"
    fig = Figure(figsize=(10, 4.5), constrained_layout=True)
    ax = fig.subplots()
    for name in WORLD:
        t = [r.t for r in run.outcomes if r.outcome_name == name]
        if t:
            _cumulative(ax, t, run.duration, color=COLORS[name], lw=2, label=f"world: {name}")
    for name in FINAL:
        t = [e.t for e in run.pick_events if e.outcome_name == name]
        if t:
            _cumulative(
                ax, t, run.duration, color=COLORS[name], lw=1.2, ls="--", label=f"planner: {name}"
            )
    missing = [no_data(t) for t in (PICK_EVENTS, OUTCOMES) if not run.has(t)]
    ax.set(
        xlabel="t [s] from the run start",
        ylabel="objects (cumulative)",
        title="picks over time by outcome" + (f" ({', '.join(missing)})" if missing else ""),
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return _render(fig)


def _cycle_time(run: RunData, s: RunSummary) -> bytes | str:
    if not run.has(PICK_EVENTS):
        return no_data(PICK_EVENTS)
    ct = np.array([e.cycle_time for e in run.pick_events if e.outcome_name == "picked"])
    ct = ct[np.isfinite(ct)]
    if ct.size == 0:
        return f"no picked cycle with a cycle time on {PICK_EVENTS}"
    fig = Figure(figsize=(8, 4), constrained_layout=True)
    ax = fig.subplots()
    ax.hist(ct, bins=min(30, max(5, ct.size // 2)), color="tab:blue", alpha=0.8)
    if s.cycle_time is not None:
        for v, ls, lab in ((s.cycle_time.p50, "-", "p50"), (s.cycle_time.p99, "--", "p99")):
            ax.axvline(v, color="k", ls=ls, label=f"{lab} {v:.3f} s")
    ax.set(xlabel="cycle time [s]", ylabel="picked cycles", title="cycle time (planner)")
    ax.legend(fontsize=8)
    return _render(fig)


def _torques(run: RunData, s: RunSummary) -> bytes | str:
    if not run.has(JOINT_STATES):
        return no_data(JOINT_STATES)
    if s.torque is None:
        return f"{JOINT_STATES} carry no effort"
    fig = Figure(figsize=(10, 7), constrained_layout=True)
    axes = fig.subplots(4, 1, sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(run.joint_t, run.joint_effort[:, j], lw=0.8, color="tab:blue", label="torque")
        for sign in (1, -1):
            ax.axhline(
                sign * s.torque.limit,
                color="tab:red",
                ls="-",
                lw=1,
                label="drive limit (peak)" if sign > 0 else None,
            )
            ax.axhline(
                sign * s.torque.nominal,
                color="tab:orange",
                ls="--",
                lw=1,
                label="nominal" if sign > 0 else None,
            )
        ax.set_ylabel(f"{run.joint_names[j]} [N·m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right", ncol=3)
    axes[0].set_title("joint torques (effort) against the drive limits")
    axes[-1].set_xlabel("t [s] from the run start")
    return _render(fig)


def _points(values: list[tuple[float, float, float]]) -> np.ndarray:
    p = np.asarray(values, dtype=np.float64).reshape(-1, 3)
    return p[np.isfinite(p).all(axis=1)]


def _tool_path(run: RunData, s: RunSummary) -> bytes | str:
    if not run.has(TCP_POSE):
        return no_data(TCP_POSE)
    picks = _points([r.grasp_position for r in run.outcomes])
    places = _points([r.release_position for r in run.outcomes])
    fig = Figure(figsize=(10, 5), constrained_layout=True)
    axes = fig.subplots(1, 2)
    for ax, (i, j, lab) in zip(axes, ((0, 1, "y"), (0, 2, "z")), strict=True):
        p = run.tcp_position
        ax.plot(p[:, i], p[:, j], lw=0.6, color="tab:blue", alpha=0.7, label="tool path")
        if picks.size:
            ax.plot(picks[:, i], picks[:, j], "o", ms=5, color="tab:green", label="pick (grasp)")
        if places.size:
            ax.plot(
                places[:, i], places[:, j], "s", ms=5, color="tab:red", label="place (release)"
            )
        ax.set(xlabel="x [m]", ylabel=f"{lab} [m]", title=f"tool path x-{lab} (par4_base)")
        ax.grid(alpha=0.3)
        if lab == "y":
            ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=8)
    if not run.has(OUTCOMES):
        axes[1].text(0.02, 0.02, no_data(OUTCOMES), transform=axes[1].transAxes, fontsize=8)
    return _render(fig)


def _interception(run: RunData, s: RunSummary) -> bytes | str:
    if not run.has(OUTCOMES):
        return no_data(OUTCOMES)
    grasped = [r for r in run.outcomes if np.isfinite(r.interception_error)]
    if not grasped or s.interception_error is None:
        return f"no grasp on {OUTCOMES}"
    err_mm = np.array([r.interception_error for r in grasped]) * 1e3
    fig = Figure(figsize=(10, 4), constrained_layout=True)
    ax = fig.subplots()
    for name in WORLD:
        idx = [k for k, r in enumerate(grasped) if r.outcome_name == name]
        if idx:
            ax.plot(idx, err_mm[idx], "o", ms=4, color=COLORS[name], label=name)
    p99 = s.interception_error.p99 * 1e3
    ax.axhline(p99, color="k", ls="--", label=f"p99 {p99:.2f} mm")
    ax.set(
        xlabel="grasp number (time order)",
        ylabel="interception error [mm]",
        title="true interception error per pick (world)",
    )
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _render(fig)


_PLOTS: tuple[tuple[str, str, str, Callable[[RunData, RunSummary], bytes | str]], ...] = (
    (
        "picks",
        "Picks over time by outcome",
        "Cumulative number of objects per outcome: the world's verdicts (solid, "
        "conveyor_sim/outcomes) and the planner's final ledger outcomes (dashed, pick_events), "
        "against time from the run start [s].",
        _picks,
    ),
    (
        "cycle_time",
        "Cycle-time histogram",
        "Pick-and-place cycle time [s] of every cycle the planner reports as picked "
        "(pick_events), with its median and 99th percentile.",
        _cycle_time,
    ),
    (
        "torques",
        "Joint torques against the drive limits",
        "Motor torque at the arm [N·m] per joint (joint_states effort) against the drive limit "
        "(drives.torque_peak, solid) and the nominal torque (drives.torque_nominal, dashed).",
        _torques,
    ),
    (
        "tool_path",
        "Tool path with pick and place points",
        "Tool point (tcp_pose) in par4_base [m], seen from above (x-y) and from the side (x-z), "
        "with the world's true object positions at each grasp (pick) and the release points "
        "(place).",
        _tool_path,
    ),
    (
        "interception_error",
        "True interception error per pick",
        "The world's true |tool − object| at each grasp [mm] (conveyor_sim/outcomes), in time "
        "order, coloured by verdict, with the 99th percentile.",
        _interception,
    ),
)


def make_plots(run: RunData, summary: RunSummary) -> list[Plot]:
    """Render every figure of the report (a figure without data has ``png = None`` and a note)."""
    plots = []
    for key, title, caption, fn in _PLOTS:
        out = fn(run, summary)
        png, note = (out, "") if isinstance(out, bytes) else (None, out)
        plots.append(Plot(key, title, caption, f"{key}.png", png, note))
    return plots
