"""The simulator's world model and the planner's input bookkeeping: plain Python, no ROS."""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest
from small_plans import START, VEHICLE, small_plan

import collocation_planner.runtime.world as world_module
from collocation_planner.problem.scenario import Circle, Pose, Scenario, ScenarioError
from collocation_planner.runtime.inputs import (
    PlannerInputs,
    Throttle,
    obstacle_store,
    warm_start_allowed,
    world_scenario,
)
from collocation_planner.runtime.report_worker import ReportWorker
from collocation_planner.runtime.simulator import DROPPED_BY_RESET, Simulator
from collocation_planner.runtime.world import Disturbance, SteeringCommand, World
from collocation_planner.simulation.replay import integrate_intervals, integrate_steering
from collocation_planner.transcriptions.trajectory import VehiclePlan

STAMP_NS = 1000_900_000_000


def _command(plan: VehiclePlan) -> SteeringCommand:
    return SteeringCommand(STAMP_NS, plan.t, plan.steering)


def _two(**changes: object) -> Scenario:
    return Scenario(vehicle_names=("a", "b"), starts=(Pose(0.0, 0.0, 0.0), Pose(0.0, -4.0, 0.0)),
                    goal=Circle(0.0, 0.0, 1.0), vehicle=VEHICLE, min_separation=1.0,
                    **changes)


def test_replay_in_slices_matches_one_integration() -> None:
    plan = small_plan()
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,),
                        goal=Circle(0.0, 0.0, 1.0), vehicle=VEHICLE)
    world = World(scenario)
    world.start("rover1", _command(plan), wall=0.0)
    ended = []
    for _ in range(7):  # uneven slices that cut intervals anywhere
        ended += world.advance(1.9)
    assert ended == ["rover1"]
    t, x, y, _ = world.tracks["rover1"].finished.arrays()
    ex, ey, _ = integrate_steering(scenario.starts[0], plan.t, plan.steering, VEHICLE, t)
    assert np.hypot(x - ex, y - ey).max() < 1e-7
    final = world.pose("rover1")
    assert math.hypot(final.x - plan.x[-1], final.y - plan.y[-1]) < 1e-6


def test_streams_of_one_plan_start_together_however_late_the_second_arrives() -> None:
    scenario = _two()
    world = World(scenario)
    world.start("a", _command(small_plan("a", scenario.starts[0])), wall=0.0)
    world.advance(100.0)  # "a" is done before "b"'s stream arrives
    world.start("b", _command(small_plan("b", scenario.starts[1])), wall=0.3)
    assert world.tracks["b"].replay.t0 == world.tracks["a"].finished.t0
    world.advance(0.1)
    report = world.report()
    assert report["replaying"] == [] and set(report["vehicles"]) == {"a", "b"}
    # Same steering, 4 m apart from the start: the separation is exactly 4 m throughout.
    assert report["vehicles"]["a"]["min_separation"] == pytest.approx(4.0, abs=1e-6)
    assert report["vehicles"]["b"]["min_separation"] == pytest.approx(4.0, abs=1e-6)


def test_the_report_measures_clearance_and_deviation_against_the_matching_plan() -> None:
    plan = small_plan()
    obstacle = Circle(3.0, 6.0, 0.5)
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,), goal=Circle(0.0, 0.0, 1.0),
                        vehicle=VEHICLE, obstacles=(obstacle,))
    world = World(scenario)
    # A densely sampled planned path 0.25 m east of what the steering drives.
    t = np.linspace(0.0, plan.final_time, 4001)
    x, y, _ = integrate_steering(START, plan.t, plan.steering, VEHICLE, t)
    world.add_plan("rover1", STAMP_NS, t, x + 0.25, y)
    world.start("rover1", _command(plan), wall=0.0)
    world.advance(100.0)
    entry = world.report()["vehicles"]["rover1"]
    assert entry["plan_matched"] and entry["max_plan_deviation"] == pytest.approx(0.25, abs=1e-5)
    t, x, y, _ = world.tracks["rover1"].finished.arrays()
    expected = float((np.hypot(x - obstacle.x, y - obstacle.y) - obstacle.radius).min())
    assert entry["min_obstacle_clearance"] == pytest.approx(expected)
    assert entry["min_separation"] is None  # alone: no separation, reported as null


def test_a_plan_that_comes_after_its_replay_ended_is_compared_with_it_then() -> None:
    plan = small_plan()
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,), goal=Circle(0.0, 0.0, 1.0),
                        vehicle=VEHICLE)
    world = World(scenario)
    t = np.linspace(0.0, plan.final_time, 4001)
    x, y, _ = integrate_steering(START, plan.t, plan.steering, VEHICLE, t)
    # Before any replay and for another stamp: nothing to report again.
    assert not world.add_plan("rover1", STAMP_NS - 1, t, x, y)
    world.start("rover1", _command(plan), wall=0.0)
    world.advance(100.0)
    entry = world.report()["vehicles"]["rover1"]
    assert not entry["plan_matched"] and entry["max_plan_deviation"] is None
    assert world.add_plan("rover1", STAMP_NS, t, x + 0.25, y)
    entry = world.report()["vehicles"]["rover1"]
    assert entry["plan_matched"] and entry["max_plan_deviation"] == pytest.approx(0.25, abs=1e-5)
    # The same plan again (a latched copy) changes nothing.
    assert not world.add_plan("rover1", STAMP_NS, t, x + 0.25, y)


def test_a_replay_that_cannot_be_integrated_is_dropped_and_the_others_go_on(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def failing_for_a(starts: list[Pose], *args: object, **kwargs: object) -> object:
        if starts[0].y == 0.0:
            raise FloatingPointError("integration blew up")
        return integrate_intervals(starts, *args, **kwargs)

    monkeypatch.setattr(world_module, "integrate_intervals", failing_for_a)
    scenario = _two()
    world = World(scenario)
    with pytest.raises(FloatingPointError):
        world.start("a", _command(small_plan("a", scenario.starts[0])), wall=0.0)
    world.start("b", _command(small_plan("b", scenario.starts[1])), wall=0.0)
    assert world.advance(100.0) == ["b"]
    assert world.tracks["a"].replay is None and world.pose("a") == Pose(0.0, 0.0, 0.0)


# -- the planner's inputs ---------------------------------------------------------------------


def test_an_obstacle_at_fault_is_named_by_its_marker_and_kept_as_an_index() -> None:
    base = _two()
    store = {("test", 7): Circle(5.0, 5.0, 1.0), ("obstacles", 0): Circle(0.0, -4.0, 1.0)}
    with pytest.raises(ScenarioError) as caught:
        world_scenario(base, {}, store, None)
    assert caught.value.field == "start (b)" and caught.value.obstacle == 0
    assert "(marker obstacles/0)" in caught.value.reason


def test_inputs_report_what_was_heard_once_per_answer() -> None:
    inputs = PlannerInputs(("a", "b"), ())
    inputs.record_pose("a", Pose(1.0, 0.0, 0.0), arrival=10.0, latency=0.02)
    inputs.record_pose("a", Pose(1.5, 0.0, 0.0), arrival=10.5, latency=0.01)
    inputs.reject("/a/pose", ["bad 1", "bad 2", "bad 3", "bad 4"])
    scenario, sources = inputs.world(_two(), overrides={"b": Pose(0.0, -5.0, 0.0)})
    assert scenario.starts == (Pose(1.5, 0.0, 0.0), Pose(0.0, -5.0, 0.0))
    assert sources == {"a": "pose", "b": "request"}
    assert inputs.stale(timeout=1.0, now=12.0) == {"a": 1.5}
    assert inputs.stale(timeout=0.0, now=1e9) == {}
    report = inputs.report(now=11.0)
    assert report["poses_received"] == {"a": 2, "b": 0} and report["missing_poses"] == ["b"]
    assert report["pose_age_s"]["a"] == pytest.approx(0.5)
    assert report["pose_latency_s"] == {"a": 0.02, "b": None}
    assert report["rejected_inputs"]["/a/pose"] == {"count": 4,
                                                    "errors": ["bad 2", "bad 3", "bad 4"]}
    again = inputs.report(now=11.0)
    assert again["rejected_inputs"] == {} and again["pose_latency_s"]["a"] is None


def test_warm_starts_only_in_a_world_that_moved_little() -> None:
    base = _two(obstacles=(Circle(10.0, 10.0, 1.0),))
    same_shape = lambda a, b: a.vehicle_count == b.vehicle_count  # noqa: E731
    nudged = base.with_starts([Pose(0.3, 0.0, 0.2), Pose(0.0, -4.0, 0.0)])
    assert warm_start_allowed(base, nudged, same_shape)
    assert not warm_start_allowed(base, base.with_starts([Pose(0.6, 0.0, 0.0),
                                                          Pose(0.0, -4.0, 0.0)]), same_shape)
    assert not warm_start_allowed(base, base.with_starts([Pose(0.0, 0.0, 0.5),
                                                          Pose(0.0, -4.0, 0.0)]), same_shape)
    assert not warm_start_allowed(base, base.replace(min_separation=1.5), same_shape)
    moved_obstacle = base.replace(obstacles=(Circle(10.0, 10.6, 1.0),))
    assert not warm_start_allowed(base, moved_obstacle, same_shape)


def test_throttle_names_each_kind_once_per_period() -> None:
    throttle = Throttle(5.0)
    assert [throttle.due("nan", t) for t in (0.0, 1.0, 5.0, 5.5)] == [True, False, True, False]
    assert throttle.due("zero quaternion", 1.0)
    assert obstacle_store([Circle(0.0, 0.0, 1.0)]) == {("obstacles", 0): Circle(0.0, 0.0, 1.0)}


# -- disturbances and the mission report ------------------------------------------------------


def _driven(disturbance: Disturbance) -> tuple[np.ndarray, np.ndarray]:
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,), goal=Circle(0.0, 0.0, 1.0),
                        vehicle=VEHICLE)
    world = World(scenario, disturbance)
    world.start("rover1", _command(small_plan()), wall=0.0)
    world.advance(100.0)
    _, x, y, _ = world.tracks["rover1"].finished.arrays()
    return x, y


def test_disturbances_change_the_driven_path_and_a_seed_repeats_it() -> None:
    clean = _driven(Disturbance())
    noisy = Disturbance(seed=3, steering_bias=0.05, steering_noise=0.05, speed_scale_error=-0.1)
    first, again = _driven(noisy), _driven(noisy)
    other = _driven(Disturbance(seed=4, steering_bias=0.05, steering_noise=0.05,
                                speed_scale_error=-0.1))
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert np.hypot(first[0][-1] - clean[0][-1], first[1][-1] - clean[1][-1]) > 0.1
    assert not np.array_equal(first[0], other[0])
    # 10 % slower: the same 12 s of steering covers about 10 % less ground.
    slow = _driven(Disturbance(speed_scale_error=-0.1))
    length = lambda xy: float(np.hypot(np.diff(xy[0]), np.diff(xy[1])).sum())  # noqa: E731
    assert length(slow) == pytest.approx(0.9 * length(clean), rel=1e-3)


def test_measured_poses_are_noisy_only_when_asked() -> None:
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,), goal=Circle(0.0, 0.0, 1.0),
                        vehicle=VEHICLE)
    assert World(scenario).measured_pose("rover1") == START
    noisy = World(scenario, Disturbance(position_noise=0.05))
    errors = [math.hypot(p.x - START.x, p.y - START.y)
              for p in (noisy.measured_pose("rover1") for _ in range(200))]
    assert 0.02 < float(np.mean(errors)) < 0.1


def test_the_report_counts_replans_and_times_the_arrival_over_the_mission() -> None:
    plan = small_plan()
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,),
                        goal=Circle(float(plan.x[-1]), float(plan.y[-1]), 0.5), vehicle=VEHICLE)
    world = World(scenario)
    world.start("rover1", _command(plan), wall=0.0)
    world.advance(4.0)
    world.start("rover1", SteeringCommand(STAMP_NS + 1, plan.t[:4], plan.steering[3:]), wall=1.0)
    world.advance(100.0)
    entry = world.report()["vehicles"]["rover1"]
    assert entry["replans"] == 1
    # It arrives on the second stream; the time counts from the first stream's start.
    mission_t, _, _ = world.tracks["rover1"].mission()
    assert mission_t[0] == 0.0 and mission_t[-1] == pytest.approx(4.0 + plan.t[3])
    assert 4.0 < entry["arrival_time"] <= 4.0 + plan.t[3]
    world.reset()
    world.start("rover1", _command(plan), wall=2.0)
    world.advance(100.0)
    report = world.report()
    assert report["vehicles"]["rover1"]["replans"] == 0
    arrival = report["vehicles"]["rover1"]["arrival_time"]
    assert arrival is not None and 0.0 < arrival <= plan.final_time + 1e-9
    assert report["arrival_spread"] == 0.0


def test_a_replan_request_plans_its_own_world_and_a_plain_one_the_parameters() -> None:
    from collocation_planner.runtime.receding import MARGIN_SPARE, ReplanRequest

    mover = Circle(5.0, 0.0, 1.0, vx=-1.0)
    base = _two(obstacles=(mover,), obstacle_margin=0.5)
    inputs = PlannerInputs(base.vehicle_names, base.obstacles)
    # rover "a" heard 0.3 m inside the margin of where the mover will be 2 s on.
    inputs.record_pose("a", Pose(1.7, 0.0, 0.0), 0.0, None)
    with pytest.raises(ScenarioError):  # as a plain world, where the mover will be
        base.replace(starts=(Pose(1.7, 0.0, 0.0), base.starts[1]), obstacles=(mover.at(2.0),))
    plain, sources = inputs.request_world(base, max_solve_time=7.0)
    assert plain.obstacles == (mover,) and plain.obstacle_margin == 0.5
    assert plain.solver.max_solve_time == 7.0 and sources["a"] == "pose"
    replan, _ = inputs.request_world(base, replan=ReplanRequest(0.2, obstacle_lead=2.0))
    assert replan.obstacles[0].x == pytest.approx(3.0)
    assert replan.obstacle_margin == pytest.approx(0.3 - MARGIN_SPARE)
    assert replan.min_separation == pytest.approx(base.min_separation + 0.2)


def test_a_preempted_plan_says_so_and_other_stops_say_cancelled() -> None:
    from collocation_planner.runtime.plan_gate import Ticket

    for reason, expected in (("preempted", "preempted"), ("shutdown", "cancelled"),
                             ("cancelled", "cancelled")):
        ticket = Ticket()
        ticket.stop(reason)
        assert ticket.status("cancelled") == expected
        assert ticket.status("Solve_Succeeded") == "Solve_Succeeded"


def test_new_parameters_move_starts_and_replace_only_the_world_parts_that_changed() -> None:
    world = World(_two(obstacles=(Circle(5.0, 5.0, 1.0),)))
    heard = {("topic", 0): Circle(9.0, 9.0, 2.0)}
    world.obstacles = dict(heard)
    world.goal = Circle(3.0, 4.0, 1.0)  # as /goal_pose said
    moved = dataclasses.replace(_two(obstacles=(Circle(6.0, 6.0, 1.0),)),
                                goal=Circle(0.0, 0.0, 2.5),
                                starts=(Pose(1.0, 0.0, 0.0), Pose(0.0, -4.0, 0.0)))

    assert not world.apply_scenario(moved, {"starts.x", "goal.radius"})
    assert world.tracks["a"].start == Pose(1.0, 0.0, 0.0)
    assert world.obstacles == heard  # the obstacles heard stay
    assert world.goal == Circle(3.0, 4.0, 2.5)  # the radius alone: the centre heard stays
    assert world.apply_scenario(moved, {"obstacles.x", "goal.x"})
    assert world.obstacles == obstacle_store(moved.obstacles)
    assert world.goal == moved.goal


def test_the_report_worker_batches_what_came_while_it_was_busy_and_outlives_a_failure(
) -> None:
    started, busy, batches, errors = threading.Event(), threading.Event(), [], []

    def handle(batch: list[int]) -> None:
        batches.append(batch)
        if batch == [0]:
            started.set()
            busy.wait(5.0)
        if 3 in batch:
            raise ValueError("a report that fails")

    worker: ReportWorker[int] = ReportWorker(handle, errors.append)
    worker.start()
    worker.put(0)
    assert started.wait(5.0)
    for job in (1, 2, 3):  # while the first batch is busy
        worker.put(job)
    busy.set()
    worker.put(4)
    worker.close()  # handles what is still due first
    assert batches[0] == [0] and batches[1][:3] == [1, 2, 3]
    assert [job for batch in batches for job in batch] == [0, 1, 2, 3, 4]
    assert len(errors) == 1 and "ValueError: a report that fails" in errors[0]


class _Clock:
    """A monotonic clock [s] the test moves by hand."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _simulator(scenario: Scenario) -> tuple[Simulator, _Clock, list, list]:
    """A simulator of ``scenario``, its clock, the (report, due) it published and the
    report failures."""
    clock, published, failures = _Clock(), [], []
    simulator = Simulator(World(scenario), lambda world, due: published.append(
        (world.report(), due)), failures.append, clock)
    return simulator, clock, published, failures


def test_the_simulator_replays_a_stream_reports_its_end_and_again_for_a_late_plan() -> None:
    plan = small_plan()
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,), goal=Circle(0.0, 0.0, 1.0),
                        vehicle=VEHICLE)
    simulator, clock, published, failures = _simulator(scenario)
    driven = simulator.drive("rover1", _command(plan))
    assert driven.replay is not None and not driven.replacing and not driven.dropped
    assert simulator.replaying() == ["rover1"]
    clock.now = plan.final_time / 10.0  # at 20 x real time the replay is done
    assert simulator.locked(simulator.tick)(20.0) is None  # as the pose timer calls it
    t = np.linspace(0.0, plan.final_time, 401)
    x, y, _ = integrate_steering(START, plan.t, plan.steering, VEHICLE, t)
    assert simulator.add_plan("rover1", STAMP_NS, t, x, y)  # its replay already ended
    simulator.close()  # publishes what is still due
    assert [due for _, due in published] in ([[(["rover1"], True)], [(["rover1"], False)]],
                                             [[(["rover1"], True), (["rover1"], False)]])
    assert published[-1][0]["vehicles"]["rover1"]["plan_matched"]
    assert not failures


def test_the_simulator_refuses_stale_history_and_drops_a_stream_a_reset_overtook() -> None:
    scenario = _two()
    simulator = _simulator(scenario)[0]
    assert simulator.latched_is_fresh("/a/steering", 1.0)
    assert not simulator.latched_is_fresh("/a/steering", 60.0)
    assert not simulator.latched_is_fresh("/a/steering", -1.0)  # stamped in the future
    assert [topic for _, topic, _ in simulator.refused] == ["/a/steering", "/a/steering"]
    assert "60.0 s old" in simulator.refused[0][2]

    plan = small_plan("a", scenario.starts[0])
    real_prepare = simulator.world.prepare

    def prepare_then_reset(*args):  # a reset lands while the stream is being integrated
        start = real_prepare(*args)
        simulator.world.reset()
        return start

    simulator.world.prepare = prepare_then_reset
    driven = simulator.drive("a", _command(plan))
    assert driven.replay is None and driven.dropped == DROPPED_BY_RESET
    assert simulator.replaying() == []
    simulator.close()
