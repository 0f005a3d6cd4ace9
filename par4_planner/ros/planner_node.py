"""The pick-and-place planner node ``par4_planner`` (executable ``planner``): a thin adapter.

- subscribes ``vision/objects`` (par4_msgs/TrackedObjectArray), ``conveyor/state``
  (par4_msgs/ConveyorState), and ``joint_states`` while it recovers (a move back to the
  place station from the measured pose);
- serves ``request_pick`` (par4_msgs/RequestPick: a tracker's explicit request) and
  ``plan_cycle`` (par4_msgs/PlanCycle: offline planning of one move);
- sends cycles to the driver's ``execute_trajectory`` (stamped, chained, vacuum outputs);
- publishes ``pick_events`` (par4_msgs/PickEvent, one per object per state change) and
  ``/diagnostics`` (queue, planning time, belt state age, picks per minute, ledger).

All logic is in ``par4_planner.conveyor.planner.PickPlanner``; this module translates.
Planning runs in its own thread (a cycle takes 5-100 ms to plan), so detections are taken
while it works.
"""

from __future__ import annotations

import itertools
import math
import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import (
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.wait_for_message import wait_for_message
from sensor_msgs.msg import JointState

from par4_driver.control.execution import ResultCode
from par4_driver.errors import (
    InvalidMotionRequest,
    KinematicsError,
    Par4Error,
    PlanningError,
    UnreachablePose,
)
from par4_driver.model.config import JOINT_NAMES, default_config_path, load_robot_config
from par4_driver.model.robot import robot_dynamics
from par4_driver.ros.compat import ActionClient, run_node
from par4_driver.ros.conversions import seconds_to_duration, seconds_to_time, time_to_seconds
from par4_msgs.action import ExecuteTrajectory
from par4_msgs.msg import ConveyorState, PickEvent, TimedOutput, TrackedObjectArray
from par4_msgs.srv import PlanCycle, RequestPick
from par4_planner.conveyor.belt import BeltConfig
from par4_planner.conveyor.intercept import (
    CycleConfig,
    CyclePlan,
    InterceptCode,
    InterceptionError,
    PickWindow,
)
from par4_planner.conveyor.planner import (
    Event,
    PickPlanner,
    PlannerConfig,
    RequestCode,
    State,
    Strategy,
)
from par4_planner.conveyor.tracking import Detection, TrackerConfig
from par4_planner.motion.cycle import Law, MoveOptions, PathShape, plan_move
from par4_planner.motion.limits import LimitExceeded
from par4_planner.ros.client import trajectory_msg
from par4_planner.ros.qos import EVENTS_QOS

FRAME = "par4_base"
PLAN_PERIOD = 0.01  # [s] between planning steps (a step plans at most one cycle)
OUTCOME = {
    State.PICKED: PickEvent.PICKED,
    State.MISSED: PickEvent.MISSED,
    State.REJECTED: PickEvent.REJECTED,
    State.ABORTED: PickEvent.ABORTED,
    State.DETECTED: PickEvent.DETECTED,
    State.QUEUED: PickEvent.QUEUED,
    State.ACCEPTED: PickEvent.ACCEPTED,
}
LAWS = {
    PlanCycle.Request.LAW_ADAPTIVE: Law.ADAPTIVE,
    PlanCycle.Request.LAW_TIME_OPTIMAL: Law.TIME_OPTIMAL,
    PlanCycle.Request.LAW_SINE_RAMP: Law.SINE_RAMP,
    PlanCycle.Request.LAW_RUCKIG: Law.RUCKIG,
    PlanCycle.Request.LAW_TORQUE_MINIMAL: Law.TORQUE_MINIMAL,
}
PATHS = {
    PlanCycle.Request.PATH_DEFAULT: None,
    PlanCycle.Request.PATH_CLOTHOID: PathShape.CLOTHOID,
    PlanCycle.Request.PATH_HALF_ELLIPSE: PathShape.HALF_ELLIPSE,
}

PARAMS = {
    "robot_config": "",
    "strategy": "lookahead",  # fifo | edf | lookahead
    "lookahead": 4,
    "law": "time_optimal",  # adaptive | time_optimal | torque_minimal | sine_ramp
    "a_max": 150.0,
    "j_max": 1e5,
    "topp_step": 4e-3,
    "rise": 0.02,
    "corner": 0.025,
    "dwell": 0.03,
    "grasp_delay": 0.005,
    "release": 0.02,
    "place": [0.0, 0.30, -0.65, 0.0],
    "window_upstream": -0.40,
    "window_downstream": 0.40,
    "grasp_height": -0.70,
    "payload_mass": 0.1,
    "symmetry_classes": ["box"],
    "symmetry_deg": [90.0],
    "belt_direction": [1.0, 0.0, 0.0],
    "belt_rollover": 0.0,
    "belt_max_age": 0.1,
    "merge_distance": 0.02,
    "max_detection_age": 2.0,
    "min_confidence": 0.5,
    "min_frames": 10,
    "queue_size": 50,
    "pipeline": 3,
    "send_margin": 0.12,
    "first_margin": 0.4,
    "start_tolerance": 0.002,
    "retarget_min": 2e-4,
    "retarget_max": 5e-3,
    "diagnostics_rate": 1.0,
}


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("par4_planner")
        for name, default in PARAMS.items():
            self.declare_parameter(name, default)
        p = {n: self.get_parameter(n).value for n in PARAMS}
        path = p["robot_config"] or str(default_config_path())
        robot = load_robot_config(path)
        self.robot = robot.with_payload(float(p["payload_mass"]))
        self.dyn = robot_dynamics(self.robot)
        cycle = CycleConfig(
            options=MoveOptions(
                law=Law(p["law"]),
                rise=float(p["rise"]),
                corner=float(p["corner"]),
                a_max=float(p["a_max"]),
                j_max=float(p["j_max"]),
                topp_step=float(p["topp_step"]),
            ),
            place=tuple(float(v) for v in p["place"]),
            window=PickWindow(float(p["window_upstream"]), float(p["window_downstream"])),
            dwell=float(p["dwell"]),
            grasp_delay=float(p["grasp_delay"]),
            release=float(p["release"]),
            symmetry={
                c: math.radians(d)
                for c, d in zip(p["symmetry_classes"], p["symmetry_deg"], strict=True)
            },
            grasp_height=float(p["grasp_height"]),
        )
        self.config = PlannerConfig(
            cycle=cycle,
            belt=BeltConfig(
                direction=tuple(float(v) for v in p["belt_direction"]),
                rollover=float(p["belt_rollover"]),
                max_age=float(p["belt_max_age"]),
            ),
            tracker=TrackerConfig(
                merge_distance=float(p["merge_distance"]),
                max_detection_age=float(p["max_detection_age"]),
            ),
            strategy=Strategy(p["strategy"]),
            lookahead=int(p["lookahead"]),
            queue_size=int(p["queue_size"]),
            pipeline=int(p["pipeline"]),
            send_margin=float(p["send_margin"]),
            first_margin=float(p["first_margin"]),
            min_confidence=float(p["min_confidence"]),
            min_frames=int(p["min_frames"]),
            retarget_min=float(p["retarget_min"]),
            retarget_max=float(p["retarget_max"]),
        )
        self.start_tolerance = float(p["start_tolerance"])
        self.core = PickPlanner(self.robot, self.config, self.dyn)
        self.core.recovering = True  # cycles start at the place station: go there first
        self.core.cycles.move_estimate(np.zeros(3))  # the duration table, before any request
        self.lock = threading.Lock()
        self.goals: dict[str, object] = {}  # track id -> goal handle (the newest goal's)
        # a track's goals are numbered (a re-target sends a new goal for the same slot): the
        # newest number sent, and the goal a pending re-target replaces (number, handle)
        self.gen: dict[str, int] = {}
        self._goal_numbers = itertools.count()
        #: goal number -> [how long before its start it was sent, its answer time] [s]
        self.timing: dict[int, list[float]] = {}
        self.replaced: dict[str, tuple[int, object]] = {}
        # numbers of goals a re-target was sent for: their PREEMPTED result is the driver taking
        # the re-target, whenever it arrives (after the re-target's own result, it was taken for
        # the cycle failing: the chain after it was cancelled and a dozen objects passed)
        self.retargeted_gens: set[int] = set()
        self.picked_times: list[float] = []
        self.late_starts = 0
        self.leads: list[float] = []  # how long before its start each cycle was sent [s]
        self.last_planning_ms = math.nan

        deep = QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
        )
        self.create_subscription(TrackedObjectArray, "vision/objects", self._on_objects, deep)
        self.create_subscription(ConveyorState, "conveyor/state", self._on_belt, deep)
        # joint_states (250-1000 Hz) are read once per recovery, through a node of their own
        # that no executor spins (rclpy.wait_for_message): subscribed all the time, their
        # callbacks kept this Python executor busy (94 % of a core, belt states seconds late),
        # and destroying a subscription the executor is waiting on crashes rclpy 7.1.6
        self.js_node = rclpy.create_node("par4_planner_joints")
        self.pub_events = self.create_publisher(PickEvent, "pick_events", EVENTS_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(RequestPick, "request_pick", self._on_request)
        self.create_service(PlanCycle, "plan_cycle", self._on_plan_cycle)
        self.action = ActionClient(self, ExecuteTrajectory, "execute_trajectory")
        self.create_timer(1.0 / float(p["diagnostics_rate"]), self._diagnostics)
        # Planning runs in a thread of its own, not in an executor callback: a 20-100 ms plan
        # in a timer callback left the timer ready and its group busy, and rclpy's
        # MultiThreadedExecutor spun on that (100 % of a core, planning slowed to seconds)
        self._stop = threading.Event()
        self._planner_thread = threading.Thread(
            target=self._planning_loop, name="par4_planning", daemon=True
        )
        self._planner_thread.start()
        self.get_logger().info(
            f"planner ready: law {cycle.options.law.value}, strategy "
            f"{self.config.strategy.value}, window [{cycle.window.upstream}, "
            f"{cycle.window.downstream}] m, place {list(cycle.place)}"
        )

    # ---- time ---------------------------------------------------------------------------

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ---- inputs -------------------------------------------------------------------------

    def _on_belt(self, msg: ConveyorState) -> None:
        with self.lock:
            try:
                self.core.on_belt(
                    time_to_seconds(msg.header.stamp), msg.position, msg.velocity, msg.running
                )
            except ValueError as e:
                self.get_logger().warning(f"conveyor/state ignored: {e}", throttle_duration_sec=2)
        self._publish_events()

    @staticmethod
    def _detection(o, header_stamp: float) -> Detection:
        stamp = time_to_seconds(o.stamp)
        if stamp == 0.0:
            stamp = header_stamp
        v = o.position
        return Detection(
            o.id,
            o.class_name,
            stamp,
            (v.x, v.y, v.z),
            o.yaw,
            o.belt_position,
            o.confidence,
        )

    def _on_objects(self, msg: TrackedObjectArray) -> None:
        now = self.now()
        frame_ok = msg.header.frame_id in ("", FRAME)
        hs = time_to_seconds(msg.header.stamp)
        with self.lock:
            for o in msg.objects:
                self.core.on_detection(now, self._detection(o, hs), frame_ok)
        self._publish_events()

    def _on_request(self, req, res):
        now = self.now()
        det = self._detection(req.object, 0.0)
        place = np.array(
            [req.place_position.x, req.place_position.y, req.place_position.z, req.place_yaw]
        )
        ready = self.action.server_is_ready()
        with self.lock:
            code, reason, t_pick = self.core.request(now, det, place, ready)
            res.queue_length = self.core.pending()
        res.code = code.value
        res.accepted = code is RequestCode.ACCEPTED
        res.reason = reason
        res.expected_pick_time = seconds_to_time(t_pick) if res.accepted else Time()
        if not res.accepted:
            self.get_logger().info(f"request_pick {det.id!r} refused ({code.name}): {reason}")
        self._publish_events()
        return res

    # ---- planning -----------------------------------------------------------------------

    def _planning_loop(self) -> None:
        while not self._stop.wait(PLAN_PERIOD):
            try:
                self._plan_tick()
            except Exception as e:  # a bug must not end planning silently
                if not self.context.ok():
                    return
                self.get_logger().error(f"planning step failed: {e!r}")

    def destroy_node(self) -> None:
        self._stop.set()
        self._planner_thread.join(5.0)
        self.js_node.destroy_node()
        super().destroy_node()

    def _plan_tick(self) -> None:
        now = self.now()
        ready = self.action.server_is_ready()
        with self.lock:
            if not ready and self.core.in_flight:
                self.core.driver_lost(now, "the driver's execute_trajectory went away")
            for tid in self.core.overdue(now):
                self.get_logger().error(f"cycle for {tid!r}: no result from the driver")
                self.goals.pop(tid, None)
            c = None if self.core.recovering else self.core.candidates(now, ready)
        self._publish_events()
        if self.core.recovering and ready:
            self._recover()
            return
        if c is None:
            if ready:
                self._retarget()
                self._publish_events()
            return
        for track in c.tracks:
            try:
                plan = self.core.cycles.plan(track, c.belt, c.v, c.t_ready)
            except InterceptionError as err:
                with self.lock:
                    self.core.plan_failed(self.now(), track.id, err)
                continue
            except Par4Error as err:  # e.g. a sample outside the workspace
                with self.lock:
                    fail = InterceptionError(InterceptCode.UNREACHABLE, str(err))
                    self.core.plan_failed(self.now(), track.id, fail)
                continue
            self.last_planning_ms = plan.planning_time * 1e3
            with self.lock:
                self.core.record_planning(plan)
                ok = self.core.sent(self.now(), plan)
            if ok:
                self._send(plan)
            break
        self._retarget()
        self._publish_events()

    def _retarget(self) -> None:
        """Re-aim one cycle with the driver at its object's fresher prediction, if one moved."""
        with self.lock:
            cand = self.core.retarget_candidate(self.now())
        if cand is None:
            return
        plan, track, belt, blend_from = cand
        try:
            new = self.core.cycles.retarget(plan, track, belt, blend_from)
        except InterceptionError as err:
            with self.lock:
                self.core.retarget_counts[plan.track_id] += 1  # not again and again
            self.get_logger().info(f"cycle for {plan.track_id!r} not re-targeted: {err}")
            return
        old = self.goals.get(plan.track_id)
        if old is None:
            return  # its goal is not accepted yet: a refusal of the re-target could not tell
        with self.lock:
            ok = self.core.retargeted(self.now(), plan, new)
        if ok:
            old_gen = self.gen.get(plan.track_id, 0)
            self.replaced[plan.track_id] = (old_gen, old)
            self.retargeted_gens.add(old_gen)
            self._send(new)

    def _send(self, plan: CyclePlan) -> None:
        goal = ExecuteTrajectory.Goal()
        goal.trajectory = trajectory_msg(plan.samples, plan.t_start)
        goal.outputs = [
            TimedOutput(time_from_start=seconds_to_duration(t), name=name, value=value)
            for t, name, value in plan.outputs
        ]
        # a cycle started late meets the object late (0.5 m/s: 1 mm per 2 ms): the driver
        # refuses to run it rather than slip it (LATE_START), and the object is planned again
        goal.start_time_tolerance = seconds_to_duration(self.start_tolerance)
        lead = plan.t_start - self.now()
        self.get_logger().debug(f"cycle {plan.track_id}: sent {lead * 1e3:.0f} ms ahead")
        self.leads.append(lead)
        sent = time.monotonic()
        gen = next(self._goal_numbers)  # increasing over the node's life, never reused
        self.gen[plan.track_id] = gen
        self.timing[gen] = [lead, math.inf]  # lead, answer time [s] (set on the response)
        if len(self.timing) > 1000:
            del self.timing[next(iter(self.timing))]  # the oldest: its result never came
        fut = self.action.send_goal_async(goal)
        fut.add_done_callback(
            lambda f, tid=plan.track_id, t0=sent, g=gen: self._on_goal_response(tid, f, t0, g)
        )

    def _retarget_refused(self, track_id: str, why: str) -> None:
        """The re-targeted goal was refused: the goal it was to replace runs on."""
        with self.lock:
            self.core.retarget_answer(track_id, False)
        prev = self.replaced.pop(track_id, None)
        if prev is not None:
            self.gen[track_id], self.goals[track_id] = prev
            self.retargeted_gens.discard(prev[0])  # it runs on: its result is its own
        self.get_logger().warning(f"re-target of {track_id!r} refused ({why}): the cycle runs on")

    def _on_goal_response(self, track_id: str, fut, sent: float, gen: int) -> None:
        handle = fut.result()
        answer = time.monotonic() - sent
        if gen in self.timing:
            self.timing[gen][1] = answer
        with self.lock:
            self.core.answer_times.append(answer)
        if not handle.accepted and track_id in self.replaced:
            self._retarget_refused(track_id, "goal rejected")
            return
        if not handle.accepted:
            # The response says no more than that (the driver logs why). The robot did not
            # move: with other cycles in flight the chain holds, minus this one, and the most
            # likely cause is a start that would fall late (the driver's schedule behind the
            # plans after a host stall): the object is planned again, and no cycle is chained
            # onto the ones in flight until they are done. With none in flight, the robot may
            # not be where the planner thinks: abort and recover from the measured pose.
            with self.lock:
                others = any(c.track_id != track_id for c in self.core.in_flight)
                self.core.finished(
                    self.now(),
                    track_id,
                    False,
                    "the driver rejected the goal",
                    not_run=others,
                    late=others,
                )
            if not others:
                self._cancel_later(track_id)
            self._publish_events()
            return
        self.goals[track_id] = handle
        handle.get_result_async().add_done_callback(
            lambda f, tid=track_id, g=gen: self._on_result(tid, f, g)
        )

    def _on_result(self, track_id: str, fut, gen: int = 0) -> None:
        res = fut.result().result
        lead, answer = self.timing.pop(gen, (math.inf, 0.0))
        never_started = res.actual_start.sec == 0 and res.actual_start.nanosec == 0
        if res.error_code == ResultCode.PREEMPTED and (
            gen in self.retargeted_gens or gen < self.gen.get(track_id, gen)
        ):
            # an older goal of this slot, replaced by its re-target: the newer one runs (or
            # has already ended: its result came first)
            self.retargeted_gens.discard(gen)
            with self.lock:
                self.core.retarget_answer(track_id, True)
            if self.replaced.get(track_id, (None,))[0] == gen:
                self.replaced.pop(track_id, None)
            return
        self.retargeted_gens.discard(gen)
        if (
            track_id in self.replaced
            and gen == self.gen.get(track_id)
            and res.error_code != ResultCode.SUCCESSFUL
            and never_started
        ):
            # the loop refused the re-target before it ran (the goal it replaces runs on)
            self._retarget_refused(
                track_id, f"{ResultCode(res.error_code).name}: {res.error_string}"
            )
            return
        self.goals.pop(track_id, None)
        self.gen.pop(track_id, None)
        self.replaced.pop(track_id, None)
        ok = res.error_code == ResultCode.SUCCESSFUL
        # refused before it started (late start, a limit the driver's own check found): the
        # robot did not move, the chain behind it holds, the object is planned again; a
        # discontinuous start means the robot is not where the chain expects it: recovery
        late = not ok and never_started and res.error_code != ResultCode.DISCONTINUOUS_START
        reason = "" if ok else f"{ResultCode(res.error_code).name}: {res.error_string}"
        now = self.now()
        with self.lock:
            if ok:
                self.picked_times.append(now)
            self.core.finished(
                now,
                track_id,
                ok,
                reason,
                not_run=late,
                late=late and res.error_code == ResultCode.LATE_START,
                # answered after its start: the driver refused it on arrival (a slow answer),
                # not because the cycles before it slipped (those were answered in time)
                arrived_late=answer >= lead - self.start_tolerance,
            )
        if late:
            self.late_starts += 1
            self.get_logger().warning(
                f"cycle for {track_id!r} not run: {reason} (sent {lead * 1e3:.0f} ms before its "
                f"start, answered after {answer * 1e3:.0f} ms)"
            )
            return
        if not ok:
            self.get_logger().warning(f"cycle for {track_id!r} ended: {reason}")
            self._cancel_later(track_id)
        self._publish_events()

    def _cancel_later(self, track_id: str) -> None:
        for tid, handle in list(self.goals.items()):
            if tid != track_id:
                handle.cancel_goal_async()
                self.goals.pop(tid, None)

    def _recover(self) -> None:
        """Back to the place station from where the robot stands, then resume."""
        if self.goals:
            return  # a cancelled goal still ending
        _, msg = wait_for_message(
            JointState,
            self.js_node,
            "joint_states",
            qos_profile=qos_profile_sensor_data,
            time_to_wait=3.0,
        )
        try:
            q = np.array([msg.position[msg.name.index(n)] for n in JOINT_NAMES])
        except (AttributeError, ValueError, IndexError):
            self.get_logger().warning(
                "recovery: no joint_states from the driver in 3 s", throttle_duration_sec=5
            )
            return
        kin = self.dyn.kin
        X = kin.pose_from_joints(q)
        here = np.r_[X[:3], float(kin.tool_yaw(X[3]))]
        place = np.asarray(self.config.cycle.place, dtype=float)
        if np.linalg.norm(here[:3] - place[:3]) < 5e-4:
            with self.lock:
                self.core.recovered()
            self.get_logger().info("at the place station: picking resumes")
            return
        try:
            move = plan_move(
                self.robot,
                here,
                place,
                MoveOptions(law=Law.TIME_OPTIMAL, a_max=20.0),
                dynamics=self.dyn,
            )
        except PlanningError as e:
            self.get_logger().error(f"recovery move to the place station impossible: {e}")
            time.sleep(0.5)
            return
        goal = ExecuteTrajectory.Goal()
        goal.trajectory = trajectory_msg(move.samples)
        self.get_logger().info(
            f"recovery: {np.linalg.norm(here[:3] - place[:3]) * 1e3:.1f} mm back to the place "
            "station"
        )
        fut = self.action.send_goal_async(goal)
        done = threading.Event()
        fut.add_done_callback(lambda f: done.set())
        done.wait(5.0)
        if fut.done() and fut.result().accepted:
            rdone = threading.Event()
            rf = fut.result().get_result_async()
            rf.add_done_callback(lambda f: rdone.set())
            rdone.wait(move.duration + 5.0)
        time.sleep(0.05)

    # ---- plan_cycle ---------------------------------------------------------------------

    def _on_plan_cycle(self, req, res):
        t0 = time.perf_counter()

        def nan_or(v: float, default):
            return default if math.isnan(v) else v

        try:
            if req.law not in LAWS:
                raise InvalidMotionRequest(f"unknown law {req.law} (LAW_* constants)")
            if req.path not in PATHS:
                raise InvalidMotionRequest(f"unknown path {req.path} (PATH_* constants)")
            base = MoveOptions()
            opts = MoveOptions(
                law=LAWS[req.law],
                path=PATHS[req.path],
                rise=nan_or(req.rise, self.config.cycle.options.rise),
                corner=nan_or(req.corner, self.config.cycle.options.corner),
                a_max=nan_or(req.max_acceleration, self.config.cycle.options.a_max),
                j_max=nan_or(req.max_jerk, base.j_max),
                duration=None if math.isnan(req.duration) else req.duration,
                cartesian_jerk_max=(
                    None if math.isnan(req.max_cartesian_jerk) else req.max_cartesian_jerk
                ),
            )
            robot = self.robot if math.isnan(req.payload) else self.robot.with_payload(req.payload)
            sp, gp = req.start_position, req.goal_position
            sv, gv = req.start_velocity, req.goal_velocity
            move = plan_move(
                robot,
                [sp.x, sp.y, sp.z, req.start_yaw],
                [gp.x, gp.y, gp.z, req.goal_yaw],
                opts,
                dynamics=self.dyn if robot is self.robot else None,
                start_velocity=[sv.x, sv.y, sv.z],
                end_velocity=[gv.x, gv.y, gv.z],
            )
        except (PlanningError, ValueError) as e:
            res.success = False
            if isinstance(e, UnreachablePose | KinematicsError):
                res.code = PlanCycle.Response.UNREACHABLE
            elif isinstance(e, LimitExceeded):
                res.code = PlanCycle.Response.LIMIT_VIOLATED
            elif isinstance(e, ValueError):  # InvalidMotionRequest, a bad payload (ConfigError)
                res.code = PlanCycle.Response.INVALID_REQUEST
            else:
                res.code = PlanCycle.Response.PLANNING_FAILED
            res.message = str(e)
            res.planning_time = time.perf_counter() - t0
            return res
        s = move.samples
        res.success = True
        res.code = PlanCycle.Response.SUCCESS
        res.trajectory = trajectory_msg(s)
        res.duration = move.duration
        res.peak_torque = [float(v) for v in np.abs(s.tau).max(axis=0)]
        res.peak_acceleration = float(np.linalg.norm(s.Xdd[:, :3], axis=1).max())
        res.planning_time = time.perf_counter() - t0
        return res

    # ---- outputs ------------------------------------------------------------------------

    def _publish_events(self) -> None:
        with self.lock:
            events = self.core.take_events()
        for e in events:
            self.pub_events.publish(self._event_msg(e))

    @staticmethod
    def _event_msg(e: Event) -> PickEvent:
        m = PickEvent()
        m.header.stamp = seconds_to_time(e.stamp)
        m.header.frame_id = FRAME
        m.object_id = e.object_id
        m.outcome = OUTCOME[e.state]
        m.outcome_name = e.state.value
        m.reason = e.reason
        m.detection_time = seconds_to_time(e.detection_time)
        m.planned_pick_time = seconds_to_time(e.planned_pick_time)
        m.pick_position.x, m.pick_position.y, m.pick_position.z = (
            float(v) for v in e.pick_position
        )
        m.interception_error = math.nan
        m.cycle_time = e.cycle_time
        return m

    def _diagnostics(self) -> None:
        now = self.now()
        with self.lock:
            core = self.core
            pt = np.array(core.planning_times[-500:]) * 1e3
            pc = np.array(core.planning_cpu_times[-500:]) * 1e3
            ap = core.approach_plans[-500:]
            recent = [t for t in self.picked_times if now - t <= 60.0]
            span = min(60.0, now - self.picked_times[0]) if self.picked_times else 0.0
            values = {
                "queue_length": str(core.pending()),
                "in_flight": str(len(core.in_flight)),
                "planning_ms_p50": f"{np.percentile(pt, 50):.2f}" if pt.size else "nan",
                "planning_ms_p99": f"{np.percentile(pt, 99):.2f}" if pt.size else "nan",
                "planning_cpu_ms_p50": f"{np.percentile(pc, 50):.2f}" if pc.size else "nan",
                "planning_cpu_ms_p99": f"{np.percentile(pc, 99):.2f}" if pc.size else "nan",
                "approach_plans_mean": f"{sum(ap) / len(ap):.2f}" if ap else "nan",
                "approach_plans_max": str(max(ap)) if ap else "0",
                "belt_state_age_ms": f"{core.belt.age(now) * 1e3:.1f}",
                "picks_per_minute": f"{len(recent) / span * 60:.1f}" if span > 1 else "0",
                "seen": str(core.ledger.seen),
                **{s.value: str(core.ledger.outcomes[s]) for s in State if s in OUTCOME},
                "balanced": str(core.ledger.balanced(core.pending())),
                "recovering": str(core.recovering),
                "late_starts": str(self.late_starts),
                "retargets": str(core.retargets),
                "retarget_mm_max": f"{max(core.retarget_shifts) * 1e3:.2f}"
                if core.retarget_shifts
                else "0",
                "send_margin_ms": f"{core.margin() * 1e3:.0f}",
                "sent_ahead_ms_min": f"{min(self.leads[-100:]) * 1e3:.0f}"
                if self.leads
                else "nan",
            }
        st = DiagnosticStatus(name="par4_planner: picking", hardware_id="par4")
        st.level = DiagnosticStatus.OK
        st.message = f"{values['picks_per_minute']} picks/min, queue {values['queue_length']}"
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run par4_driver planner``."""
    # One executor thread, callbacks in arrival order: with rclpy's MultiThreadedExecutor an
    # entity ready while its group is busy made the executor spin (100 % CPU, detections of a
    # burst handled seconds late), and a reentrant group flooded its thread pool. Planning,
    # the slow part, runs in its own thread (PlannerNode._planning_loop).
    run_node(PlannerNode, args)


if __name__ == "__main__":
    main()
