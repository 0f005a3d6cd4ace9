"""Motion benchmark on the Adept cycle (25 mm up, 305 mm across, 25 mm down, and back).

All rows come from this run. Baselines: the half ellipse + sine/ramp (Codourey, the thesis's
baseline), a straight-line Ruckig move with stops at the corners, the acceleration-only lower
bound computed by the code (MOTION.md: 0.234 s at 150 m/s²), and the thesis's figures.
Targets: time-optimal round trip ≤ 0.248 s at j_max = 1e5 and ≤ 1.10 × bound at 5e4 (issue 4);
adaptive −50 % peak torque vs the half ellipse at equal cycle time (thesis −55 %); the best law
≥ −60 % (issue 9); every jerk claim holds (path jerk ≤ j_max; Cartesian jerk when bounded);
planning ≤ 2 ms (adaptive) and ≤ 20 ms (time-optimal) median for a full cycle resolved at 1 kHz.
Bounds are converged: ds is halved until the figure moves < 0.5 % (the study is printed), and
peaks are exact (``Trajectory.peaks``), not read off the 1 ms samples. Writes a PNG like Fig. 4.8.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from itertools import pairwise

import numpy as np
from benchlib import RESULTS, report

from par4_driver.control.moves import AxisLimits
from par4_driver.errors import PlanningError
from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_planner.motion.cycle import Law, MoveOptions, PathShape, plan_move
from par4_planner.motion.paths import cycle_path
from par4_planner.motion.ruckig_moves import cartesian_move
from par4_planner.motion.timelaws import CubicLaw
from par4_planner.motion.topp import (
    ToppLimits,
    cartesian_jerk_peak,
    time_optimal_law,
    time_scaled,
    torque_minimal_law,
)
from par4_planner.motion.trajectory import PathTrajectory

A_MAX, J_MAX = 150.0, 1e5
Z = -0.7
PICK = np.array([-0.1525, 0.0, Z, 0.0])
PLACE = np.array([0.1525, 0.0, Z, 0.0])


def median_planning_time(config, dyn, opts, n: int = 15) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        plan_move(config, PICK, PLACE, opts, dynamics=dyn)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def ruckig_adept(dyn):
    """Baseline #3: straight Cartesian lines up / across / down, stopping at each corner."""
    up = np.array([0.0, 0.0, 0.025, 0.0])
    pts = [PICK, PICK + up, PLACE + up, PLACE]
    lim = AxisLimits(10.0, A_MAX, J_MAX)
    moves = [cartesian_move(a, b, lim, dyn) for a, b in pairwise(pts)]
    return sum(m.duration for m in moves), moves


def peaks(trajectories):
    """Exact peaks (``Trajectory.peaks``) over consecutive moves: |a|, |j|, joint speed, τ (4,)."""
    p = [tr.peaks() for tr in trajectories]
    acc = max(x.acceleration for x in p)
    jerk = max(x.jerk for x in p)
    qd = max(x.joint_speed for x in p)
    tau = np.max([x.torque for x in p], axis=0)
    return acc, jerk, qd, tau


def main() -> int:
    base = load_robot_config()
    rows = []
    data: dict = {}
    laws = [
        ("half ellipse + sine/ramp", MoveOptions(law=Law.SINE_RAMP, a_max=A_MAX, corner=0.025)),
        ("clothoids + adaptive", MoveOptions(law=Law.ADAPTIVE, a_max=A_MAX)),
        ("clothoids + time-optimal", MoveOptions(law=Law.TIME_OPTIMAL, a_max=A_MAX, j_max=J_MAX)),
    ]
    for payload in (0.1, 2.0):
        cfg = base.with_payload(payload)
        dyn = Dynamics(cfg)
        for name, opts in laws:
            opts = replace(opts, check_limits=False)
            move = plan_move(cfg, PICK, PLACE, opts, dynamics=dyn)
            acc, jerk, qd, tau = peaks([move.trajectory])
            plan = median_planning_time(cfg, dyn, opts) if payload == 0.1 else float("nan")
            rows.append(
                [name, payload, 2 * move.duration, acc, jerk, qd, *tau.round(1), plan * 1e3]
            )
            data[(name, payload)] = move
        T, samples = ruckig_adept(dyn)
        acc, jerk, qd, tau = peaks(samples)
        rows.append(
            [
                "Ruckig straight lines, stops",
                payload,
                2 * T,
                acc,
                jerk,
                qd,
                *tau.round(1),
                float("nan"),
            ]
        )
    report(
        "motion_adept_cycle",
        [
            "law",
            "payload kg",
            "round trip s",
            "peak |a| m/s2",
            "peak |j| m/s3",
            "peak qd rad/s",
            "tau1 Nm",
            "tau2",
            "tau3",
            "tau4",
            "plan ms (median)",
        ],
        rows,
        torque_limit_peak=base.drives.torque_peak,
        torque_nominal=base.drives.torque_nominal,
    )

    # ---- the acceleration-only bound, converged (full a_max, no jerk bound) ----------------
    cfg = base.with_payload(0.1)
    dyn = Dynamics(cfg)
    path = cycle_path(PICK[:3], PLACE[:3], rise=0.0, corner=0.025)

    def accel_bound(ds: float, fraction: float = 1.0) -> float:
        law = time_optimal_law(
            path, cfg, ToppLimits(A_MAX, 1e12), dyn=dyn, ds=ds, accel_fraction=fraction
        )
        return 2 * law.duration

    conv, bound = converge(accel_bound, 1e-3)
    report(
        "motion_accel_bound_convergence",
        ["ds m", "round trip s", "change %"],
        conv,
        at_99_percent_a_max=accel_bound(conv[-1][0], 0.99),
        note="time-optimal law at the full a_max = 150 m/s², jerk unbounded; ds halved until "
        "the figure moves < 0.5 %",
    )

    # ---- jerk: the path-jerk bound j_max, and the tool's Cartesian jerk ---------------------
    sweep = []
    for j in (5e3, 1e4, 2e4, 5e4, 1e5, 2e5):
        law = time_optimal_law(path, cfg, ToppLimits(A_MAX, j), kin=dyn.kin, dyn=dyn)
        T = 2 * law.duration
        t = np.linspace(0.0, law.duration, 40001)
        path_jerk = float(np.abs(law.evaluate(t)[3]).max())
        cart = cartesian_jerk_peak(path, law)
        t0 = time.perf_counter()
        bounded = time_optimal_law(
            path, cfg, ToppLimits(A_MAX, j, cartesian_jerk=j), kin=dyn.kin, dyn=dyn
        )
        plan_b = time.perf_counter() - t0
        cart_b = cartesian_jerk_peak(path, bounded)
        ok = path_jerk <= j * (1 + 1e-6) and cart_b <= j * (1 + 1e-6)
        sweep.append(
            [f"{j:.0e}", T, T / bound, path_jerk / j, cart, cart / j,
             2 * bounded.duration, cart_b / j, plan_b * 1e3, "PASS" if ok else "FAIL"]
        )  # fmt: skip
    report(
        "motion_jerk_sweep",
        [
            "j_max m/s3",
            "round trip s",
            "/ accel-only bound",
            "path jerk / j_max",
            "Cartesian jerk m/s3",
            "Cartesian / j_max",
            "round trip, Cartesian jerk <= j_max",
            "its Cartesian / j_max",
            "plan ms",
            "claims hold",
        ],
        sweep,
        bound=bound,
        note="j_max bounds the path jerk |s'''|; the tool's Cartesian jerk adds curvature terms. "
        "The last columns bound the Cartesian jerk itself (ToppLimits.cartesian_jerk).",
    )
    t1e5 = next(r[1] for r in sweep if r[0] == "1e+05")
    t5e4 = next(r[1] for r in sweep if r[0] == "5e+04")
    adaptive_plan = rows[1][-1]
    topp_plan = rows[2][-1]

    # ---- torque at equal cycle time (thesis Fig. 4.8: -55 %) --------------------------------
    ell = plan_move(
        cfg, PICK, PLACE, MoveOptions(law=Law.SINE_RAMP, a_max=A_MAX, check_limits=False),
        dynamics=dyn,
    )  # fmt: skip
    T_eq = ell.duration
    free = ToppLimits(2000.0, 1e8)  # acceleration and jerk out of the way: the physical bound

    def bound_at(ds: float) -> float:
        law, _ = torque_minimal_law(path, cfg, T_eq, free, dyn=dyn, ds=ds)
        return float(PathTrajectory(path, law, dyn).peaks().torque.max())

    tconv, _ = converge(bound_at, 2e-3)
    ds_conv = tconv[-1][0]
    report(
        "motion_torque_bound_convergence",
        ["ds m", "achieved peak torque Nm", "change %"],
        tconv,
        note="torque-minimal law on the clothoid Adept path at the half ellipse's time "
        f"({T_eq:.5f} s one way), a_max and j_max out of the way; ds halved until the achieved "
        "peak moves < 0.5 %",
    )
    eq_rows = []
    for label, rise in (
        ("Adept h1=0 h2=25 mm", 0.0),
        ("Fig. 4.8 h1=h2=25 mm", 0.025),
    ):
        for fv_label, fv in (("f_v 0.0204", None), ("f_v 20.4 (Table 3.1 as printed)", 20.4)):
            if fv is not None and rise > 0:
                continue
            c = cfg if fv is None else replace(cfg, dynamics=replace(cfg.dynamics, f_v=fv))
            d = Dynamics(c)
            eq_rows += equal_time_rows(label, fv_label, c, d, rise, ds_conv)
    report(
        "motion_equal_time_torque",
        [
            "cycle",
            "friction",
            "path",
            "law",
            "round trip s",
            "baseline peak tau",
            "law peak tau",
            "reduction %",
            "peak |a| m/s2",
            "peak |j| m/s3",
            "note",
        ],
        eq_rows,
        thesis_reduction_percent=55,
        baseline="half ellipse + sine/ramp at a_max = 150 m/s² (Codourey); peaks exact "
        "(Trajectory.peaks), not the 1 ms samples",
    )

    def reduction(path_name: str, law_name: str, cycle: str = "Adept") -> float:
        return next(
            r[7]
            for r in eq_rows
            if r[0].startswith(cycle) and r[1] == "f_v 0.0204" and r[2] == path_name
            and r[3] == law_name and r[7] == r[7]
        )  # fmt: skip

    red_adaptive = reduction("clothoid", "adaptive")
    best = max(
        (r for r in eq_rows if r[0].startswith("Adept") and r[1] == "f_v 0.0204"
         and not r[3].startswith("bound") and r[7] == r[7]),
        key=lambda r: r[7],
    )  # fmt: skip
    red_bound_clothoid = reduction("clothoid", "bound: torque-minimal, a and j free")
    red_bound_ellipse = reduction("half ellipse", "bound: torque-minimal, a and j free")

    verdict = [
        ["accel-only bound (code, full a_max, converged) s", bound, 0.234, "MOTION.md", "",
         "PASS" if abs(bound - 0.234) < 0.003 else "FAIL"],
        ["time-optimal round trip @1e5 s", t1e5, 0.248, "Par4 prototype", "<= 0.248",
         "PASS" if t1e5 <= 0.248 else "FAIL"],
        ["time-optimal round trip @5e4 / bound", t5e4 / bound, 1.10, "", "<= 1.10",
         "PASS" if t5e4 / bound <= 1.10 else "FAIL"],
        ["jerk claims (path jerk, Cartesian when bounded)",
         sum(r[-1] == "PASS" for r in sweep), len(sweep), "sweep rows", "all",
         "PASS" if all(r[-1] == "PASS" for r in sweep) else "FAIL"],
        ["adaptive torque reduction % (equal time, clothoid)", red_adaptive, 55,
         "thesis Fig. 4.8", ">= 50",
         "PASS" if red_adaptive >= 50 else "FAIL: short of the thesis (see note)"],
        [f"best law reduction % ({best[3]}, {best[2]})", best[7], "", "half ellipse + sine/ramp",
         ">= 60", "PASS" if best[7] >= 60 else "FAIL"],
        ["physical bound % (any law, clothoid path)", red_bound_clothoid, 55, "thesis Fig. 4.8",
         "", "reachable" if red_bound_clothoid >= 55 else "thesis figure above this path's bound"],
        ["physical bound % (any law, half-ellipse path)", red_bound_ellipse, "", "", "", ""],
        ["adaptive planning ms (median)", adaptive_plan, "", "", "<= 2",
         "PASS" if adaptive_plan <= 2 else "FAIL"],
        ["time-optimal planning ms (median)", topp_plan, "", "", "<= 20",
         "PASS" if topp_plan <= 20 else "FAIL"],
    ]  # fmt: skip
    report(
        "motion_targets",
        ["quantity", "par4", "baseline", "baseline is", "target", "verdict"],
        verdict,
        note="The adaptive law needs a_max ~ 260 m/s² to take the half ellipse's time on the "
        "clothoid path (it takes 0.315 s round trip at 150); the half ellipse + sine/ramp itself "
        "peaks at ~317 m/s² incl. centripetal. At equal time the adaptive law saves ~13 %, not "
        "the thesis's 55 %; even the physical bound on the clothoid path is -52.7 %. The -55 % is "
        "beaten only by the torque-minimal law on the half ellipse (the path is not the limit).",
    )
    plot(data, cfg)
    return 0


def converge(fn, ds0: float, tol: float = 0.005, max_halvings: int = 7) -> tuple[list, float]:
    """Halve ds from ``ds0`` until ``fn(ds)`` moved < ``tol`` (relative) twice in a row (one
    small step can be luck: the grid's error is not monotone); rows and the last value."""
    rows, prev, ds, small = [], None, ds0, 0
    for _ in range(max_halvings + 1):
        v = fn(ds)
        change = float("nan") if prev is None else 100 * abs(v - prev) / abs(prev)
        rows.append([ds, v, change])
        small = small + 1 if prev is not None and abs(v - prev) < tol * abs(prev) else 0
        if small == 2:
            return rows, v
        prev, ds = v, ds / 2
    raise RuntimeError(f"not converged after {max_halvings} halvings: {rows}")


def equal_time_rows(label, fv_label, c, d, rise, ds_bound) -> list[list]:
    """Peak torque of every law on both paths at the half ellipse + sine/ramp's cycle time."""
    base_opts = MoveOptions(law=Law.SINE_RAMP, rise=rise, a_max=A_MAX, check_limits=False)
    ell = plan_move(c, PICK, PLACE, base_opts, dynamics=d)
    T = ell.duration
    tau_b = float(ell.trajectory.peaks().torque.max())
    rows = []

    def row(shape, law_name, traj, note=""):
        assert abs(traj.duration - T) < 1e-6 * T, (law_name, traj.duration, T)
        pk = traj.peaks()
        tau = float(pk.torque.max())
        rows.append([label, fv_label, shape.value.replace("_", " "), law_name, 2 * T, tau_b, tau,
                     100 * (1 - tau / tau_b), pk.acceleration, pk.jerk, note])  # fmt: skip

    for shape in (PathShape.HALF_ELLIPSE, PathShape.CLOTHOID):
        common = {"rise": rise, "path": shape, "check_limits": False}
        sr = plan_move(
            c, PICK, PLACE, MoveOptions(law=Law.SINE_RAMP, duration=T, **common), dynamics=d
        )
        row(shape, "sine/ramp", sr.trajectory, "the baseline" if shape.value == "half_ellipse"
            else "")  # fmt: skip
        for law in (Law.ADAPTIVE, Law.TIME_OPTIMAL):
            # scale the law's acceleration bound until it takes the baseline's time, then slow
            # it uniformly onto that time exactly (the last 1e-5 of the bisection)
            lo, hi = 10.0, 3000.0
            for _ in range(40):
                m = math.sqrt(lo * hi)
                mv = plan_move(
                    c, PICK, PLACE, MoveOptions(law=law, a_max=m, j_max=1e5, **common), dynamics=d
                )
                lo, hi = (m, hi) if mv.duration > T else (lo, m)
            mv = plan_move(
                c, PICK, PLACE, MoveOptions(law=law, a_max=hi, j_max=1e5, **common), dynamics=d
            )
            traj = mv.trajectory
            if isinstance(traj.law, CubicLaw):  # time-optimal: a_max → duration has small steps
                traj = PathTrajectory(traj.path, time_scaled(traj.law, T), d)
            note = f"a_max {hi:.1f}" + ("" if law is Law.ADAPTIVE else ", j_max 1e5 (path)")
            row(shape, law.value, traj, note)
        path = plan_move(
            c, PICK, PLACE, MoveOptions(law=Law.ADAPTIVE, **common), dynamics=d
        ).trajectory.path
        for j in (1e5, 1e6):
            try:
                law, tau = torque_minimal_law(path, c, T, ToppLimits(2000.0, j), dyn=d)
            except PlanningError as err:
                rows.append([label, fv_label, shape.value.replace("_", " "), "torque-minimal",
                             2 * T, tau_b, float("nan"), float("nan"), float("nan"), float("nan"),
                             f"j_max {j:.0e} (path): infeasible: {str(err)[-40:]}"])  # fmt: skip
                continue
            row(shape, "torque-minimal", PathTrajectory(path, law, d), f"j_max {j:.0e} (path)")
        law, tau = torque_minimal_law(path, c, T, ToppLimits(2000.0, 1e8), dyn=d, ds=ds_bound)
        row(shape, "bound: torque-minimal, a and j free", PathTrajectory(path, law, d),
            f"ds {ds_bound:.3g} m, solved at {tau:.1f} N m")  # fmt: skip
    return rows


def plot(data, cfg) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(15, 8), constrained_layout=True)
    colors = {
        "half ellipse + sine/ramp": "tab:red",
        "clothoids + adaptive": "tab:blue",
        "clothoids + time-optimal": "tab:green",
    }
    for (name, payload), move in data.items():
        if payload != 0.1:
            continue
        s = move.samples
        c = colors[name]
        ax[0, 0].plot(s.X[:, 0], s.X[:, 2], color=c, label=name)
        ax[0, 1].plot(s.t, s.cartesian_speed, color=c)
        ax[0, 2].plot(s.t, s.cartesian_acceleration, color=c)
        ax[1, 0].plot(s.t, s.cartesian_jerk / 1e3, color=c)
        ax[1, 1].plot(s.t, s.tau[:, 0], color=c, label=f"{name} motor 1")
        ax[1, 1].plot(s.t, s.tau[:, 2], color=c, ls="--")
        ax[1, 2].plot(s.t, s.qd, color=c, lw=0.8)
    for lim in (cfg.drives.torque_peak, -cfg.drives.torque_peak):
        ax[1, 1].axhline(lim, color="k", ls=":")
    ax[0, 0].set(title="path (x, z) [m]", xlabel="x [m]", ylabel="z [m]")
    ax[0, 0].set_aspect("equal")
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].set(title="speed [m/s]", xlabel="t [s]")
    ax[0, 2].set(title="|a| incl. centripetal [m/s²]", xlabel="t [s]")
    ax[1, 0].set(title="|jerk| [10³ m/s³]", xlabel="t [s]")
    ax[1, 1].set(title="torque motors 1 (—) and 3 (--) [N m], peak limit dotted", xlabel="t [s]")
    ax[1, 2].set(title="joint speeds [rad/s]", xlabel="t [s]")
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "motion_adept_cycle.png"
    fig.suptitle("Adept cycle, one way, 0.1 kg, a_max = 150 m/s² (cf. thesis Fig. 4.8)")
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


if __name__ == "__main__":
    raise SystemExit(main())
