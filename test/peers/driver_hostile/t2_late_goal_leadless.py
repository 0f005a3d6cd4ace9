# ruff: noqa  (a peer's reproducer, kept as it wrote it: see README.md here)
"""A stamped goal whose first point is at t = 0.5 s with a velocity, taken up late (its stamp
0.2 s past) while another goal executes: the splice targets plan.sample(0.2), which, with no
lead-in, is the first knot clamped (position held, velocity v0). The set-point then holds its
position while commanding v0, and at t[0] the position starts moving at v0 in one period."""

from common import *
from par4_driver.control.controller import Controller
from par4_driver.hardware.mock import MockHardware


def make_controller(dyn):
    hw = MockHardware()
    hw.configure(dyn.config, {"fidelity": "ideal"})
    hw.activate()
    c = Controller(dyn.config, hw, ControllerParams())
    c.step(0.0)
    assert c.enable(0.0).ok
    return c, hw


from par4_driver.control.execution import plan_from_points

ctl, hw = make_controller(dyn)
DT = 1e-3


def run(t0, t1, log):
    t = t0
    while t < t1 - 1e-12:
        t += DT
        ctl.step(t)
        log.append(
            (
                t,
                ctl.desired[0].copy(),
                ctl.desired[1].copy(),
                ctl.desired[2].copy(),
                ctl.mode.value,
            )
        )
    return t


log = []
t = run(0.0, 0.5, log)
q = list(home_q)
A = plan_from_points(NAMES, [0.0, 2.0], [q, q], [[0] * 4] * 2, [[0] * 4] * 2, [], ctl.limits)
A.start_now = True
ctl.submit(A, t)
t = run(t, 0.6, log)
v0 = -4.0
p0 = home_q.copy()
p1 = home_q + v0 * 0.05
B = plan_from_points(
    NAMES, [0.5, 0.55], [list(p0), list(p1)], [[v0] * 4, [v0] * 4], [[0] * 4] * 2, [], ctl.limits
)
B.start = t - 0.2
B.start_now = False
g = ctl.submit(B, t)
print("B accepted, status", g.status, "mode", ctl.mode, "lead:", B.lead is not None)
t = run(t, t + 0.7, log)
T = np.array([r[0] for r in log])
Q = np.array([r[1] for r in log])
QD = np.array([r[2] for r in log])
sel = (T > 0.6) & (T < 1.2)
dq = np.diff(Q[:, 0]) / DT
ddq = np.diff(dq) / DT
i = np.flatnonzero(sel[2:]) + 0
k = int(np.argmax(np.abs(ddq[i])))
k = i[k]
print(
    f"max |finite-difference accel| of commanded joint_1 position: {abs(ddq[k]):.0f} rad/s^2 at t={T[k + 1]:.3f} (limit {LIM.acceleration})"
)
for tt in (0.75, 0.8, 0.85, 0.89, 0.9, 0.901, 0.902, 0.95):
    j = int(np.argmin(abs(T - tt)))
    print(
        f" t={T[j]:.3f} q1={Q[j, 0]:.6f} cmd qd1={QD[j, 0]:.3f}  d(q1)/dt={(Q[j, 0] - Q[j - 1, 0]) / DT:.3f}"
    )
