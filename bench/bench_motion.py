"""Motion benchmark on the Adept cycle (25 mm up, 305 mm across, 25 mm down, and back).

All rows come from this run. Baselines: the half ellipse + sine/ramp (Codourey, the thesis's
baseline), a straight-line Ruckig move with stops at the corners, the acceleration-only lower
bound computed by the code (MOTION.md: 0.234 s at 150 m/s²), and the thesis's figures.
Targets (issue 4): time-optimal round trip ≤ 0.248 s at j_max = 1e5 and ≤ 1.10 × bound at 5e4;
adaptive −50 % peak torque vs the half ellipse at equal cycle time; planning ≤ 2 ms (adaptive)
and ≤ 20 ms (time-optimal) median for a full cycle resolved at 1 kHz. Writes a PNG like Fig. 4.8.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from itertools import pairwise

import numpy as np
from benchlib import RESULTS, report

from par4_driver.config import load_robot_config
from par4_driver.dynamics import Dynamics
from par4_planner.cycle import Law, MoveOptions, plan_move
from par4_planner.paths import cycle_path
from par4_planner.ruckig_moves import AxisLimits, cartesian_move
from par4_planner.topp import ToppLimits, time_optimal_law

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
    samples = [m.sample(1e-3) for m in moves]
    return sum(m.duration for m in moves), samples


def peaks(samples_list):
    acc = max(s.cartesian_acceleration.max() for s in samples_list)
    jerk = max(s.cartesian_jerk.max() for s in samples_list)
    qd = max(np.abs(s.qd).max() for s in samples_list)
    tau = np.max([np.abs(s.tau).max(axis=0) for s in samples_list], axis=0)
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
            acc, jerk, qd, tau = peaks([move.samples])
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

    # ---- targets --------------------------------------------------------------------------
    cfg = base.with_payload(0.1)
    dyn = Dynamics(cfg)
    path = cycle_path(PICK[:3], PLACE[:3], rise=0.0, corner=0.025)
    bound = (
        2
        * time_optimal_law(
            path, cfg, ToppLimits(A_MAX, 1e12), kin=dyn.kin, dyn=dyn, ds=2.5e-4
        ).duration
    )
    sweep = []
    for j in (5e3, 1e4, 2e4, 5e4, 1e5, 2e5):
        T = 2 * time_optimal_law(path, cfg, ToppLimits(A_MAX, j), kin=dyn.kin, dyn=dyn).duration
        sweep.append([f"{j:.0e}", T, T / bound])
    report(
        "motion_jerk_sweep",
        ["j_max m/s3", "round trip s", "/ accel-only bound"],
        sweep,
        bound=bound,
    )
    t1e5 = next(r[1] for r in sweep if r[0] == "1e+05")
    t5e4 = next(r[1] for r in sweep if r[0] == "5e+04")
    adaptive_plan = rows[1][-1]
    topp_plan = rows[2][-1]

    # ---- torque at equal cycle time (thesis Fig. 4.8: -55 %) --------------------------------
    eq_rows = []
    for label, rise in (
        ("Adept h1=0 h2=25 mm, ellipse 25 mm", 0.0),
        ("Fig. 4.8 h1=h2=25 mm, ellipse 50 mm", 0.025),
    ):
        for fv_label, fv in (("f_v 0.0204", None), ("f_v 20.4 (Table 3.1 as printed)", 20.4)):
            c = cfg if fv is None else replace(cfg, dynamics=replace(cfg.dynamics, f_v=fv))
            d = Dynamics(c)
            ell = plan_move(
                c,
                PICK,
                PLACE,
                MoveOptions(law=Law.SINE_RAMP, rise=rise, a_max=A_MAX, check_limits=False),
                dynamics=d,
            )
            tau_e = np.abs(ell.samples.tau).max()
            # The physical bound: the smallest peak torque any time law on the clothoid path
            # reaches in the ellipse's time = the torque limit at which the time-optimal law
            # (torque-limited, acceleration and jerk bounds out of the way) just takes it.
            lo, hi = 10.0, tau_e
            for _ in range(16):
                m = 0.5 * (lo + hi)
                mv = plan_move(
                    c,
                    PICK,
                    PLACE,
                    MoveOptions(
                        law=Law.TIME_OPTIMAL,
                        rise=rise,
                        a_max=2000.0,
                        j_max=1e6,
                        torque_limit=m,
                        check_limits=False,
                    ),
                    dynamics=d,
                )
                lo, hi = (m, hi) if mv.duration > ell.duration else (lo, m)
            eq_rows.append(
                [label, fv_label, "bound: torque-minimal", 2 * ell.duration, tau_e, hi,
                 100 * (1 - hi / tau_e), float("nan")]
            )  # fmt: skip
            for law in (Law.ADAPTIVE, Law.TIME_OPTIMAL):
                # scale the law's acceleration bound until it takes the ellipse's time
                lo, hi = 10.0, 3000.0
                for _ in range(30):
                    m = math.sqrt(lo * hi)
                    mv = plan_move(
                        c,
                        PICK,
                        PLACE,
                        MoveOptions(law=law, rise=rise, a_max=m, j_max=1e6, check_limits=False),
                        dynamics=d,
                    )
                    lo, hi = (m, hi) if mv.duration > ell.duration else (lo, m)
                tau_l = np.abs(mv.samples.tau).max()
                eq_rows.append(
                    [
                        label,
                        fv_label,
                        law.value,
                        2 * ell.duration,
                        tau_e,
                        tau_l,
                        100 * (1 - tau_l / tau_e),
                        m,
                    ]
                )
    report(
        "motion_equal_time_torque",
        [
            "cycle",
            "friction",
            "law",
            "round trip s",
            "ellipse peak tau",
            "law peak tau",
            "reduction %",
            "law a_max used",
        ],
        eq_rows,
        thesis_reduction_percent=55,
    )
    red, red_bound = (
        next(
            r[6]
            for r in eq_rows
            if r[0].startswith("Adept") and r[1] == "f_v 0.0204" and r[2] == which
        )
        for which in ("adaptive", "bound: torque-minimal")
    )

    verdict = [
        [
            "accel-only bound (code) s",
            bound,
            0.234,
            "MOTION.md",
            "",
            "PASS" if abs(bound - 0.234) < 0.003 else "FAIL",
        ],
        [
            "time-optimal round trip @1e5 s",
            t1e5,
            0.248,
            "Par4 prototype",
            "<= 0.248",
            "PASS" if t1e5 <= 0.248 else "FAIL",
        ],
        [
            "time-optimal round trip @5e4 / bound",
            t5e4 / bound,
            1.10,
            "",
            "<= 1.10",
            "PASS" if t5e4 / bound <= 1.10 else "FAIL",
        ],
        [
            "adaptive torque reduction % (equal time)",
            red,
            55,
            "thesis Fig. 4.8",
            ">= 50",
            "PASS" if red >= 50 else "FAIL",
        ],
        [
            "best possible reduction % (any law, bound)",
            red_bound,
            55,
            "thesis Fig. 4.8",
            ">= 50",
            "reachable" if red_bound >= 50 else "target above the bound",
        ],
        [
            "adaptive planning ms (median)",
            adaptive_plan,
            "",
            "",
            "<= 2",
            "PASS" if adaptive_plan <= 2 else "FAIL",
        ],
        [
            "time-optimal planning ms (median)",
            topp_plan,
            "",
            "",
            "<= 20",
            "PASS" if topp_plan <= 20 else "FAIL",
        ],
    ]
    report(
        "motion_targets",
        ["quantity", "par4", "baseline", "baseline is", "target", "verdict"],
        verdict,
    )
    plot(data, cfg)
    return 0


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
