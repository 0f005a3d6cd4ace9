# ruff: noqa  (a peer's reproducer, kept as it wrote it: see README.md here)
"""Robot idle at rest at home; a start-now positions-only (linear) goal from the current
position whose first slope is -4 rad/s on all joints (the splice fades the velocity in over
blend_time) and which steps its slope by -2.9 rad/s at a knot inside the blend (2900 rad/s^2,
accepted alone). Each is checked on its own; the commanded motion carries both at once."""

from common import *
from par4_driver.control.controller import Controller
from par4_driver.hardware.mock import MockHardware
import sys


def trial(t1):
    hw = MockHardware()
    hw.configure(dyn.config, {"fidelity": "ideal"})
    hw.activate()
    ctl = Controller(dyn.config, hw, ControllerParams())
    ctl.step(0.0)
    assert ctl.enable(0.0).ok
    DT = 1e-3
    log = []
    t = 0.0
    for _ in range(100):
        t += DT
        ctl.step(t)
    slopes = [-4.0, -6.9, -4.0, -1.1]
    dts = [t1, 0.01, 0.01, 0.01]
    tk = np.concatenate([[0], np.cumsum(dts)])
    qk = [home_q.copy()]
    for s, d in zip(slopes, dts):
        qk.append(qk[-1] + s * d)
    p = plan_from_points(NAMES, tk.tolist(), [list(x) for x in qk], [], [], [], ctl.limits)
    p.start_now = True
    try:
        g = ctl.submit(p, t)
    except GoalRejected as e:
        return f"rejected {e.code.name}: {e}"[:150]
    for _ in range(150):
        t += DT
        ctl.step(t)
        log.append(ctl.desired[0].copy())
    Q = np.array(log)
    a = np.diff(Q, 2, axis=0) / DT**2
    return f"accepted; max |finite-difference accel| of the commanded positions {np.abs(a).max():.0f} rad/s^2 (limit {LIM.acceleration:.0f})"


for t1 in (0.005, 0.01, 0.015, 0.02, 0.03):
    print(f"first knot at {t1}s:", trial(t1))
