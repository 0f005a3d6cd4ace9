# ruff: noqa: E501, RUF005, RUF046, B007, RUF059  (an independent reviewer's script, kept as written)
"""Independent check of issue 9 (DGM assembly mode, torque-minimal law, Cartesian jerk, exact peaks).

Reviewer's script: uses only the public API and its own reference code (IGM from
ROBOT_MODEL.md conventions, finite differences). Run:

    tools/run python test/peers/issue9_check.py [a] [b] [c] [d]     (default: all parts)
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics
from par4_driver.model.kinematics import Kinematics, KinematicsError

RESULTS: list[tuple[str, bool, str]] = []


def report(name: str, ok: bool, detail: str) -> None:
    RESULTS.append((name, ok, detail))
    print(f"[{'PASS' if ok else 'FAIL'}] {name}: {detail}", flush=True)


# ---------------------------------------------------------------- reference IGM (own code)
def plate_points(cfg, X, plate=None):
    g = cfg.geometry
    plate = plate or g.plate.value
    a, b, h = g.plate_a, g.plate_b, g.plate_h
    x, y, z, th = (float(v) for v in X)
    D = np.array([x, y, z])
    n = np.array([-math.sin(th), math.cos(th), 0.0])
    if plate == "original":
        cA, cB = D, D + h * n
    else:
        cA, cB = D - h / 2 * n, D + h / 2 * n
    return [cB + [a, b, 0], cB + [-a, b, 0], cA + [-a, -b, 0], cA + [a, -b, 0]]


def ref_igm(cfg, X, plate=None):
    """Elbow-out IGM, ROBOT_MODEL.md conventions; raises ValueError when unreachable."""
    g = cfg.geometry
    L, l, R = g.arm_length, g.forearm_length, g.base_radius
    Bs = plate_points(cfg, X, plate)
    ez = np.array([0.0, 0.0, 1.0])
    q = np.empty(4)
    for i in range(4):
        al = g.motor_angles[i]
        u = np.array([math.cos(al), math.sin(al), 0.0])
        P = R * u
        w = P - Bs[i]
        I, J, K = -2 * L * w[2], 2 * L * w.dot(u), w.dot(w) + L * L - l * l
        # I sin q + J cos q + K = 0, t = tan(q/2): (K-J) t^2 + 2 I t + (K+J) = 0
        A2, B2, C2 = K - J, 2 * I, K + J
        disc = B2 * B2 - 4 * A2 * C2
        if not disc >= 0:
            raise ValueError(f"chain {i + 1} unreachable")
        cands = []
        for t in ((-B2 + math.sqrt(disc)) / (2 * A2), (-B2 - math.sqrt(disc)) / (2 * A2)):
            qi = 2 * math.atan(t)
            Ai = P + L * (math.cos(qi) * u - math.sin(qi) * ez)
            dA = L * (-math.sin(qi) * u - math.cos(qi) * ez)
            cands.append(((Ai - Bs[i]).dot(dA), qi))
        out = [c[1] for c in cands if c[0] < 0]
        if len(out) != 1:
            raise ValueError(f"chain {i + 1}: no unique elbow-out root {cands}")
        q[i] = out[0]
    return q


def ref_closure(cfg, X, q, plate=None):
    """max_i | ||A_i - B_i|| - l | for arbitrary (X, q) (own code)."""
    g = cfg.geometry
    Bs = plate_points(cfg, X, plate)
    res = 0.0
    for i in range(4):
        al = g.motor_angles[i]
        u = np.array([math.cos(al), math.sin(al), 0.0])
        A = g.base_radius * u + g.arm_length * (
            math.cos(q[i]) * u - math.sin(q[i]) * np.array([0, 0, 1.0])
        )
        res = max(res, abs(np.linalg.norm(A - Bs[i]) - g.forearm_length))
    return res


REF_TABLE = [
    ("original", (0, 0, -0.6, 0), (-0.052661, -0.052661, 0.126934, 0.126934)),
    ("original", (0.2, -0.1, -0.7, 0.3), (0.154633, 0.629343, 0.552809, -0.033092)),
    ("symmetric", (0, 0, -0.6, 0), (0.033045, 0.033045, 0.033045, 0.033045)),
    ("symmetric", (0.2, -0.1, -0.7, 0.3), (0.228428, 0.725312, 0.532774, -0.105604)),
]


# ---------------------------------------------------------------- (a) DGM campaigns
def random_poses(cfg, rng, n, theta_lo, theta_hi):
    ws = cfg.workspace
    out = []
    while len(out) < n:
        r = ws.diameter / 2 * math.sqrt(rng.uniform())
        phi = rng.uniform(0, 2 * math.pi)
        X = np.array(
            [
                r * math.cos(phi),
                r * math.sin(phi),
                rng.uniform(ws.z_min, ws.z_max),
                rng.uniform(theta_lo, theta_hi),
            ]
        )
        try:
            q = ref_igm(cfg, X)
        except ValueError:
            continue
        out.append((X, q))
    return out


def classify(cfg, k, q, X_true, seed):
    """'ok' | 'error' | 'wrong' (pose returned != X_true) | 'other-exc'."""
    try:
        r = k.dgm_one(q, seed)
    except KinematicsError:
        return "error", None
    except Exception as e:
        return "other-exc:" + type(e).__name__, None
    P = np.asarray(r.pose)
    try:
        dq = np.max(np.abs(ref_igm(cfg, P) - q))
    except ValueError:
        dq = math.inf
    dx = np.max(np.abs(P - X_true))
    if dq <= 1e-9 and dx <= 1e-9:
        return "ok", P
    return "wrong", P


def part_a(n_poses=400):
    rng = np.random.default_rng(9)
    cfg0 = load_robot_config()
    # A0: own IGM vs reference table
    worst = 0.0
    for plate, X, q in REF_TABLE:
        worst = max(worst, np.max(np.abs(ref_igm(cfg0.with_plate(plate), X) - np.array(q))))
    report(
        "A0 own IGM vs ROBOT_MODEL table",
        worst < 1e-6,
        f"max |dq| = {worst:.2e} rad (table has 6 decimals)",
    )

    # A1: reproduction case
    k = Kinematics(cfg0)
    qrep = [-0.6174310664322139, -0.3709892759854639, 0.6357430793009056, 0.2402430788672359]
    seed = [0.089145, 0.221104, -0.533236, 1.775222]
    r = k.dgm_one(qrep, seed)
    dq = np.max(np.abs(ref_igm(cfg0, r.pose) - qrep))
    report(
        "A1 reproduction case",
        abs(r.pose[3] - 0.775) < 1e-3 and dq < 1e-9,
        f"theta = {r.pose[3]:.6f}, |IGM(pose) - q| = {dq:.1e}",
    )

    theta_offsets = np.concatenate(
        [
            np.linspace(-2 * math.pi, 2 * math.pi, 33),
            [2 * math.pi, -2 * math.pi, math.pi, -math.pi, 4 * math.pi, 1.0, -1.0, 1.5, -1.5],
        ]
    )
    tmin, tmax = cfg0.workspace.theta_min, cfg0.workspace.theta_max
    for plate in ("original", "symmetric"):
        cfg = cfg0.with_plate(plate)
        k = Kinematics(cfg)
        for label, lo, hi in (
            ("nominal theta", tmin, tmax),
            ("theta in +margin band", tmax, tmax + 0.34),
            ("theta in -margin band", tmin - 0.34, tmin),
        ):
            counts: dict[str, int] = {}
            worst_wrong = None
            npose = n_poses if label == "nominal theta" else n_poses // 4
            for X, q in random_poses(cfg, rng, npose, lo, hi):
                seeds = [X + [0, 0, 0, dth] for dth in theta_offsets]
                for _ in range(12):
                    seeds.append(
                        X
                        + np.concatenate(
                            [rng.uniform(-0.15, 0.15, 3), [rng.uniform(-2 * math.pi, 2 * math.pi)]]
                        )
                    )
                seeds.append(X + [0.3, -0.3, 0.2, 0])
                seeds.append(np.array([0, 0, -0.6, 0.0]))
                for s in seeds:
                    c, P = classify(cfg, k, q, X, s)
                    counts[c] = counts.get(c, 0) + 1
                    if c == "wrong" and worst_wrong is None:
                        worst_wrong = (X.tolist(), q.tolist(), s.tolist(), P.tolist())
            total = sum(counts.values())
            ok = counts.get("ok", 0) == total
            det = f"{total} calls: " + ", ".join(f"{c}={v}" for c, v in sorted(counts.items()))
            if worst_wrong:
                det += f"; first wrong: X={worst_wrong[0]} q={worst_wrong[1]} seed={worst_wrong[2]} -> {worst_wrong[3]}"
            report(f"A2 {plate}: {label}, seeds theta+-2pi/4pi & xyz offsets", ok, det)

        # pose_from_joints batch cold and batch seeded
        data = random_poses(cfg, rng, 200, tmin, tmax)
        Xs = np.array([d[0] for d in data])
        Qs = np.array([d[1] for d in data])
        P1 = k.pose_from_joints(Qs)
        seeds = Xs + np.column_stack(
            [rng.uniform(-0.1, 0.1, (200, 3)), rng.uniform(-2 * math.pi, 2 * math.pi, 200)]
        )
        P2 = k.pose_from_joints(Qs, seeds)
        P3 = np.array([k.pose_from_joints(q) for q in Qs])
        e = max(np.max(np.abs(P1 - Xs)), np.max(np.abs(P2 - Xs)), np.max(np.abs(P3 - Xs)))
        report(
            f"A3 {plate}: pose_from_joints batch cold / batch seeded / single",
            e < 1e-9 and P1.shape == (200, 4),
            f"max |X - X_true| = {e:.1e}",
        )

    # A4: robot physically at a plate angle outside range+margin (can the DGM tell?)
    cfg = cfg0
    k = Kinematics(cfg)
    counts = {}
    silent = []
    for X, q in random_poses(
        cfg, rng, 300, k.theta_range[1], k.theta_range[1] + 1.0
    ) + random_poses(cfg, rng, 300, k.theta_range[0] - 1.0, k.theta_range[0]):
        c, P = classify(cfg, k, q, X, X)
        if c == "wrong":
            okq = np.max(np.abs(ref_igm(cfg, P) - q)) < 1e-9
            inr = k.theta_range[0] - 1e-12 <= P[3] <= k.theta_range[1] + 1e-12
            c = "in-range other assembly returned" if (okq and inr) else "wrong"
            if c != "wrong":
                silent.append((abs(X[3]), np.linalg.norm(P[:3] - X[:3]), X, P))
        counts[c] = counts.get(c, 0) + 1
    det = ", ".join(f"{c}={v}" for c, v in sorted(counts.items()))
    if silent:
        m = min(silent, key=lambda t: t[0])
        det += (
            f"; smallest true |theta| that is silently reported as another in-range pose: {m[0]:.4f} rad "
            f"(range edge {k.theta_range[1]:.4f}), X={np.round(m[2], 4).tolist()} -> {np.round(m[3], 4).tolist()}"
            f", D moved {min(t[1] for t in silent) * 1e3:.0f}-{max(t[1] for t in silent) * 1e3:.0f} mm"
        )
    report(
        "A4 (info) true theta outside range+margin: error or in-range alternate assembly, never garbage",
        counts.get("wrong", 0) == 0 and counts.get("ok", 0) == 0,
        det,
    )

    # A5: joints no robot can take / random joints
    counts = {}
    bad = []
    jl = cfg.joint_limits
    qs = [
        np.array(v, float)
        for v in (
            [1.5, -1.5, 1.5, -1.5],
            [3, 3, 3, 3],
            [-1.7, -1.7, -1.7, -1.7],
            [1.9, 1.9, 1.9, 1.9],
            [0, 0, 0, 1.9],
            [math.pi, 0, 0, 0],
            [-math.pi / 2] * 4,
        )
    ]
    qs += list(rng.uniform(jl.position_min, jl.position_max, (600, 4)))
    qs += list(rng.uniform(-0.3, 0.9, (600, 4)))
    for q in qs:
        for s in (np.array([0, 0, -0.6, 0.0]), np.array([0.2, 0.2, -0.5, 2.5])):
            try:
                r = k.dgm_one(q, s)
            except KinematicsError:
                counts["error"] = counts.get("error", 0) + 1
                continue
            except Exception as e:
                counts["other-exc"] = counts.get("other-exc", 0) + 1
                bad.append((q.tolist(), type(e).__name__, str(e)[:80]))
                continue
            P = np.asarray(r.pose)
            try:
                dq = np.max(np.abs(ref_igm(cfg, P) - q))
            except ValueError:
                dq = math.inf
            inr = k.theta_range[0] - 1e-12 <= P[3] <= k.theta_range[1] + 1e-12
            if dq < 1e-9 and inr:
                counts["valid pose"] = counts.get("valid pose", 0) + 1
            else:
                counts["invalid pose"] = counts.get("invalid pose", 0) + 1
                bad.append((q.tolist(), P.tolist(), dq, ref_closure(cfg, P, q)))
    report(
        "A5 arbitrary / impossible joints",
        counts.get("invalid pose", 0) == 0 and counts.get("other-exc", 0) == 0,
        ", ".join(f"{c}={v}" for c, v in sorted(counts.items()))
        + (f"; first bad: {bad[0]}" if bad else ""),
    )

    # A6: non-finite / huge / wrong shape
    cases = {
        "q NaN": ([math.nan, 0, 0, 0], [0, 0, -0.6, 0]),
        "q inf": ([math.inf, 0, 0, 0], [0, 0, -0.6, 0]),
        "seed NaN": ([0.03] * 4, [math.nan, 0, -0.6, 0]),
        "seed inf theta": ([0.03] * 4, [0, 0, -0.6, math.inf]),
        "q huge 1e300": ([1e300] * 4, [0, 0, -0.6, 0]),
        "q 1e6": ([1e6, 0, 0, 0], [0, 0, -0.6, 0]),
        "q 2.6 (beyond joint limit, < pi)": ([2.6, 0, 0, 0], [0, 0, -0.6, 0]),
        "seed huge 1e300": ([0.03] * 4, [1e300, 0, -0.6, 0]),
        "seed theta 1e17": ([0.03] * 4, [0, 0, -0.6, 1e17]),
        "q len 3": ([0.03] * 3, [0, 0, -0.6, 0]),
        "seed len 5": ([0.03] * 4, [0, 0, -0.6, 0, 0]),
        "q 2pi-shifted": ([0.033045 + 2 * math.pi] * 4, [0, 0, -0.6, 0]),
    }
    lines = []
    allok = True
    for name, (q, s) in cases.items():
        try:
            r = k.dgm_one(q, s)
            P = np.asarray(r.pose)
            try:
                dq = np.max(np.abs(ref_igm(cfg, P) - np.asarray(q, float)))
            except ValueError:
                dq = math.inf
            okc = bool(np.all(np.isfinite(P))) and dq < 1e-9
            if name in ("seed huge 1e300", "seed theta 1e17"):
                okc = okc and np.max(np.abs(P - k.dgm_cold(q).pose)) < 1e-9
            if (
                name == "q 2pi-shifted"
            ):  # same physical joints: either error or the true pose (but q differs by 2pi)
                okc = np.max(np.abs(P - [0, 0, -0.6, 0])) < 1e-6
            lines.append(f"{name}: pose {np.round(P, 6).tolist()}{'' if okc else ' (INVALID)'}")
            allok &= okc
        except KinematicsError as e:
            lines.append(f"{name}: KinematicsError({str(e)[:70]})")
        except Exception as e:
            lines.append(f"{name}: {type(e).__name__}({str(e)[:70]}) (NOT KinematicsError)")
            allok = False
    for name, (q, s) in (
        ("pfj batch NaN row", (np.array([[0.03] * 4, [math.nan] * 4]), None)),
        ("pfj shape (2,3)", (np.zeros((2, 3)), None)),
        ("pfj shape (0,4)", (np.zeros((0, 4)), None)),
    ):
        try:
            P = k.pose_from_joints(q, s)
            lines.append(f"{name}: returned shape {np.shape(P)}")
            if name != "pfj shape (0,4)":
                allok = False
        except KinematicsError as e:
            lines.append(f"{name}: KinematicsError({str(e)[:70]})")
        except Exception as e:
            lines.append(f"{name}: {type(e).__name__}({str(e)[:70]}) (NOT KinematicsError)")
            allok = False
    report("A6 non-finite / huge / wrong shape", allok, "; ".join(lines))

    # A7: timing dgm_one near vs far seed vs cold
    k = Kinematics(cfg0)
    data = random_poses(cfg0, rng, 300, tmin, tmax)

    def bench(mk):
        t0 = time.perf_counter()
        n = 0
        for _ in range(3):
            for X, q in data:
                mk(q, X)
                n += 1
        return (time.perf_counter() - t0) / n * 1e6

    near = bench(lambda q, X: k.dgm_one(q, X + [1e-4, -1e-4, 1e-4, 1e-3]))
    mid = bench(lambda q, X: k.dgm_one(q, X + [0.02, -0.02, 0.01, 0.2]))
    far = bench(lambda q, X: k.dgm_one(q, X + [0.1, 0.1, -0.1, 2.0]))
    cold = bench(lambda q, X: k.dgm_cold(q))
    report(
        "A7 dgm_one timing (info)",
        True,
        f"near seed {near:.0f} us/call, mid seed (2 cm, 0.2 rad) {mid:.0f} us, far seed (0.1 m, 2 rad) {far:.0f} us, dgm_cold {cold:.0f} us",
    )


# ---------------------------------------------------------------- (b) torque-minimal law
PICK = np.array([-0.1525, 0.0, -0.7, 0.0])
PLACE = np.array([0.1525, 0.0, -0.7, 0.0])


def own_resolve(cfg, traj, h):
    """Positions X(t) from the trajectory on a grid of step h; everything else my own:
    q by my IGM, Xd/Xdd/qd/qdd by central differences; torques through Dynamics.torques."""
    T = traj.law.duration
    n = int(math.floor(T / h))
    t = np.concatenate([np.arange(n + 1) * h, [T]]) if T - n * h > 1e-12 else np.arange(n + 1) * h
    S = traj.sample_at(t)
    X = np.asarray(S.X)
    Q = np.array([ref_igm(cfg, x) for x in X])
    dt = np.diff(t)
    # non-uniform last step: use numpy gradient (second-order) twice for q, and for X
    Xd = np.gradient(X, t, axis=0, edge_order=2)
    Xdd = np.gradient(Xd, t, axis=0, edge_order=2)
    qd = np.gradient(Q, t, axis=0, edge_order=2)
    qdd = np.gradient(qd, t, axis=0, edge_order=2)
    tau = Dynamics(cfg).torques(X, Xd, Xdd, Q, qd, qdd)
    inner = slice(3, -3)  # one-sided stencils at the ends
    return dict(t=t, S=S, X=X, Q=Q, qd=qd, qdd=qdd, tau=tau, inner=inner, dt=dt)


def part_b():
    from par4_planner.motion.cycle import Law, MoveOptions, PathShape, plan_move
    from par4_planner.motion.paths import cycle_path
    from par4_planner.motion.topp import ToppLimits, time_optimal_law, torque_minimal_law
    from par4_planner.motion.trajectory import PathTrajectory

    cfg = load_robot_config().with_payload(0.1)
    dyn = Dynamics(cfg)
    base = plan_move(
        cfg, PICK, PLACE, MoveOptions(law=Law.SINE_RAMP, a_max=150, check_limits=False)
    )
    T = base.trajectory.law.duration
    r = own_resolve(cfg, base.trajectory, 1e-6)
    tau0 = np.max(np.abs(r["tau"][r["inner"]]))
    report(
        "B0 sine/ramp baseline duration and peak torque (own 1 us resolve)",
        abs(T - 0.11991) < 1e-5 and abs(tau0 - 170.9) < 0.05,
        f"T = {T:.6f} s, own peak |tau| = {tau0:.3f} N.m, repo peaks() = {np.max(base.trajectory.peaks().torque):.3f}",
    )
    ell = base.trajectory.path
    clo = cycle_path(PICK[:3], PLACE[:3], rise=0.0, corner=0.025)
    claims = {"clothoid": (80.8, -52.7), "half ellipse": (56.1, -67.2)}
    for name, path in (("clothoid", clo), ("half ellipse", ell)):
        out = []
        for ds in (2.5e-4, 1.25e-4, 6.25e-5):
            t0 = time.perf_counter()
            law, tl = torque_minimal_law(
                path, cfg, T, limits=ToppLimits(2000, 1e8), dyn=dyn, ds=ds
            )
            el = time.perf_counter() - t0
            traj = PathTrajectory(path, law, dyn)
            r = own_resolve(cfg, traj, 2e-6)
            inn = r["inner"]
            own = float(np.max(np.abs(r["tau"][inn])))
            rep = float(np.max(traj.peaks().torque))
            # compare my q, qd, qdd to the repo's
            S = r["S"]
            eq = np.max(np.abs(r["Q"] - S.q))
            eqd = np.max(np.abs(r["qd"][inn] - S.qd[inn])) / np.max(np.abs(S.qd))
            eqdd = np.max(np.abs(r["qdd"][inn] - S.qdd[inn])) / np.max(np.abs(S.qdd))
            etau = np.max(np.abs(r["tau"][inn] - S.tau[inn]))
            end = np.max(np.abs(r["X"][-1] - PLACE)), np.max(np.abs(r["X"][0] - PICK))
            out.append((ds, law.duration, tl, own, rep, eq, eqd, eqdd, etau, end, el, law, path))
        ds, dur, tl, own, rep, eq, eqd, eqdd, etau, end, el, law, path_ = out[-1]
        conv = " | ".join(
            f"ds={o[0]:.2e}: tau_lim {o[2]:.3f}, own peak {o[3]:.3f}, peaks() {o[4]:.3f}, {o[10]:.1f} s"
            for o in out
        )
        c_tau, c_pct = claims[name]
        pct = (out[1][3] / tau0 - 1) * 100
        ok = (
            abs(dur - T) < 1e-9
            and own <= tl * (1 + 1e-6)
            and abs(out[1][3] - c_tau) < 0.1
            and abs(pct - c_pct) < 0.1
            and abs(own - rep) < 1e-3 * own
            and eq < 1e-9
            and max(end) < 1e-9
        )
        report(
            f"B1 physical bound on {name}",
            ok,
            f"duration {dur:.9f} (T {T:.9f}); {conv}; at ds=1.25e-4 own peak = {out[1][3]:.2f} N.m = {pct:+.1f} % "
            f"(claim {c_tau} / {c_pct} %); own-vs-repo: |q| {eq:.1e} rad, qd rel {eqd:.1e}, qdd rel {eqdd:.1e}, tau {etau:.2e} N.m; "
            f"end-point error {max(end):.1e} m",
        )
        # 3 % less torque limit cannot make the time; the limit itself can
        ds = 1.25e-4
        law, tl = torque_minimal_law(path, cfg, T, limits=ToppLimits(2000, 1e8), dyn=dyn, ds=ds)
        res = []
        for f in (0.97, 0.99, 1.0):
            try:
                l2 = time_optimal_law(
                    path, cfg, ToppLimits(2000, 1e8, torque=f * tl), dyn=dyn, ds=ds
                )
                res.append((f, l2.duration))
            except Exception as e:
                res.append((f, f"{type(e).__name__}: {str(e)[:60]}"))
        ok = (
            isinstance(res[0][1], float)
            and res[0][1] > T
            and isinstance(res[2][1], float)
            and res[2][1] <= T * (1 + 1e-9)
        )
        report(
            f"B2 {name}: time-optimal law at 0.97/0.99/1.00 x tau_limit ({tl:.3f})",
            ok,
            ", ".join(f"{f:.2f}: {d if isinstance(d, str) else f'{d:.6f} s'}" for f, d in res)
            + f" (T = {T:.6f})",
        )

    # B3: path jerk 1e6 on the half ellipse: claim -64.6 %
    lines = []
    for a in (2000, 150):
        law, tl = torque_minimal_law(ell, cfg, T, limits=ToppLimits(a, 1e6), dyn=dyn, ds=1.25e-4)
        r = own_resolve(cfg, PathTrajectory(ell, law, dyn), 2e-6)
        own = float(np.max(np.abs(r["tau"][r["inner"]])))
        lines.append((a, own, (own / tau0 - 1) * 100, law.duration))
    mv = plan_move(
        cfg,
        PICK,
        PLACE,
        MoveOptions(
            law=Law.TORQUE_MINIMAL,
            duration=T,
            path=PathShape.HALF_ELLIPSE,
            a_max=2000,
            j_max=1e6,
            check_limits=False,
        ),
    )
    r = own_resolve(cfg, mv.trajectory, 2e-6)
    own_pm = float(np.max(np.abs(r["tau"][r["inner"]])))
    ok = abs(lines[0][2] - (-64.6)) < 0.15 and abs(mv.trajectory.law.duration - T) < 1e-9
    report(
        "B3 torque-minimal, path jerk 1e6, half ellipse",
        ok,
        "; ".join(
            f"a_max {a}: own peak {o:.2f} N.m ({p:+.1f} %), duration {d:.6f}"
            for a, o, p, d in lines
        )
        + f"; plan_move(TORQUE_MINIMAL, HALF_ELLIPSE, a_max 2000, j_max 1e6): own peak {own_pm:.2f} N.m "
        f"({(own_pm / tau0 - 1) * 100:+.1f} %), duration {mv.trajectory.law.duration:.6f}",
    )
    mv = plan_move(
        cfg,
        PICK,
        PLACE,
        MoveOptions(
            law=Law.TORQUE_MINIMAL,
            duration=T,
            path=PathShape.CLOTHOID,
            a_max=2000,
            j_max=1e8,
            check_limits=False,
        ),
    )
    r = own_resolve(cfg, mv.trajectory, 2e-6)
    own_pm = float(np.max(np.abs(r["tau"][r["inner"]])))
    report(
        "B4 plan_move(TORQUE_MINIMAL, CLOTHOID, a_max 2000, j_max 1e8) (default ds)",
        abs(mv.trajectory.law.duration - T) < 1e-9 and own_pm < 82.0,
        f"own peak {own_pm:.2f} N.m ({(own_pm / tau0 - 1) * 100:+.1f} %), duration {mv.trajectory.law.duration:.6f}",
    )


# ---------------------------------------------------------------- (c) Cartesian jerk / acceleration
def fd_peaks(traj, h):
    """Own peak ||a|| and ||j|| of the tool point from positions only (central differences, step h)."""
    T = traj.law.duration
    t = np.linspace(0.0, T, int(round(T / h)) + 1)
    hh = t[1] - t[0]
    x = np.asarray(traj.sample_at(t).X)[:, :3]
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / hh**2
    jerk = (x[4:] - 2 * x[3:-1] + 2 * x[1:-3] - x[:-4]) / (2 * hh**3)
    return float(np.max(np.linalg.norm(acc, axis=1))), float(np.max(np.linalg.norm(jerk, axis=1)))


def part_c():
    from par4_planner.motion.cycle import Law, MoveOptions, plan_move
    from par4_planner.motion.paths import cycle_path
    from par4_planner.motion.topp import ToppLimits, cartesian_jerk_peak, time_optimal_law
    from par4_planner.motion.trajectory import PathTrajectory

    cfg = load_robot_config().with_payload(0.1)
    dyn = Dynamics(cfg)
    clo = cycle_path(PICK[:3], PLACE[:3], rise=0.0, corner=0.025)
    for jm, J in ((5e3, None), (5e3, 5e3), (5e3, 2e4), (1e5, 2e4), (1e5, 5e4), (1e6, 1e5)):
        try:
            law = time_optimal_law(clo, cfg, ToppLimits(150, jm, cartesian_jerk=J), dyn=dyn)
        except Exception as e:
            report(
                f"C1 time-optimal j_max={jm:g}, cartesian_jerk={J}",
                False,
                f"{type(e).__name__}: {e}",
            )
            continue
        traj = PathTrajectory(clo, law, dyn)
        a1, j1 = fd_peaks(traj, 1e-5)
        a2, j2 = fd_peaks(traj, 2e-6)
        jr = cartesian_jerk_peak(clo, law)
        pk = traj.peaks()
        ok = True if J is None else max(j1, j2) <= J * (1 + 1e-3)
        report(
            f"C1 time-optimal j_max={jm:g}, cartesian_jerk={J}",
            ok,
            f"T = {law.duration:.6f} s; own FD ||j|| peak {j1:.1f} (h=10us) / {j2:.1f} (h=2us); "
            f"cartesian_jerk_peak {jr:.1f}; peaks().jerk {pk.jerk:.1f}; own ||a|| {max(a1, a2):.2f} vs peaks() {pk.acceleration:.2f}",
        )
    for J in (1e4, 3e4):
        mv = plan_move(
            cfg,
            PICK,
            PLACE,
            MoveOptions(
                law=Law.TIME_OPTIMAL,
                a_max=150,
                j_max=1e5,
                cartesian_jerk_max=J,
                check_limits=False,
            ),
        )
        a1, j1 = fd_peaks(mv.trajectory, 2e-6)
        report(
            f"C2 plan_move(TIME_OPTIMAL, cartesian_jerk_max={J:g})",
            j1 <= J * (1 + 1e-3),
            f"T = {mv.trajectory.law.duration:.6f} s, own FD ||j|| peak {j1:.1f}, ||a|| {a1:.2f}",
        )
    # accel-only bound at the full a_max
    rows = []
    for ds in (2e-3, 5e-4, 2.5e-4, 1.25e-4):
        t0 = time.perf_counter()
        law = time_optimal_law(clo, cfg, ToppLimits(150, 1e12), dyn=dyn, ds=ds, accel_fraction=1.0)
        el = time.perf_counter() - t0
        traj = PathTrajectory(clo, law, dyn)
        a_fd, _ = fd_peaks(traj, 1e-6)
        t = np.linspace(0, law.duration, 200001)
        sv, vv, av, _ = law.evaluate(t)
        P = clo.evaluate(sv)
        acc = P.ddp * (vv**2)[:, None] + P.dp * av[:, None]
        a_an = float(np.max(np.linalg.norm(acc, axis=1)))
        rows.append(
            (ds, 2 * law.duration, a_an, a_fd, traj.peaks().acceleration, el, law_jumps(law)[0])
        )
    ok = all(0.2338 <= r[1] <= 0.2342 for r in rows[1:]) and all(
        r[2] <= 150 * (1 + 1e-5) for r in rows
    )
    report(
        "C3 accel-only bound a_max=150, accel_fraction=1 (round trip = 2 x one way)",
        ok,
        " | ".join(
            f"ds={r[0]:.2e}: {r[1]:.5f} s, own ||p'' v^2 + p' a|| {r[2]:.4f}, peaks() {r[4]:.4f} ({r[5]:.1f} s)"
            for r in rows
        ),
    )
    report(
        "C4 CubicLaw continuity (accel-only laws): position of the tool from 1-us samples",
        all(r[6] < 1e-12 for r in rows),
        " | ".join(
            f"ds={r[0]:.2e}: max s jump at piece joins {r[6]:.2e} m, FD ||a|| (h=1us) {r[3]:.0f} m/s^2"
            for r in rows
        ),
    )


def law_jumps(law):
    """Own check: does piece k end where piece k+1 starts? (max |s| jump [m], max |v| jump [m/s])."""
    m = len(law.j)
    dt = np.diff(law.t)[:m]
    s0, v0, a0, j0 = law.s[:m], law.v[:m], law.a[:m], law.j[:m]
    se = s0 + v0 * dt + a0 * dt**2 / 2 + j0 * dt**3 / 6
    ve = v0 + a0 * dt + j0 * dt**2 / 2
    return float(np.max(np.abs(se[:-1] - law.s[1:m]))), float(np.max(np.abs(ve[:-1] - law.v[1:m])))


# ---------------------------------------------------------------- (d) hostile planner inputs
def part_d():
    from par4_planner.motion.cycle import Law, MoveOptions, PlanningError, plan_move
    from par4_planner.motion.paths import cycle_path
    from par4_planner.motion.topp import ToppLimits, time_optimal_law, torque_minimal_law
    from par4_planner.motion.trajectory import PathTrajectory

    cfg = load_robot_config().with_payload(0.1)
    dyn = Dynamics(cfg)
    clo = cycle_path(PICK[:3], PLACE[:3], rise=0.0, corner=0.025)
    lines, allok = [], True
    for d in (0.05, 0.0, -0.1, math.nan, math.inf, -math.inf):
        try:
            law, tl = torque_minimal_law(clo, cfg, d, limits=ToppLimits(150, 1e5), dyn=dyn)
            lines.append(f"duration {d}: returned law of {law.duration} s, tau {tl} (NO ERROR)")
            allok = False
        except PlanningError as e:
            lines.append(f"duration {d}: PlanningError('{str(e)[:90]}')")
        except Exception as e:
            lines.append(f"duration {d}: {type(e).__name__}('{str(e)[:90]}') (NOT PlanningError)")
            allok = False
    report("D1 torque_minimal_law with bad durations", allok, "; ".join(lines))
    # long duration works and lasts it
    try:
        law, tl = torque_minimal_law(clo, cfg, 2.0, limits=ToppLimits(150, 1e5), dyn=dyn)
        pk = PathTrajectory(clo, law, dyn).peaks()
        report(
            "D2 torque_minimal_law duration 2 s",
            abs(law.duration - 2.0) < 1e-9 and np.max(pk.torque) <= tl * (1 + 1e-6),
            f"duration {law.duration:.9f}, tau_limit {tl:.3f}, achieved {np.max(pk.torque):.3f} N.m",
        )
    except Exception as e:
        report("D2 torque_minimal_law duration 2 s", False, f"{type(e).__name__}: {e}")
    lines, allok = [], True
    for d in (None, 0.05, math.nan, -1.0):
        try:
            mv = plan_move(
                cfg,
                PICK,
                PLACE,
                MoveOptions(law=Law.TORQUE_MINIMAL, duration=d, check_limits=False),
            )
            lines.append(
                f"plan_move duration {d}: returned {mv.trajectory.law.duration} s (NO ERROR)"
            )
            allok = False
        except PlanningError as e:
            lines.append(f"plan_move duration {d}: PlanningError('{str(e)[:90]}')")
        except Exception as e:
            lines.append(
                f"plan_move duration {d}: {type(e).__name__}('{str(e)[:90]}') (NOT PlanningError)"
            )
            allok = False
    report("D3 plan_move(TORQUE_MINIMAL) with missing/bad duration", allok, "; ".join(lines))
    lines, allok = [], True
    for f in (0.0, -0.5, 1.5, math.nan, 1.0, 0.5):
        try:
            law = time_optimal_law(clo, cfg, ToppLimits(150, 1e5), dyn=dyn, accel_fraction=f)
            good = f in (1.0, 0.5)
            lines.append(
                f"accel_fraction {f}: law {law.duration:.6f} s" + ("" if good else " (NO ERROR)")
            )
            allok &= good
        except PlanningError as e:
            lines.append(f"accel_fraction {f}: PlanningError('{str(e)[:80]}')")
            allok &= f not in (1.0, 0.5)
        except Exception as e:
            lines.append(
                f"accel_fraction {f}: {type(e).__name__}('{str(e)[:80]}') (NOT PlanningError)"
            )
            allok = False
    report(
        "D4 time_optimal_law accel_fraction 0 / <0 / >1 / NaN / 1 / 0.5", allok, "; ".join(lines)
    )
    lines, allok = [], True
    for lim in (
        ToppLimits(150, 1e5, cartesian_jerk=0.0),
        ToppLimits(150, 1e5, cartesian_jerk=-1.0),
        ToppLimits(150, 1e5, cartesian_jerk=math.nan),
        ToppLimits(150, 1e5, cartesian_jerk=1.0),
    ):
        try:
            law = time_optimal_law(clo, cfg, lim, dyn=dyn)
            lines.append(f"cartesian_jerk {lim.cartesian_jerk}: law {law.duration:.4f} s")
            if lim.cartesian_jerk != 1.0:
                allok = False
            else:
                _, j = fd_peaks(PathTrajectory(clo, law, dyn), 2e-4)
                lines[-1] += f" own FD jerk {j:.3f}"
                allok &= j <= 1.0 * 1.001
        except PlanningError as e:
            lines.append(f"cartesian_jerk {lim.cartesian_jerk}: PlanningError('{str(e)[:80]}')")
        except Exception as e:
            lines.append(
                f"cartesian_jerk {lim.cartesian_jerk}: {type(e).__name__}('{str(e)[:80]}') (NOT PlanningError)"
            )
            allok = False
    report("D5 cartesian_jerk 0 / <0 / NaN / tiny", allok, "; ".join(lines))


if __name__ == "__main__":
    parts = sys.argv[1:] or ["a", "b", "c", "d"]
    for p in parts:
        globals()["part_" + p]()
    print("\nSUMMARY")
    for name, ok, det in RESULTS:
        print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    print(f"{sum(ok for _, ok, _ in RESULTS)}/{len(RESULTS)} passed")
