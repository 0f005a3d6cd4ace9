"""Robot-model benchmark: IGM/DGM/dynamics speed against baselines, and the §3.4.3 torque balance.

Rows (each baseline measured in the same run):
- IGM poses/s, vectorised over n = 10⁵ vs a per-sample Python loop (target ≥ 2·10⁶ poses/s);
- DGM µs per call with a tracking seed (1 kHz neighbour) and a cold seed, and per sample of a
  batch, vs ``scipy.optimize.root`` (hybr, analytic Jacobian) on the same four closure equations
  (target: median ≤ 50 µs and ≤ 4 Newton iterations with a tracking seed);
- inverse dynamics µs per sample (batch of one 1 kHz cycle);
- peak torque of motor 3 on a 305 mm x move at 15 g with 2 kg, original vs symmetric plate
  (thesis §3.4.3: −30 %; target ≥ 25 %);
- the Héli4's and the Dual4's closed-form DGM against the Par4's Newton DGM (issue 13: ≥ 5×),
  and what 5× over the tracking-seeded Newton would take: the Par4's cost per Newton iteration
  and each closed form's own arithmetic alone, against the budget (the Par4's call / 5).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from benchlib import report, timeit  # bench/ is on sys.path: scripts run from this folder
from scipy.optimize import root

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.kinematics import Kinematics
from par4_driver.model.workspace import random_workspace_poses


def scipy_dgm(kin: Kinematics, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Baseline DGM: the same closure equations solved by scipy.optimize.root (hybr)."""
    A = kin.arm_points(q)

    def fun(X: np.ndarray) -> np.ndarray:
        d = A - kin.plate_points(X)
        return np.einsum("ic,ic->i", d, d) - kin.l**2

    def jac(X: np.ndarray) -> np.ndarray:
        return -2.0 * kin.jacobians(X, q)[0]

    sol = root(fun, seed, jac=jac, method="hybr", tol=1e-13)
    return sol.x


def main() -> int:
    config = load_robot_config()
    kin = Kinematics(config)
    rows = []

    # IGM
    X = random_workspace_poses(config, 100_000)
    t_vec = min(timeit(lambda: kin.joints_from_pose(X), repeat=5))
    Xs = X[:2000]
    t_loop = min(timeit(lambda: [kin.joints_from_pose(x) for x in Xs], repeat=3))
    igm_rate = X.shape[0] / t_vec
    rows.append(
        [
            "IGM poses/s (n=1e5)",
            f"{igm_rate:.3g}",
            f"{Xs.shape[0] / t_loop:.3g}",
            "per-sample loop",
            ">= 2e6",
            "PASS" if igm_rate >= 2e6 else "FAIL",
        ]
    )

    # DGM: tracking seed = the pose 1 ms earlier on a 5 m/s, 150 m/s² motion (~5 mm away).
    Xq = random_workspace_poses(config, 400, seed=1)
    Q = kin.joints_from_pose(Xq)
    rng = np.random.default_rng(2)
    step = rng.normal(size=(400, 4))
    step[:, :3] *= 0.005 / np.linalg.norm(step[:, :3], axis=1, keepdims=True)
    step[:, 3] *= 0.02 / np.abs(step[:, 3])
    seeds_track = Xq - step

    def per_call(fn, seeds) -> tuple[float, list[float]]:
        times = []
        for k in range(len(Q)):
            t0 = time.perf_counter()
            fn(Q[k], seeds[k])
            times.append(time.perf_counter() - t0)
        return float(np.median(times)) * 1e6, times

    for _ in range(2):  # warm-up
        per_call(kin.dgm_one, seeds_track)
    med_track, _ = per_call(kin.dgm_one, seeds_track)
    iters_track = [kin.dgm_one(Q[k], seeds_track[k]).iterations for k in range(len(Q))]
    cold = np.tile(kin.home_pose, (len(Q), 1))
    med_cold, _ = per_call(kin.dgm_one, cold)
    iters_cold = [kin.dgm_one(Q[k], cold[k]).iterations for k in range(len(Q))]
    sp_track, _ = per_call(lambda q, s: scipy_dgm(kin, q, s), seeds_track)
    sp_cold, _ = per_call(lambda q, s: scipy_dgm(kin, q, s), cold)
    err_sp = max(np.abs(scipy_dgm(kin, Q[k], seeds_track[k]) - Xq[k]).max() for k in range(50))
    ok = med_track <= 50 and max(iters_track) <= 4
    rows.append(
        [
            "DGM us/call, tracking seed",
            f"{med_track:.1f}",
            f"{sp_track:.1f}",
            "scipy.optimize.root",
            "<= 50",
            "PASS" if ok else "FAIL",
        ]
    )
    rows.append(
        [
            "DGM Newton iterations, tracking (max)",
            max(iters_track),
            "-",
            "",
            "<= 4",
            "PASS" if max(iters_track) <= 4 else "FAIL",
        ]
    )
    rows.append(
        [
            "DGM us/call, cold seed",
            f"{med_cold:.1f}",
            f"{sp_cold:.1f}",
            "scipy.optimize.root",
            "",
            f"max {max(iters_cold)} it",
        ]
    )
    Xb = random_workspace_poses(config, 20_000, seed=3)
    Qb = kin.joints_from_pose(Xb)
    t_batch = min(timeit(lambda: kin.pose_from_joints(Qb), repeat=3))
    rows.append(
        [
            "DGM us/sample, batch n=2e4 cold",
            f"{t_batch / len(Qb) * 1e6:.2f}",
            f"{sp_cold:.1f}",
            "scipy.optimize.root",
            "",
            "",
        ]
    )

    # Inverse dynamics on a 1 kHz cycle worth of samples
    dyn = Dynamics(config, kin)
    n = 1000
    Xd = rng.normal(0, 2, (n, 4))
    Xdd = rng.normal(0, 100, (n, 4))
    Xn = Xb[:n]
    qn = Qb[:n]
    qd, qdd = kin.joint_acceleration(Xn, qn, Xd, Xdd)
    t_dyn = min(timeit(lambda: dyn.torques(Xn, Xd, Xdd, qn, qd, qdd), repeat=5))
    t_dyn_loop = (
        min(
            timeit(
                lambda: [
                    dyn.torques(Xn[k], Xd[k], Xdd[k], qn[k], qd[k], qdd[k]) for k in range(100)
                ],
                repeat=3,
            )
        )
        / 100
    )
    rows.append(
        [
            "inverse dynamics us/sample (n=1000)",
            f"{t_dyn / n * 1e6:.2f}",
            f"{t_dyn_loop * 1e6:.1f}",
            "per-sample loop",
            "",
            "",
        ]
    )

    # §3.4.3 torque balance: 305 mm along x at 15 g, 2 kg, cycloidal profile, mid-height.
    D, a = 0.305, 15 * 9.81
    T = np.sqrt(2 * np.pi * D / a)
    t = np.linspace(0, T, 2001)
    s = D * (t / T - np.sin(2 * np.pi * t / T) / (2 * np.pi))
    v = D / T * (1 - np.cos(2 * np.pi * t / T))
    acc = 2 * np.pi * D / T**2 * np.sin(2 * np.pi * t / T)
    z = 0.5 * (config.workspace.z_min + config.workspace.z_max)
    zero = np.zeros_like(t)
    peaks = {}
    for plate in ("original", "symmetric"):
        d = Dynamics(config.with_plate(plate).with_payload(2.0))
        Xm = np.column_stack([-D / 2 + s, zero, np.full_like(t, z), zero])
        Xmd = np.column_stack([v, zero, zero, zero])
        Xmdd = np.column_stack([acc, zero, zero, zero])
        qm = d.kin.joints_from_pose(Xm)
        qmd, qmdd = d.kin.joint_acceleration(Xm, qm, Xmd, Xmdd)
        peaks[plate] = np.abs(d.torques(Xm, Xmd, Xmdd, qm, qmd, qmdd)).max(axis=0)
    gain = 100 * (1 - peaks["symmetric"][2] / peaks["original"][2])
    rows.append(
        [
            "motor 3 peak torque N m, symmetric",
            f"{peaks['symmetric'][2]:.1f}",
            f"{peaks['original'][2]:.1f}",
            "original plate",
            "",
            "",
        ]
    )
    rows.append(
        [
            "motor 3 peak torque reduction %",
            f"{gain:.1f}",
            "30",
            "thesis §3.4.3",
            ">= 25",
            "PASS" if gain >= 25 else "FAIL",
        ]
    )

    rows += closed_form_dgm_rows(config, kin)

    report(
        "model",
        ["quantity", "par4", "baseline", "baseline is", "target", "verdict"],
        rows,
        scipy_max_error=float(err_sp),
        iterations_tracking=iters_track[:20],
        peak_torques={k: v.tolist() for k, v in peaks.items()},
        move_duration_s=T,
    )
    return 0


def closed_form_dgm_rows(config, kin: Kinematics) -> list[list[object]]:
    """The Héli4's and the Dual4's closed-form DGM against the Par4's Newton DGM (issue 13:
    ≥ 5× faster), each on 400 joint vectors of its own workspace, interleaved per round so the
    host's drift hits all three alike; best of 5 rounds of per-call medians.

    Cases: one sample without a seed (``pose_from_joints(q)``: the Par4 solves cold), one sample
    with a tracking seed (the state node's ``dgm_one``, the pose 1 ms earlier: the Par4's Newton
    needs 1-2 iterations), and batches of 1000 without and with seeds.
    """
    from par4_driver.model.config import default_config_path
    from par4_driver.model.robot import robot_kinematics

    models = {"par4": (config, kin)}
    for name in ("heli4", "dual4"):
        c = load_robot_config(default_config_path(f"{name}.yaml"))
        models[name] = (c, robot_kinematics(c))
    data = {}
    for name, (c, k) in models.items():
        X = random_workspace_poses(c, 1000, seed=7)
        step = np.random.default_rng(8).normal(size=X.shape) * [1e-3, 1e-3, 1e-3, 4e-3]
        q = k.joints_from_pose(X)
        data[name] = (k, X, q, X - step)  # seed: ~1 ms earlier on a 2-5 m/s motion

    def single(k, q, seeds, seeded: bool) -> float:
        times = []
        for i in range(400):
            t0 = time.perf_counter()
            if seeded:
                k.dgm_one(q[i], seeds[i])
            else:
                k.pose_from_joints(q[i])
            times.append(time.perf_counter() - t0)
        return float(np.median(times)) * 1e6

    cases = {
        "one sample, no seed [us]": lambda k, q, s: single(k, q, s, False),
        "one sample, tracking seed (dgm_one) [us]": lambda k, q, s: single(k, q, s, True),
        "batch 1000, no seed [ms]": lambda k, q, s: (
            min(timeit(lambda: k.pose_from_joints(q), repeat=3)) * 1e3
        ),
        "batch 1000, seeded [ms]": lambda k, q, s: (
            min(timeit(lambda: k.pose_from_joints(q, seed=s), repeat=3)) * 1e3
        ),
    }
    best = {(c, n): np.inf for c in cases for n in data}
    for _ in range(5):
        for case, fn in cases.items():
            for name, (k, _X, q, seeds) in data.items():
                best[case, name] = min(best[case, name], fn(k, q, seeds))
    # every solver's output closes its chains (a fast wrong pose would be worthless)
    for name, (k, X, q, _s) in data.items():
        d = k.pose_from_joints(q) - X
        d[:, 3] = (d[:, 3] + np.pi) % (2 * np.pi) - np.pi  # unseeded: the Dual4's turn count is 0
        err = float(np.abs(d).max())
        assert err < 1e-8, f"{name} DGM misses the poses by {err}"
    rows = []
    for case in cases:
        par4 = best[case, "par4"]
        for name in ("heli4", "dual4"):
            ratio = par4 / best[case, name]
            rows.append(
                [
                    f"DGM {name} closed form, {case}",
                    f"{best[case, name]:.3g}",
                    f"{par4:.3g}",
                    "Par4 Newton DGM",
                    ">= 5x",
                    f"{ratio:.1f}x {'PASS' if ratio >= 5 else 'FAIL'}",
                ]
            )
    rows += _tracking_budget_rows(data)
    return rows


def _tracking_budget_rows(data) -> list[list[object]]:
    """What 5x over the Par4's tracking-seeded Newton would take, measured in the same rounds.

    The budget is the Par4's ``dgm_one`` median / 5. Beside it: the Par4's cost per Newton
    iteration (per-call medians grouped by iteration count; the slope between the two largest
    groups), and each closed form's own arithmetic alone (its scalar core on prepared floats:
    no argument checks, no result object), which no call can go below in this interpreter.
    Interleaved per round and best of 5 rounds, as the ratio rows (this host's speed drifts by
    tens of % between rounds).
    """
    k4, _X, q4, s4 = data["par4"]
    cores = {}
    for name in ("heli4", "dual4"):
        k, _X, q, _s = data[name]
        qs = [row.tolist() for row in q[:400]]
        if name == "heli4":
            cores[name] = (k._dgm_fast, [(v,) for v in qs])
        else:
            cores[name] = (k._dgm_core, [(v, k._theta_centre) for v in qs])
    groups: dict[int, float] = {}
    counts: dict[int, int] = {}
    whole = np.inf
    core_best = dict.fromkeys(cores, np.inf)
    for _ in range(5):
        by_it: dict[int, list[float]] = {}
        every = []
        for i in range(400):
            t0 = time.perf_counter()
            r = k4.dgm_one(q4[i], s4[i])
            dt = time.perf_counter() - t0
            by_it.setdefault(r.iterations, []).append(dt)
            every.append(dt)
        whole = min(whole, float(np.median(every)) * 1e6)
        for it, ts in by_it.items():
            counts[it] = len(ts)
            groups[it] = min(groups.get(it, np.inf), float(np.median(ts)) * 1e6)
        for name, (core, args) in cores.items():
            ts = []
            for arg in args:
                t0 = time.perf_counter()
                core(*arg)
                ts.append(time.perf_counter() - t0)
            core_best[name] = min(core_best[name], float(np.median(ts)) * 1e6)
    a, b = sorted(sorted(counts, key=counts.__getitem__)[-2:]) if len(counts) >= 2 else (0, 0)
    per_it = (groups[b] - groups[a]) / (b - a) if b > a else float("nan")
    budget = whole / 5.0
    rows: list[list[object]] = [
        [
            f"DGM par4 Newton, tracking seed: one iteration [us] ({a} vs {b} iterations)",
            f"{per_it:.3g}",
            f"{whole:.3g}",
            "its whole dgm_one",
            "",
            "",
        ]
    ]
    for name, t in core_best.items():
        rows.append(
            [
                f"DGM {name} closed form's arithmetic alone (no checks, no result) [us]",
                f"{t:.3g}",
                f"{budget:.3g}",
                "5x budget (tracking)",
                "<= budget",
                "within" if t <= budget else "above: 5x unreachable here",
            ]
        )
    return rows


if __name__ == "__main__":
    sys.exit(main())
