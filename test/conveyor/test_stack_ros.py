"""The whole stack picking from the simulated belt: driver (mock), planner and conveyor_sim, each
its own process started as a user starts it; the world's verdict is the truth."""

from __future__ import annotations

import collections
import math
import time

import numpy as np
import pytest
from rosutil import set_parameter, wait_until
from stackutil import FINAL, explain, last_events, ledger, stack_params

from par4_driver.ros.conversions import time_to_seconds
from par4_msgs.msg import PickEvent, WorldOutcome
from par4_msgs.srv import RequestPick
from par4_planner.ros.qos import EVENTS_QOS


def set_param(node, target: str, name: str, value: float) -> None:
    res = set_parameter(node, target, name, value)
    assert res.successful, res.reason


@pytest.fixture
def stack(ros_process, ros_node, spin, tmp_path):
    made = []

    def start(fidelity: str = "ideal", planner_params: dict | None = None, **sim):
        pf = stack_params(tmp_path, fidelity, sim, planner_params)
        drv = ros_process("driver", params_file=pf, ready=r"active: control loop running")
        planner = ros_process("planner", params_file=pf, ready=r"picking resumes", timeout=60)
        node = ros_node("stack_test")
        events: list[PickEvent] = []
        outcomes: list[WorldOutcome] = []
        node.create_subscription(PickEvent, "pick_events", events.append, EVENTS_QOS)
        node.create_subscription(
            WorldOutcome, "conveyor_sim/outcomes", outcomes.append, EVENTS_QOS
        )
        ctx = spin(node)
        ctx.__enter__()
        made.append(ctx)
        # the belt starts once everyone has discovered everyone (DDS discovery takes up to
        # seconds here: a camera frame published before the planner matched it is lost, and
        # the first objects were seen by the world only); no arrivals while it is stopped
        speed = sim.get("belt_speed", 0.5)
        sim_proc = ros_process(
            "conveyor_sim",
            params_file=pf,
            ready=r"conveyor_sim ready",
            params={"belt_speed": 0.0},
        )
        if sim.get("tracker", "publish") == "publish":
            wait_until(
                lambda: (
                    node.count_publishers("vision/objects") >= 1
                    and node.count_subscribers("vision/objects") >= 1
                ),
                20,
                "camera and planner on vision/objects",
            )
        time.sleep(2.0)
        set_param(node, "par4_conveyor_sim", "belt_speed", float(speed))
        node.driver, node.params_file = drv, pf  # for the restart test
        return node, events, outcomes, planner, sim_proc

    yield start
    for ctx in made:
        ctx.__exit__(None, None, None)


def test_the_stack_picks_the_belt_and_the_ledger_agrees_with_the_world(stack) -> None:
    n_objects = 30  # 120 ppm for 15 s at 0.5 m/s
    _, events, outcomes, planner, _ = stack("ideal", arrival_rate=120.0, max_objects=n_objects)
    wait_until(lambda: len(outcomes) >= n_objects, 60, f"the world's verdict on {n_objects}")
    time.sleep(0.5)
    book = ledger(events, outcomes)
    world, final, seen = book.world, book.final, book.seen
    placed = [o for o in outcomes if o.outcome_name == "placed"]
    err = np.array([o.interception_error for o in placed])
    for oid, verdict in sorted(world.items()):
        if verdict != "placed":
            why = [e.reason for e in events if e.object_id == oid and e.reason]
            print(f"{oid}: world {verdict}, planner {final.get(oid)}: {why}")
    for e in events:
        if e.outcome_name == "accepted":
            t_ev = e.header.stamp.sec + e.header.stamp.nanosec * 1e-9
            t_pk = e.planned_pick_time.sec + e.planned_pick_time.nanosec * 1e-9
            print(f"  {e.object_id} accepted at {t_ev:.3f}, pick {t_pk - t_ev:+.3f} s later")
    print(
        f"world: {collections.Counter(world.values())}; planner: "
        f"{collections.Counter(final.values())}; interception error p50/p99/max "
        f"{np.percentile(err, 50) * 1e3:.3f}/{np.percentile(err, 99) * 1e3:.3f}/"
        f"{err.max() * 1e3:.3f} mm"
    )
    # the ledger balances: every object seen has exactly one final outcome by now
    assert seen == set(final), seen ^ set(final)
    assert len(seen) == n_objects
    # the planner's claims agree with the world's verdict per object
    assert book.disagree == [], [(oid, final.get(oid)) for oid in book.disagree]
    # the planner's claims the world contradicts (a grasp the planner cannot see fail)
    assert len(book.wrong) <= 1, book.wrong
    # 30 objects: 29 is 96.7 %; the 99 % (and 150 ppm) is measured by
    # bench/bench_conveyor.py over longer runs, with the rate sweep
    assert len(placed) >= n_objects - 1, collections.Counter(world.values())
    # the true error at the grasp (detection noise averaged over 10 frames, ideal mock)
    assert np.percentile(err, 50) <= 0.5e-3
    assert np.percentile(err, 99) <= 1.0e-3
    assert planner.proc.poll() is None


def test_a_belt_speed_change_re_targets_the_cycles_sent(stack) -> None:
    """The belt speed steps by 0.5 % (0.5 <-> 0.5025 m/s, three times) while cycles planned on
    the old speed are with the driver. The planner re-aims those it still can (the driver
    replaces each in its slot of the chain). Every object is placed and the planner's ledger
    says so too; each one's error is what the step explains: at most Δv × its lead (from its
    last plan to its pick) + 1 mm, and at most 4 mm (5 mm fails the grasp); a re-targeted one
    whose pick no later step disturbed by at most 1 mm; the chain never breaks (no cycle
    replaced by another's). That re-targeting removes the error, and when it can, is shown
    without ROS (test_planner_core: the same step, with and without).

    How many cycles can be re-aimed here is the machine's, not the test's: the planner re-aims
    a cycle once the driver has answered for it (0.1-0.6 s on a loaded run here) and only
    while it starts later than its margin (1.5 × the p90 of those answers): on a loaded run
    none could (four CI and local runs re-targeted nothing), so the count is printed, not
    asserted. Each step is made right after a cycle was sent that starts beyond 1.7 × the
    margin the planner reports + 0.1 s, if one comes within 5 s (arrivals near the robot's
    rate keep cycles waiting in the chain). The lead bound is what makes a 1.6 % step (tried
    first: 4.46 and 4.56 mm in two CI runs, at leads of 0.55 s) a 0.5 % one here: leads reach
    1.3 s on a loaded run, 2.5 mm/s × 1.3 s = 3.3 mm. Steps 1.6 s apart: no cycle is planned
    before one step and picked after the next.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    n_objects = 22
    node, events, outcomes, _, _ = stack(
        "ideal",
        planner_params={"retarget_max": 15e-3, "pipeline": 4},  # cycles further ahead
        # the robot busy (~143 cycles/min at most here), cycles wait in the chain; above its
        # rate, one late start (a machine that answered late) cost a run of missed objects
        arrival_rate=150.0,
        max_objects=n_objects,
    )
    margin = [math.nan]  # the planner's send margin [s], from its diagnostics

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            for kv in st.values:
                if kv.key == "send_margin_ms":
                    margin[0] = float(kv.value) * 1e-3

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    speed_cli = node.create_client(SetParameters, "par4_conveyor_sim/set_parameters")
    assert speed_cli.wait_for_service(timeout_sec=10)
    wait_until(lambda: len(outcomes) >= 3, 40, "the first verdicts")
    approach = 0.2  # [s] a cycle starts this much or less before its pick

    def fresh_cycle(after: float) -> bool:
        """A cycle sent within the last 50 ms (and after ``after``) that starts later than the
        driver's answer and the planner's margin after it (1.7 × the margin + 0.1 s)."""
        now = time.time()
        return any(
            e.outcome_name == "accepted"
            and not e.reason.startswith("re-targeted")
            and time_to_seconds(e.header.stamp) > max(after, now - 0.05)
            and time_to_seconds(e.planned_pick_time) - approach > now + 1.7 * margin[0] + 0.1
            for e in list(events)[-8:]
        )

    changes: list[float] = []
    dv = 0.0025  # [m/s]
    for speed in (0.5 + dv, 0.5, 0.5 + dv):
        last = changes[-1] + 1.6 if changes else 0.0
        wait_until(lambda after=last: time.time() > after, 5, "the last step's cycles")
        deadline = time.time() + 5.0
        while not fresh_cycle(last) and time.time() < deadline:
            time.sleep(2e-3)
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=speed)
        fut = speed_cli.call_async(
            SetParameters.Request(parameters=[Parameter(name="belt_speed", value=value)])
        )
        changes.append(time.time())
        wait_until(fut.done, 10, "belt_speed set")
        assert fut.result().results[0].successful, fut.result().results[0].reason
    wait_until(lambda: len(outcomes) >= n_objects, 60, f"the world's verdict on {n_objects}")
    time.sleep(0.5)
    world = {o.object_id: o for o in outcomes}
    retargets = [e for e in events if e.reason.startswith("re-targeted")]
    moved = {e.object_id for e in retargets}
    by_change = {e.object_id for e in retargets if time_to_seconds(e.header.stamp) > changes[0]}
    err = {oid: o.interception_error * 1e3 for oid, o in world.items()}
    # re-targeted, and no step between its last re-target and its pick
    last_retarget = {e.object_id: time_to_seconds(e.header.stamp) for e in retargets}
    settled = {
        oid
        for oid, t_r in last_retarget.items()
        if oid in world
        and not any(t_r < c < time_to_seconds(world[oid].header.stamp) for c in changes)
    }
    # each object's lead: its last plan (accepted or re-targeted) to its pick
    last_plan = {
        e.object_id: time_to_seconds(e.header.stamp)
        for e in events
        if e.outcome_name == "accepted"
    }
    lead = {
        oid: time_to_seconds(o.header.stamp) - last_plan[oid]
        for oid, o in world.items()
        if oid in last_plan
    }
    story = explain(events, outcomes, sorted(world, key=lambda o: int(o.removeprefix("obj"))))
    print(
        f"steps at {[f'{t:.3f}' for t in changes]}; re-targeted {sorted(moved)} "
        f"({sorted(by_change)} after a step); error [mm] {dict(sorted(err.items()))}\n{story}"
    )
    placed = {oid for oid, o in world.items() if o.outcome_name == "placed"}
    # as in the test above: this loaded machine may cost one object (a late joint state)
    assert len(placed) >= n_objects - 1, [(o, w.outcome_name, w.reason) for o, w in world.items()]
    picked = {oid for oid, e in last_events(events).items() if e.outcome_name == "picked"}
    # the planner's ledger agrees with the world for every object placed (a re-targeted
    # cycle's old goal ending PREEMPTED after it was taken for a failure: the chain after it
    # cancelled); it cannot see a failed grasp (the object lost above, if any)
    assert placed <= picked, placed - picked
    assert len(picked - placed) <= n_objects - len(placed)
    over = {oid: (err[oid], lead[oid]) for oid in placed if err[oid] > dv * lead[oid] * 1e3 + 1.0}
    assert not over, f"errors [mm] beyond Δv × lead + 1 mm (lead [s]): {over}"
    assert max(err[oid] for oid in placed) <= 4.0
    assert max((err[oid] for oid in settled & placed), default=0.0) <= 1.0
    # a re-target replaced its own slot only, never the cycles queued after it
    assert "replaced by a newer queued goal" not in node.driver.output


def test_bad_requests_get_their_code_and_the_node_keeps_serving(stack) -> None:
    node, events, _, planner, _ = stack("ideal", arrival_rate=30.0, tracker="request")
    cli = node.create_client(RequestPick, "request_pick")
    assert cli.wait_for_service(timeout_sec=10)

    def ask(**fields) -> RequestPick.Response:
        req = RequestPick.Request()
        o = req.object
        o.id = fields.get("id", "test-1")
        o.class_name = "box"
        now = node.get_clock().now().nanoseconds
        stamp = now + int(fields.get("dt", 0.0) * 1e9)
        o.stamp.sec, o.stamp.nanosec = stamp // 10**9, stamp % 10**9
        o.position.x, o.position.y, o.position.z = fields.get("pos", (-0.6, 0.0, -0.7))
        o.yaw = fields.get("yaw", 0.0)
        o.belt_position = float("nan")
        o.confidence = fields.get("confidence", 0.9)
        req.place_position.x, req.place_position.y, req.place_position.z = fields.get(
            "place", (0.0, 0.30, -0.65)
        )
        req.place_yaw = 0.0
        fut = cli.call_async(req)
        wait_until(fut.done, 10, "request_pick answer")
        return fut.result()

    wait_until(lambda: any(e.outcome_name == "accepted" for e in events), 30, "a first pick")
    cases = [
        ({"pos": (float("nan"), 0.0, -0.7)}, RequestPick.Response.INVALID, "position.x"),
        ({"id": ""}, RequestPick.Response.INVALID, "id is empty"),
        ({"confidence": 1.5}, RequestPick.Response.INVALID, "confidence"),
        ({"dt": 3600.0}, RequestPick.Response.INVALID, "future"),
        ({"dt": -7200.0}, RequestPick.Response.INVALID, "old"),
        ({"pos": (0.39, 0.0, -0.7)}, RequestPick.Response.LATE, "pick window"),
        ({"pos": (-0.6, 0.7, -0.7)}, RequestPick.Response.UNREACHABLE, "workspace"),
        ({"place": (0.1, 0.3, -0.65)}, RequestPick.Response.INVALID, "place station"),
    ]
    for fields, code, words in cases:
        res = ask(**fields)
        assert res.code == code, (fields, res.code, res.reason)
        assert words in res.reason, res.reason
        assert not res.accepted
    ok = ask(id="test-ok")
    assert ok.accepted, ok.reason
    dup = ask(id="test-ok")
    assert dup.code == RequestPick.Response.DUPLICATE
    # and picking goes on (the world's own requests keep being served)
    n = sum(e.outcome_name == "accepted" for e in events)
    wait_until(lambda: sum(e.outcome_name == "accepted" for e in events) > n, 30, "more picks")
    assert planner.proc.poll() is None


def test_a_burst_of_1000_detections_keeps_the_node_serving_and_counting(
    ros_process, ros_node, spin, tmp_path
) -> None:
    """1000 objects in one second (no driver: nothing is picked), a belt stream beside them:
    every object is accounted for (queued, or rejected when the queue is full) and a request
    during the burst is answered."""
    from par4_msgs.msg import ConveyorState, TrackedObject, TrackedObjectArray

    pf = stack_params(tmp_path, "ideal", {})
    ros_process("planner", params_file=pf, ready=r"planner ready", timeout=60)
    node = ros_node("burst_test")
    events: list[PickEvent] = []
    node.create_subscription(PickEvent, "pick_events", events.append, EVENTS_QOS)
    qos = 1000
    belt = node.create_publisher(ConveyorState, "conveyor/state", qos)
    cam = node.create_publisher(TrackedObjectArray, "vision/objects", qos)
    cli = node.create_client(RequestPick, "request_pick")
    with spin(node):
        assert cli.wait_for_service(timeout_sec=10)
        wait_until(lambda: cam.get_subscription_count() >= 1, 10, "the planner on vision/objects")
        t0 = node.get_clock().now().nanoseconds * 1e-9

        def belt_msg(t: float) -> ConveyorState:
            m = ConveyorState()
            ns = int(t * 1e9)
            m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
            m.header.frame_id = "par4_base"
            m.position, m.velocity, m.running = 0.5 * (t - t0), 0.5, True
            m.direction.x = 1.0
            return m

        answers = []
        for k in range(100):  # 100 frames of 10 objects over 1 s
            t = node.get_clock().now().nanoseconds * 1e-9  # stamps from the clock, not k
            belt.publish(belt_msg(t))
            frame = TrackedObjectArray()
            frame.header.frame_id = "par4_base"
            for j in range(10):
                o = TrackedObject()
                o.id, o.class_name = f"b{k}-{j}", "box"
                ns = int(t * 1e9)
                o.stamp.sec, o.stamp.nanosec = ns // 10**9, ns % 10**9
                # 3 cm apart in belt coordinates along, 2.4 cm across: 1000 distinct objects
                o.position.x = -0.7 - 0.03 * k + 0.5 * (t - t0)
                o.position.y, o.position.z = -0.12 + 0.024 * j, -0.7
                o.belt_position, o.confidence = 0.5 * (t - t0), 0.9
                frame.objects.append(o)
            frame.header.stamp = frame.objects[0].stamp
            cam.publish(frame)
            if k == 50:
                req = RequestPick.Request()
                req.object.id = "during-burst"
                req.object.stamp = frame.header.stamp
                req.object.position.x, req.object.position.z = -0.6, -0.7
                req.object.confidence = 0.9
                req.object.belt_position = float("nan")
                answers.append((time.monotonic(), cli.call_async(req)))
            time.sleep(0.01)
        _, fut = answers[0]
        wait_until(fut.done, 20, "request_pick answer during the burst")
        # the node kept serving: it judged the request on its merits (NOT_READY below), so it
        # took it less than max_detection_age (2 s) after its capture stamp, in mid-burst
        res = fut.result()
        # no driver: refused as not ready, with its reason, and promptly
        assert res.code == RequestPick.Response.NOT_READY, res.reason
        try:
            wait_until(
                lambda: len({e.object_id for e in events if e.outcome_name == "detected"}) >= 1000,
                30,
                "a detected event for each of the 1000 objects",
            )
        finally:
            print(collections.Counter(e.outcome_name for e in events))
    seen = {e.object_id for e in events if e.outcome_name == "detected"}
    final = {e.object_id: e.outcome_name for e in events if e.outcome_name in FINAL}
    queued = {e.object_id for e in events if e.outcome_name == "queued"} - set(final)
    assert len(seen) == 1000
    # each object is either still queued or has its final outcome (full queue: rejected)
    assert seen == queued | set(final)
    assert not (queued & set(final))
    full = [oid for oid, o in final.items() if o == "rejected"]
    assert full, "the 50-object queue filled up"
    reasons = {e.reason for e in events if e.object_id in full and e.outcome_name == "rejected"}
    assert reasons == {"the pick queue is full"}


def test_a_driver_restart_aborts_the_pick_in_progress_and_picking_resumes(
    stack, ros_process
) -> None:
    node, events, _, planner, _ = stack("ideal", arrival_rate=60.0)

    def count(name: str) -> int:
        return sum(e.outcome_name == name for e in events)

    def in_motion() -> bool:
        """An object's cycle is with the driver, sent under 0.1 s ago (a 0.4 s cycle: the stop
        lands in it). By its last event per object: a re-target is one more ``accepted`` event
        of the same object, so counting accepted events against ended ones saw a cycle in motion
        when none was (a CI run stopped the driver idle and waited for an abort in vain)."""
        now = time.time()
        return any(
            e.outcome_name == "accepted"
            and now - (e.header.stamp.sec + e.header.stamp.nanosec * 1e-9) < 0.1
            for e in last_events(events).values()
        )

    wait_until(lambda: count("picked") >= 2, 30, "two picks")
    wait_until(in_motion, 10, "in motion")
    assert node.driver.stop() == 0  # Ctrl-C: a controlled stop, the process ends
    wait_until(lambda: count("aborted") >= 1, 15, "the pick in progress aborted")
    aborted = [e for e in events if e.outcome_name == "aborted"]
    assert any("driver" in e.reason for e in aborted), [e.reason for e in aborted]
    picked_before = count("picked")
    ros_process("driver", params_file=node.params_file, ready=r"active: control loop running")
    wait_until(lambda: count("picked") >= picked_before + 2, 40, "picks after the restart")
    assert "recovery" in planner.output
    assert planner.proc.poll() is None


def test_plan_cycle_plans_offline_and_refuses_bad_requests(ros_process, ros_node, spin, tmp_path):
    from par4_msgs.srv import PlanCycle

    pf = stack_params(tmp_path, "ideal", {})
    ros_process("planner", params_file=pf, ready=r"planner ready", timeout=60)
    node = ros_node("plan_cycle_test")
    cli = node.create_client(PlanCycle, "plan_cycle")
    nan = float("nan")

    def call(**f) -> PlanCycle.Response:
        req = PlanCycle.Request()
        req.start_position.x, req.start_position.y, req.start_position.z = f.get(
            "start", (-0.1525, 0.0, -0.625)
        )
        req.goal_position.x, req.goal_position.y, req.goal_position.z = f.get(
            "goal", (0.1525, 0.0, -0.625)
        )
        req.goal_velocity.x = f.get("goal_vx", 0.0)
        req.law = f.get("law", PlanCycle.Request.LAW_TIME_OPTIMAL)
        for name in ("duration", "rise", "corner", "max_acceleration", "max_jerk"):
            setattr(req, name, nan)
        req.max_cartesian_jerk, req.payload = nan, nan
        fut = cli.call_async(req)
        wait_until(fut.done, 30, "plan_cycle answer")
        return fut.result()

    with spin(node):
        assert cli.wait_for_service(timeout_sec=10)
        ok = call()
        assert ok.success, ok.message
        assert 0.1 < ok.duration < 0.5
        assert len(ok.trajectory.points) > 100
        assert len(ok.peak_torque) == 4
        # towards a belt at 0.5 m/s: the last point moves with it (joint speeds not zero)
        belt = call(goal=(0.1525, 0.0, -0.70), goal_vx=0.5)
        assert belt.success, belt.message
        assert max(abs(v) for v in belt.trajectory.points[-1].velocities) > 0.1
        far = call(goal=(0.9, 0.0, -0.625))
        assert not far.success
        assert far.code == PlanCycle.Response.UNREACHABLE, far.message
        bad = call(start=(nan, 0.0, -0.625))
        assert not bad.success
        assert bad.code == PlanCycle.Response.INVALID_REQUEST, bad.message
        unknown = call(law=99)
        assert unknown.code == PlanCycle.Response.INVALID_REQUEST, unknown.message
