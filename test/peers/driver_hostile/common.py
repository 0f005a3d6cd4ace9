# ruff: noqa  (a peer's reproducer, kept as it wrote it: see README.md here)
import numpy as np, math, sys

sys.path.insert(0, "/work/main/test/driver")
from par4_driver.control.controller import ControllerParams, execution_limits, motion_checker
from par4_driver.control.execution import (
    GoalRejected,
    JointTrajectoryPlan,
    ResultCode,
    plan_from_points,
)
from par4_driver.model.config import load_robot_config, JOINT_NAMES
from par4_driver.model.dynamics import Dynamics

config = load_robot_config()
dyn = Dynamics(config)
PARAMS = ControllerParams()
checker = motion_checker(config, PARAMS, dyn)
LIM = execution_limits(config)
home_q = dyn.kin.joints_from_pose(dyn.kin.home_pose)
NAMES = list(JOINT_NAMES)


def herm(t, p, v=None, a=None, ts=None):
    """independent evaluation of ros2_controllers-style interpolation at ts"""
    t = np.asarray(t, float)
    p = np.asarray(p, float)
    out_q = []
    out_v = []
    out_a = []
    for x in ts:
        k = min(max(np.searchsorted(t, x, side="right") - 1, 0), len(t) - 2)
        h = t[k + 1] - t[k]
        s = x - t[k]
        p0, p1 = p[k], p[k + 1]
        if v is None:
            out_q.append(p0 + (p1 - p0) * s / h)
            out_v.append((p1 - p0) / h)
            out_a.append(np.zeros(4))
            continue
        v0, v1 = v[k], v[k + 1]
        if a is None:
            c2 = (3 * (p1 - p0) / h - 2 * v0 - v1) / h
            c3 = (-2 * (p1 - p0) / h + v0 + v1) / h**2
            out_q.append(p0 + v0 * s + c2 * s * s + c3 * s**3)
            out_v.append(v0 + 2 * c2 * s + 3 * c3 * s * s)
            out_a.append(2 * c2 + 6 * c3 * s)
        else:
            a0, a1 = a[k], a[k + 1]
            c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h * h) / (2 * h**3)
            c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h * h) / (
                2 * h**4
            )
            c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * h - (a0 - a1) * h * h) / (2 * h**5)
            out_q.append(p0 + v0 * s + a0 / 2 * s * s + c3 * s**3 + c4 * s**4 + c5 * s**5)
            out_v.append(v0 + a0 * s + 3 * c3 * s * s + 4 * c4 * s**3 + 5 * c5 * s**4)
            out_a.append(a0 + 6 * c3 * s + 12 * c4 * s * s + 20 * c5 * s**3)
    return np.array(out_q), np.array(out_v), np.array(out_a)


def model_eval(q, qd, qdd):
    X, ok = dyn.kin.assemble(q)
    r = np.hypot(X[:, 0], X[:, 1])
    ws = config.workspace
    Xd, Xdd = dyn.kin.pose_acceleration(X, q, qd, qdd)
    tau = dyn.torques(X, Xd, Xdd, q, qd, qdd)
    return dict(
        ok=ok.all(),
        rmax=np.nanmax(r),
        rlim=ws.diameter / 2,
        zmin=np.nanmin(X[:, 2]),
        zlo=ws.z_min,
        zmax=np.nanmax(X[:, 2]),
        zhi=ws.z_max,
        taumax=np.nanmax(np.abs(tau)),
        taulim=LIM.torque,
    )


def verdict(plan):
    try:
        checker.check_plan(plan)
        return "ACCEPTED"
    except GoalRejected as e:
        return f"REJECTED {e.code.name}: {str(e)[:160]}"
    except Exception as e:
        return f"BARE {type(e).__name__}: {e}"
