# ruff: noqa  (a peer's reproducer, kept as it wrote it: see README.md here)
"""Robot idle at rest at home. A goal stamped 0.3 s in the future whose first point (t = 0) is
the current position with velocity v0: taken up at once (idle, nothing queued); before its
stamp the plan samples clamp to the first knot (position held, velocity v0), then at the stamp
the commanded position starts moving at v0 within one period."""

from common import *
from par4_driver.control.controller import Controller
from par4_driver.hardware.mock import MockHardware

hw = MockHardware()
hw.configure(dyn.config, {"fidelity": "ideal"})
hw.activate()
ctl = Controller(dyn.config, hw, ControllerParams())
ctl.step(0.0)
assert ctl.enable(0.0).ok
DT = 1e-3
log = []


def run(t0, t1):
    t = t0
    while t < t1 - 1e-12:
        t += DT
        ctl.step(t)
        log.append((t, ctl.desired[0].copy(), ctl.desired[1].copy()))
    return t


t = run(0.0, 0.2)
v0 = -4.0
B = plan_from_points(
    NAMES,
    [0.0, 0.05],
    [list(home_q), list(home_q + v0 * 0.05)],
    [[v0] * 4, [v0] * 4],
    [[0] * 4] * 2,
    [],
    ctl.limits,
)
B.start = t + 0.3
B.start_now = False
g = ctl.submit(B, t)
print("accepted:", g.status.value, "mode", ctl.mode.value)
t = run(t, t + 0.6)
T = np.array([r[0] for r in log])
Q = np.array([r[1][0] for r in log])
QD = np.array([r[2][0] for r in log])
a = np.diff(np.diff(Q)) / DT**2
k = int(np.argmax(np.abs(a)))
print(
    f"max |finite-difference accel| of commanded joint_1: {abs(a[k]):.0f} rad/s^2 at t = {T[k + 1]:.3f} s (limit {LIM.acceleration:.0f})"
)
for tt in (0.25, 0.4, 0.499, 0.5, 0.501, 0.502):
    j = int(np.argmin(abs(T - tt)))
    print(
        f" t={T[j]:.3f} q1={Q[j]:.6f} commanded qd1={QD[j]:.3f} dq1/dt={(Q[j] - Q[j - 1]) / DT:.3f}"
    )
