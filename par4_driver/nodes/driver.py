"""Driver node ``par4_driver`` (lifecycle): hardware plugin, 1 kHz control loop, trajectories.

``ros2 run par4_driver driver --ros-args --params-file config/nodes.yaml``, then configure and
activate it (lifecycle services, or ``auto_start: true``). Interfaces:

- publishes ``joint_states`` (sensor_msgs/JointState, effort = motor torque [N·m]),
  ``digital_outputs`` (par4_msgs/TimedOutput, each output switch as it happens), ``/diagnostics``;
- action ``execute_trajectory`` (par4_msgs/ExecuteTrajectory) and topic ``joint_trajectory``;
- services ``enable`` (also clears a fault), ``stop`` (controlled Ruckig stop), ``home``
  (std_srvs/Trigger).

The node only translates; the loop logic lives in ``par4_driver.control.Controller``.
"""

from __future__ import annotations

import contextlib
import gc
import os
import queue
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from par4_msgs.action import ExecuteTrajectory
from par4_msgs.msg import TimedOutput

from ..config import default_config_path, load_robot_config
from ..control import Controller, ControllerParams, Goal, GoalStatus, Mode
from ..conversions import (
    duration_to_seconds,
    plan_from_msg,
    point_msg,
    seconds_to_duration,
    time_to_seconds,
)
from ..errors import Par4Error
from ..execution import JOINT_NAMES, GoalRejected, ResultCode

__all__ = ["DriverNode", "main"]


class LoopStats:
    """Control-loop period statistics over a sliding window (for diagnostics and the bench)."""

    def __init__(self, period: float, window: int = 2000) -> None:
        self.period = period
        self.samples = np.zeros(window)
        self.n = 0
        self.overruns = 0
        self.last: float | None = None

    def tick(self, now: float) -> float:
        dt = 0.0 if self.last is None else now - self.last
        if self.last is not None:
            self.samples[self.n % self.samples.size] = dt
            self.n += 1
            if dt > 1.5 * self.period:
                self.overruns += 1
        self.last = now
        return dt

    def summary(self) -> dict[str, float]:
        s = self.samples[: min(self.n, self.samples.size)]
        if s.size == 0:
            return {}
        p50, p99 = np.percentile(s, [50, 99])
        return {
            "period_p50_ms": float(p50 * 1e3),
            "period_p99_ms": float(p99 * 1e3),
            "period_max_ms": float(s.max() * 1e3),
            "period_error_p99_ms": float(np.percentile(np.abs(s - self.period), 99) * 1e3),
            "overruns": float(self.overruns),
            "cycles": float(self.n),
        }


class DriverNode(LifecycleNode):
    """Thin lifecycle adapter around ``Controller`` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("par4_driver", automatically_declare_parameters_from_overrides=True)
        defaults = {
            "robot_config": "",
            "hardware.plugin": "mock",
            "joint_names": list(JOINT_NAMES),
            "update_rate": 1000.0,
            "joint_states_rate": 250.0,
            "auto_start": False,
            "max_overruns_per_s": 500,
            "max_period": 0.02,
            "home_pose": [0.0, 0.0, -0.625, 0.0],
            "outputs": ["vacuum"],
            "realtime_priority": 50,
        }
        for f in ControllerParams.__dataclass_fields__:
            if f not in ("period", "outputs"):
                defaults[f] = float(getattr(ControllerParams(), f))
        for name, value in defaults.items():
            if not self.has_parameter(name):
                self.declare_parameter(name, value)
        self.controller: Controller | None = None
        self._loop: threading.Thread | None = None
        self._running = threading.Event()
        self._group = ReentrantCallbackGroup()
        self.stats: LoopStats | None = None
        if self.get_parameter("auto_start").value:
            self._auto = self.create_timer(0.05, self._auto_start)

    def _auto_start(self) -> None:
        self.destroy_timer(self._auto)
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    def _param(self, name: str):
        return self.get_parameter(name).value

    # ---- lifecycle ---------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        from ..hardware.interface import load_plugin

        try:
            path = self._param("robot_config") or str(default_config_path())
            self.config = load_robot_config(Path(path))
            names = list(self._param("joint_names"))
            if len(names) != 4 or len(set(names)) != 4:
                raise Par4Error(f"joint_names {names}: need 4 distinct names")
            self.joint_names = names
            plugin_name = self._param("hardware.plugin")
            self.hw = load_plugin(plugin_name)
            for key, value in self.hw.parameter_defaults().items():
                if not self.has_parameter(f"hardware.{key}"):
                    self.declare_parameter(f"hardware.{key}", value)
            hw_params = {
                k[len("hardware.") :]: p.value
                for k, p in self.get_parameters_by_prefix("").items()
                if k.startswith("hardware.") and k != "hardware.plugin"
            }
            self.hw.configure(self.config, hw_params)
            rate = float(self._param("update_rate"))
            if not 10.0 <= rate <= 5000.0:
                raise Par4Error(f"update_rate {rate} Hz: must be in [10, 5000]")
            kwargs = {
                f: self._param(f)
                for f in ControllerParams.__dataclass_fields__
                if f not in ("period", "outputs")
            }
            params = ControllerParams(
                period=1.0 / rate, outputs=tuple(self._param("outputs")), **kwargs
            )
            self.controller = Controller(self.config, self.hw, params)
            self.home_joints = self.controller.dyn.kin.joints_from_pose(
                np.array(
                    [
                        *self._param("home_pose")[:3],
                        self.controller.dyn.kin.plate_angle(self._param("home_pose")[3]),
                    ]
                )
            )
        except Exception as err:
            self.get_logger().error(f"configure failed: {err}")
            return TransitionCallbackReturn.FAILURE
        self._create_interfaces()
        self.get_logger().info(
            f"configured: robot '{self.config.name}', hardware '{plugin_name}' "
            f"({self.hw.status()}), {rate:.0f} Hz"
        )
        return TransitionCallbackReturn.SUCCESS

    def _create_interfaces(self) -> None:
        """Create the topics, services and action once, at the first configure.

        They live as long as the node: destroying entities while a multi-threaded executor is
        building its wait set in another thread crashes rclpy (``InvalidHandle: cannot use
        Destroyable because destruction was requested``), so cleanup keeps them and the
        callbacks answer "not configured" until the next configure.
        """
        if hasattr(self, "action"):
            return
        # deep history: a reliable writer whose history fills with unacknowledged samples blocks
        # in write() (holding the GIL), which would stall the control loop
        self.pub_js = self.create_publisher(JointState, "joint_states", 200)
        self.pub_out = self.create_publisher(TimedOutput, "digital_outputs", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.srv = [
            self.create_service(Trigger, "~/enable", self._on_enable, callback_group=self._group),
            self.create_service(Trigger, "~/stop", self._on_stop, callback_group=self._group),
            self.create_service(Trigger, "~/home", self._on_home, callback_group=self._group),
        ]
        self.sub = self.create_subscription(
            JointTrajectory, "joint_trajectory", self._on_topic, 10, callback_group=self._group
        )
        self.action = ActionServer(
            self,
            ExecuteTrajectory,
            "execute_trajectory",
            execute_callback=self._execute,
            goal_callback=lambda _g: GoalResponse.ACCEPT,
            cancel_callback=lambda _g: CancelResponse.ACCEPT,
            callback_group=self._group,
        )
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.hw.activate()
        except Exception as err:
            self.get_logger().error(f"activate failed: hardware: {err}")
            return TransitionCallbackReturn.FAILURE
        self._running.set()
        self._outbox: queue.Queue = queue.Queue(maxsize=1000)
        self._loop = threading.Thread(target=self._run_loop, name="par4_control", daemon=True)
        self._pub_thread = threading.Thread(
            target=self._run_publisher, name="par4_publish", daemon=True
        )
        self._loop.start()
        self._pub_thread.start()
        deadline = time.monotonic() + 2.0
        while self.controller.measured is None and time.monotonic() < deadline:
            time.sleep(0.002)
        msg = self.controller.enable(time.monotonic())
        self.get_logger().info(f"active: control loop running{'; ' + msg if msg else ''} (ready)")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_loop()
        self.hw.deactivate()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_loop()
        self.controller = None  # the interfaces stay (see _create_interfaces) and say so
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_loop()
        return TransitionCallbackReturn.SUCCESS

    def _shutdown_loop(self) -> None:
        if self.controller is not None and self._running.is_set():
            self.controller.stop(time.monotonic(), "driver deactivated")
            t_end = time.monotonic() + 1.0
            while self.controller.mode is Mode.STOPPING and time.monotonic() < t_end:
                time.sleep(0.005)
            self.controller.disable()
        self._running.clear()
        if self._loop is not None:
            self._loop.join(2.0)
            self._pub_thread.join(2.0)
            self._loop = None

    # ---- control loop thread -----------------------------------------------------------------

    def _realtime_priority(self) -> str:
        """Ask for SCHED_FIFO for the loop thread (works as root or with CAP_SYS_NICE)."""
        prio = int(self._param("realtime_priority"))
        if prio <= 0:
            return "normal scheduling (realtime_priority = 0)"
        try:
            os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(prio))
        except (PermissionError, OSError) as err:
            return f"normal scheduling (SCHED_FIFO {prio} refused: {err.strerror})"
        return f"SCHED_FIFO priority {prio}"

    def _run_loop(self) -> None:
        self.get_logger().info(f"control loop: {self._realtime_priority()}")
        ctl = self.controller
        period = ctl.params.period
        js_every = max(1, round(float(self._param("joint_states_rate")) ** -1 / period))
        max_period = float(self._param("max_period"))
        max_overruns = int(self._param("max_overruns_per_s"))
        self.stats = stats = LoopStats(period)
        recent: list[float] = []
        n_events = 0
        k = 0
        next_t = time.monotonic()
        while self._running.is_set():
            next_t += period
            # sleep most of the way, then spin: time.sleep alone overshoots by 50-100 µs
            remaining = next_t - time.monotonic()
            if remaining > 2.5e-4:
                time.sleep(remaining - 2e-4)
            while time.monotonic() < next_t:  # spin the last 0.2 ms, keeping the GIL
                pass
            now = time.monotonic()
            dt = stats.tick(now)
            if now - next_t > period:  # fell behind by a whole period: resynchronise
                next_t = now
            if dt > 1.5 * period:
                recent.append(now)
                recent = [t for t in recent if now - t < 1.0]
            if dt > max_period or (dt > 1.5 * period and len(recent) > max_overruns):
                ctl.stop(
                    now,
                    f"watchdog: control loop missed its deadline (period "
                    f"{dt * 1e3:.1f} ms, {len(recent)} overruns in 1 s)",
                )
            ctl.step(now)
            k += 1
            if k % js_every == 0 and ctl.measured is not None:
                # hand over, never publish here: a DDS write can block (reliable QoS with a
                # slow subscriber) and the loop must not wait for anybody
                ros_ns = self.get_clock().now().nanoseconds - round((time.monotonic() - now) * 1e9)
                self._handover(("js", ros_ns, tuple(a.copy() for a in ctl.measured)))
            if len(ctl.output_events) > n_events:
                self._handover(("out", ctl.output_events[n_events:]))
                n_events = len(ctl.output_events)

    def _handover(self, item: tuple) -> None:
        # the publisher is stuck: losing a sample beats blocking the loop
        with contextlib.suppress(queue.Full):
            self._outbox.put_nowait(item)

    def _run_publisher(self) -> None:
        """Publish what the loop handed over; drops stale joint states when behind."""
        while self._running.is_set() or not self._outbox.empty():
            try:
                item = self._outbox.get(timeout=0.05)
            except queue.Empty:
                continue
            if item[0] == "js":
                while not self._outbox.empty():  # keep only the newest joint state
                    nxt = self._outbox.get_nowait()
                    if nxt[0] != "js":
                        self._publish_outputs(nxt[1])
                        continue
                    item = nxt
                self._publish_joint_states(item[1], item[2])
            else:
                self._publish_outputs(item[1])

    def _publish_joint_states(self, ros_ns: int, meas) -> None:
        msg = JointState()
        msg.header.stamp = Time(nanoseconds=ros_ns).to_msg()  # when the hardware was read
        msg.name = self.joint_names
        msg.position, msg.velocity, msg.effort = ([float(v) for v in a] for a in meas)
        self.pub_js.publish(msg)

    def _publish_outputs(self, events) -> None:
        goal = self.controller.goal
        for t_mono, name, value in events:
            msg = TimedOutput(name=name, value=value)
            start = goal.plan.start if goal is not None else t_mono
            msg.time_from_start = seconds_to_duration(max(t_mono - start, 0.0))
            self.pub_out.publish(msg)

    # ---- goals -------------------------------------------------------------------------------

    def _plan(self, traj: JointTrajectory, outputs=(), request=None):
        ctl = self.controller
        if ctl is None:
            raise GoalRejected(ResultCode.NOT_ACTIVE, "driver is not configured")
        plan = plan_from_msg(traj, ctl.limits, outputs=outputs, known_outputs=ctl.params.outputs)
        now_mono = time.monotonic()
        stamp = time_to_seconds(traj.header.stamp)
        if stamp > 0.0:
            # header.stamp is ROS time: map it to the monotonic clock of the loop
            plan.start = stamp - self._ros_minus_monotonic()
        else:
            plan.start, plan.start_now = now_mono, True
        p = ctl.params
        if request is not None:
            for attr, default in (
                ("path_tolerance", p.path_tolerance),
                ("goal_tolerance", p.goal_tolerance),
            ):
                vals = list(getattr(request, attr))
                if vals and len(vals) != 4:
                    raise GoalRejected(ResultCode.INVALID_GOAL, f"{attr} needs 4 values or none")
                setattr(plan, attr, np.array(vals if vals else [default] * 4, dtype=float))
            gtt = duration_to_seconds(request.goal_time_tolerance)
            plan.goal_time_tolerance = gtt if gtt > 0 else p.goal_time_tolerance
        else:
            plan.path_tolerance = np.full(4, p.path_tolerance)
            plan.goal_tolerance = np.full(4, p.goal_tolerance)
            plan.goal_time_tolerance = p.goal_time_tolerance
        return plan, now_mono

    def _ros_minus_monotonic(self) -> float:
        """ROS time − monotonic time [s], read tightly (the best of three readings)."""
        best = (np.inf, 0.0)
        for _ in range(3):
            m1 = time.monotonic()
            r = self.get_clock().now().nanoseconds * 1e-9
            m2 = time.monotonic()
            best = min(best, (m2 - m1, r - 0.5 * (m1 + m2)))
        return best[1]

    def _on_topic(self, msg: JointTrajectory) -> None:
        try:
            plan, now = self._plan(msg)
            self.controller.submit(plan, now)
        except GoalRejected as err:
            self.get_logger().warning(f"joint_trajectory rejected ({err.code.name}): {err}")

    def _execute(self, handle):
        req = handle.request
        result = ExecuteTrajectory.Result()
        try:
            plan, now = self._plan(req.trajectory, req.outputs, req)
            goal = self.controller.submit(plan, now)
        except GoalRejected as err:
            self.get_logger().warning(f"goal rejected ({err.code.name}): {err}")
            result.error_code, result.error_string = int(err.code), str(err)
            handle.abort()
            return result
        fb = ExecuteTrajectory.Feedback()
        fb.joint_names = list(JOINT_NAMES)
        while not goal.done.wait(0.02):
            if handle.is_cancel_requested:
                self.controller.cancel(goal, time.monotonic())
            if goal.desired is not None and goal.actual is not None:
                fb.header.stamp = self.get_clock().now().to_msg()
                fb.desired = point_msg(*goal.desired)
                fb.actual = point_msg(goal.actual[0], goal.actual[1], effort=goal.actual[2])
                fb.error = point_msg(
                    goal.desired[0] - goal.actual[0], goal.desired[1] - goal.actual[1]
                )
                fb.progress = goal.progress
                handle.publish_feedback(fb)
        result.error_code, result.error_string = int(goal.code), goal.message
        result.max_following_error = [float(v) for v in goal.max_error]
        result.final_error = [float(v) for v in goal.final_error]
        self._finish(handle, goal)
        return result

    @staticmethod
    def _finish(handle, goal: Goal) -> None:
        if goal.status is GoalStatus.SUCCEEDED:
            handle.succeed()
        elif goal.status is GoalStatus.CANCELED and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()

    def _on_set_parameters(self, params):
        """Forward run-time changes of ``hardware.*`` to plugins that support ``inject``."""
        from rcl_interfaces.msg import SetParametersResult

        changes = {
            p.name[len("hardware.") :]: p.value
            for p in params
            if p.name.startswith("hardware.") and p.name != "hardware.plugin"
        }
        if changes and self.controller is not None:
            inject = getattr(self.hw, "inject", None)
            if inject is None:
                return SetParametersResult(
                    successful=False, reason="this hardware plugin takes no run-time parameters"
                )
            try:
                with self.controller.lock:
                    inject(**changes)
            except Exception as err:
                return SetParametersResult(successful=False, reason=str(err))
            self.get_logger().warning(f"hardware parameters changed at run time: {changes}")
        return SetParametersResult(successful=True)

    # ---- services ----------------------------------------------------------------------------

    def _not_configured(self, res: Trigger.Response) -> bool:
        if self.controller is None:
            res.success, res.message = False, "driver is not configured (lifecycle: unconfigured)"
            return True
        return False

    def _on_enable(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self._not_configured(res):
            return res
        now = time.monotonic()
        msg = self.controller.reset(now) or self.controller.enable(now)
        res.success, res.message = not msg, msg or f"enabled ({self.controller.mode.value})"
        return res

    def _on_stop(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self._not_configured(res):
            return res
        self.controller.stop(time.monotonic(), "stop service")
        res.success, res.message = True, f"stopping ({self.controller.mode.value})"
        return res

    def _on_home(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self._not_configured(res):
            return res
        msg = self.controller.home(time.monotonic(), self.home_joints)
        res.success, res.message = not msg, msg or "homing"
        return res

    # ---- diagnostics -------------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        ctl = self.controller
        if ctl is None:
            return
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        loop = DiagnosticStatus(name="par4_driver: control loop", hardware_id="par4")
        stats = self.stats.summary() if self.stats else {}
        loop.level = DiagnosticStatus.OK
        if stats.get("overruns", 0) > 0:
            loop.level = DiagnosticStatus.WARN
        loop.message = f"{len(stats) and stats['period_p99_ms']:.3f} ms p99" if stats else "idle"
        loop.values = [KeyValue(key=k, value=f"{v:.4f}") for k, v in stats.items()]
        state = DiagnosticStatus(name="par4_driver: state", hardware_id="par4")
        state.level = DiagnosticStatus.ERROR if ctl.mode is Mode.FAULT else DiagnosticStatus.OK
        state.message = f"{ctl.mode.value}{': ' + ctl.reason if ctl.reason else ''}"
        state.values = [
            KeyValue(key="max_following_error_rad", value=f"{ctl.max_following_error:.6f}"),
            *(KeyValue(key=f"hardware.{k}", value=str(v)) for k, v in ctl.hw.status().items()),
        ]
        arr.status = [loop, state]
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run par4_driver driver``."""
    sys.setswitchinterval(2e-4)  # let the control thread take the GIL back quickly
    # Full garbage collections stop every thread for milliseconds: collect rarely, and move the
    # start-up objects out of the collector's sight.
    gc.set_threshold(50_000, 50, 100)
    rclpy.init(args=args)
    node = DriverNode()
    gc.freeze()
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node._shutdown_loop()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
