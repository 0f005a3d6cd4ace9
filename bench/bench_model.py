"""Robot-model benchmark: IGM/DGM/dynamics speed against baselines, and the §3.4.3 torque balance.

Rows (each baseline measured in the same run):
- IGM poses/s, vectorised over n = 10⁵ vs a per-sample Python loop (target ≥ 2·10⁶ poses/s);
- DGM µs per call with a tracking seed (1 kHz neighbour) and a cold seed, and per sample of a
  batch, vs ``scipy.optimize.root`` (hybr, analytic Jacobian) on the same four closure equations
  (target: median ≤ 50 µs and ≤ 4 Newton iterations with a tracking seed);
- inverse dynamics µs per sample (batch of one 1 kHz cycle);
- peak torque of motor 3 on a 305 mm x move at 15 g with 2 kg, original vs symmetric plate
  (thesis §3.4.3: −30 %; target ≥ 25 %).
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


if __name__ == "__main__":
    sys.exit(main())
