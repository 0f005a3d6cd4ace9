# ruff: noqa  (a peer's reproducer, kept as it wrote it: see README.md here)
"""Two points both at home, 100 s apart, cubic with equal end velocities v on all joints:
the plate dips towards z_min mid-segment. Find the largest v the checker accepts, then
evaluate that accepted plan finely (0.1 ms) with independent code."""

from common import *

H = 100.0


def plan(v):
    t = np.array([0.0, H])
    q = np.vstack([home_q, home_q])
    qd = np.full((2, 4), v)
    return JointTrajectoryPlan(t, q, qd, None, None)


def ok(v):
    return verdict(plan(v)) == "ACCEPTED"


lo, hi = 0.0, 0.2
assert ok(lo) and not ok(hi), verdict(plan(hi))
for _ in range(50):
    m = (lo + hi) / 2
    lo, hi = (m, hi) if ok(m) else (lo, m)
v = lo
p = plan(v)
print("largest accepted v =", v, verdict(p))
print("just above:", verdict(plan(hi * 1.0000001)))
ts = np.arange(0.15 * H, 0.30 * H, 1e-4)
q, qd, qdd = herm(p.t, p.q, p.qd, None, ts)
m = model_eval(q, qd, qdd)
k = None
X, okk = dyn.kin.assemble(q)
z = X[:, 2]
i = int(np.argmin(z))
print(
    f"fine check: min z = {m['zmin']:.6f} m at t = {ts[i]:.4f} s (limit {m['zlo']}), excess {(m['zlo'] - m['zmin']) * 1e3:.3f} mm; assembled all: {m['ok']}"
)
# also the 1 ms loop samples
ts1 = np.arange(0, H, 1e-3)
q1, _, _ = herm(p.t, p.q, p.qd, None, ts1)
z1 = dyn.kin.assemble(q1)[0][:, 2]
print(
    f"at 1 ms loop samples: min z = {z1.min():.6f}; samples below z_min-1e-6: {(z1 < m['zlo'] - 1e-6).sum()}"
)
