"""The runtime: events and the run log, pause / stop / e-stop, the Executor on the simulated HSR."""

import dataclasses
import json
import threading
import time

import numpy as np
import pytest

from llmhrc.core import Failure, MotionCall, Plan, SubTask
from llmhrc.perception.detectors import make_detector
from llmhrc.perception.pipeline import to_scene
from llmhrc.perception.tracking import carry_labels
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.robot.sim.truth import true_scene
from llmhrc.runtime.control import RunControl, StoppedError
from llmhrc.runtime.events import EventBus, EventKind, RunLog, read_run_log
from llmhrc.runtime.executor import Executor, reach_target
from llmhrc.runtime.perceive import ScanPerceiver, TruthPerceiver
from llmhrc.skills.templates import paper_plan

# --- events -----------------------------------------------------------------------------------


def test_bus_fans_out_keeps_history_and_drops_a_broken_subscriber(tmp_path):
    bus = EventBus()
    bus.run = "r1"
    seen = []
    bus.subscribe(seen.append)

    def broken(_ev):
        raise ConnectionError("websocket closed")

    bus.subscribe(broken)
    log = RunLog(tmp_path, "r1")
    bus.subscribe(log)
    bus.emit(EventKind.RUN_STARTED, command="warm up the apple")
    bus.emit(EventKind.STEP_FAILED, subtask=0, call=1, text="gripper_control(close)", failure="grasp missed")
    log.close()
    assert [e.kind for e in seen] == [EventKind.RUN_STARTED, EventKind.STEP_FAILED]
    assert len(bus.history()) == 2 and bus.history()[0].run == "r1"
    rows = read_run_log(tmp_path / "r1.jsonl")
    assert [r["kind"] for r in rows] == ["run_started", "step_failed"]
    assert rows[0]["command"] == "warm up the apple" and rows[1]["time"] >= rows[0]["time"]
    assert "grasp missed" in seen[1].text()


def test_a_run_log_cut_off_mid_line_still_reads(tmp_path):
    p = tmp_path / "r.jsonl"
    p.write_text(json.dumps({"kind": "run_started"}) + "\n" + '{"kind": "step_sta')
    assert [r["kind"] for r in read_run_log(p)] == ["run_started"]


# --- control ----------------------------------------------------------------------------------


def _reach(robot):
    scene = true_scene(robot.world)
    return robot.move_to_position("apple", scene)


@pytest.fixture
def robot():
    with SimHSR(kitchen.generate(1, required=("apple",))) as r:
        yield r


def _reaching(robot):
    """A reach running in another thread, 0.3 s of robot time under way: (control, thread, result)."""
    control = RunControl()
    control.attach(robot)
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("res", _reach(robot)))
    t0 = robot.time
    t.start()
    while robot.time < t0 + 0.3:
        time.sleep(0.001)
    return control, t, result


def test_pause_holds_the_robot_mid_motion_and_resume_finishes_it(robot):
    control, t, result = _reaching(robot)
    control.pause()
    assert control.wait_held(30.0)  # the control step under way finishes, then the loop waits
    frozen_time, frozen_q = robot.time, robot.q()
    time.sleep(0.3)
    assert robot.time == frozen_time and np.array_equal(robot.q(), frozen_q)  # nothing advanced while paused
    assert control.paused
    control.resume()
    t.join(60)
    assert result["res"].ok, result["res"]


def test_stop_reaches_the_robot_within_100_ms_and_the_motion_reports_it(robot):
    control, t, result = _reaching(robot)
    control.stop()
    t.join(30)
    assert result["res"].failure is Failure.STOPPED
    assert control.stop_latency_ms() is not None and control.stop_latency_ms() < 100.0
    with pytest.raises(StoppedError):
        control.checkpoint()
    # the robot holds: the joints barely move after the stop
    q = robot.q()
    robot.settle(0.5)
    assert np.abs(robot.q() - q).max() < 0.02


def test_emergency_stop_latches_until_reset(robot):
    control = RunControl()
    control.attach(robot)
    control.emergency_stop()
    res = _reach(robot)
    assert res.failure is Failure.STOPPED
    assert robot.gripper_control("close").failure is Failure.STOPPED
    control.reset()
    assert _reach(robot).ok


# --- perception across a command ------------------------------------------------------------


def test_labels_carry_over_a_moved_object_and_an_unseen_one():
    from llmhrc.perception.pipeline import Percept

    def p(cls, x, y):
        pos = np.array([x, y, 0.8])
        return Percept(cls, 0.9, (0, 0, 1, 1), pos, pos, (0.07, 0.07, 0.07))

    known = {"cup1": p("cup", 1.0, 0.5), "cup2": p("cup", 1.0, 0.0), "apple": p("apple", 1.0, -0.5)}
    fresh = {"cup1": p("cup", 1.0, 0.01), "cup2": p("cup", 1.1, 0.9)}  # cup2 stayed; cup1 moved; apple unseen
    out = carry_labels(known, fresh)
    assert out["cup2"].position[1] == pytest.approx(0.01)
    assert out["cup1"].position[1] == pytest.approx(0.9)
    assert out["apple"].position[1] == pytest.approx(-0.5)  # kept where it was last seen


# --- the executor -----------------------------------------------------------------------------


def test_reach_target_names_the_object_a_call_reaches_for():
    assert reach_target(MotionCall("move_to_position", ("bowl_above",))) == "bowl"
    assert reach_target(MotionCall("move_to_position", ("init",))) is None
    assert reach_target(MotionCall("close_move", ("microwave",))) == "microwave"
    assert reach_target(MotionCall("gripper_control", ("open",))) is None


def _blocked_scene(seed=4):
    """A scene with a cup standing right in front of the apple (between the robot and it)."""
    spec = kitchen.generate(seed, required=("apple", "plate"), distractor_p=0.0)
    apple = spec.objects["apple"]
    cup = kitchen.Placement("cup", apple.x - 0.14, apple.y, 0.0)
    objects = {**spec.objects, "cup": cup}
    return dataclasses.replace(spec, objects=objects)


def test_an_obstacle_in_front_of_the_target_is_moved_away_first():
    bus = EventBus()
    events = []
    bus.subscribe(events.append)
    with SimHSR(_blocked_scene()) as robot:
        plan = Plan(
            (
                SubTask(
                    "put the apple on the plate",
                    tuple(
                        MotionCall(n, a)
                        for n, a in [
                            ("move_to_position", ("init",)),
                            ("move_to_position", ("apple",)),
                            ("gripper_control", ("close_low",)),
                            ("move_to_position", ("init",)),
                            ("move_to_position", ("plate_above",)),
                            ("gripper_control", ("open",)),
                        ]
                    ),
                ),
            )
        )
        out = Executor(robot, TruthPerceiver(), bus=bus).run(plan)
        assert out.done, out.detail
        obstacle = [e for e in events if e.kind is EventKind.OBSTACLE]
        assert obstacle and obstacle[0].data["target"] == "apple" and obstacle[0].data["obstacles"] == ["cup"]
        assert out.removals and out.removals[0].startswith("cup")
        robot.settle(0.5)
        scene = true_scene(robot.world)
        apple, plate, cup = scene.get("apple"), scene.get("plate"), scene.get("cup")
        assert np.linalg.norm(apple.p[:2] - plate.p[:2]) < 0.08  # the task itself was done
        assert cup.p[2] > 0.7 and abs(cup.p[1] - apple.p[1]) > 0.15  # the cup stands elsewhere on the table


def test_a_failed_step_leaves_the_robot_still_and_asks_for_help():
    bus = EventBus()
    events = []
    bus.subscribe(events.append)
    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        # the apple into the microwave with its door shut: the motion cannot get there
        plan = Plan(
            (
                SubTask(
                    "put the apple into the microwave",
                    (
                        MotionCall("move_to_position", ("apple",)),
                        MotionCall("gripper_control", ("close_low",)),
                        MotionCall("move_to_position", ("microwave_inside",)),
                        MotionCall("gripper_control", ("open",)),
                    ),
                ),
            )
        )
        out = Executor(robot, TruthPerceiver(), bus=bus).run(plan)
        assert out.status == "needs_help" and out.failed_at == (0, 2)
        kinds = [e.kind for e in events]
        assert EventKind.STEP_FAILED in kinds and kinds[-1] is EventKind.HELP_NEEDED
        assert "teach" in events[-1].data["options"]
        assert not any(e.kind is EventKind.STEP_STARTED and e.data.get("call") == 3 for e in events)
        assert "short" in out.detail  # held, the apple was stopped by the shut door
        robot.settle(0.5)  # the arm eases off the door it was pressed against
        q = robot.q()
        robot.settle(1.0)
        assert np.abs(robot.q() - q).max() < 0.02  # then holds still: the motion does not go on


def test_a_stopped_run_ends_with_the_stop_latency_in_its_event():
    bus = EventBus()
    events = []
    bus.subscribe(events.append)
    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        control = RunControl()
        ex = Executor(robot, TruthPerceiver(), bus=bus, control=control)
        plan = paper_plan("warm_up_apple", true_scene(robot.world))
        bus.subscribe(lambda e: control.stop() if e.kind is EventKind.STEP_STARTED and e.data["call"] == 2 else None)
        out = ex.run(plan)
    assert out.status == "stopped"
    stopped = [e for e in events if e.kind is EventKind.STOPPED]
    assert stopped and stopped[0].data["latency_ms"] is not None and stopped[0].data["latency_ms"] < 100


def test_scan_perceiver_finds_the_apple_with_yolo():
    from llmhrc.perception.detectors import make_detector

    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        perceiver = ScanPerceiver(make_detector("yolo"))
        scene = perceiver.scene(robot)
        truth = true_scene(robot.world)
        assert "apple" in scene and "microwave" in scene
        assert np.linalg.norm(scene.get("apple").p - truth.get("apple").p) < 0.04
        again = perceiver.scene(robot)
        assert set(again.names()) >= {"apple", "microwave"}  # labels stay across scans


def test_a_cut_off_view_does_not_move_an_object_seen_whole_before():
    from llmhrc.perception.pipeline import Percept

    def p(cls, x, y, truncated=False):
        pos = np.array([x, y, 0.77])
        return Percept(cls, 0.9, (0, 0, 1, 1), pos, pos, (0.26, 0.32, 0.1), truncated=truncated)

    known = {"storage_box": p("storage_box", 1.2, -0.5)}
    # with a bottle in it the box is seen only at a frame's border, its centre 11 cm off
    out = carry_labels(known, {"storage_box": p("storage_box", 1.17, -0.6, truncated=True)})
    assert out["storage_box"].position[1] == pytest.approx(-0.5)
    out = carry_labels(known, {"storage_box": p("storage_box", 1.17, -0.6)})  # seen whole: it moved
    assert out["storage_box"].position[1] == pytest.approx(-0.6)


def test_a_container_seen_only_cut_off_far_from_its_place_is_no_second_container():
    """clean_table seed 8: a sub-task's first view showed the storage box's corner at the frame's
    border, placed 31 cm from the box; it became storage_box2, with the cup "inside" it."""
    from llmhrc.perception.pipeline import Percept
    from llmhrc.perception.tracking import LabelTracker

    def p(x, y, truncated=False):
        pos = np.array([x, y, 0.77])
        return Percept("storage_box", 0.8, (0, 0, 1, 1), pos, pos, (0.26, 0.32, 0.1), truncated=truncated)

    base = (0.2, 0.0, 0.0)
    for frames in ([[p(1.10, -0.85, True)], [p(1.12, -1.16)]], [[p(1.12, -1.16)], [p(1.10, -0.85, True)]]):
        tracker = LabelTracker()
        for f in frames:
            tracker.update(f, base)
        out = tracker.relabel(base)
        assert sorted(out) == ["storage_box"] and out["storage_box"].position[1] == pytest.approx(-1.16)
    known = {"storage_box": p(1.12, -1.16)}
    assert sorted(carry_labels(known, {"storage_box": p(1.10, -0.85, True)})) == ["storage_box"]
    two = carry_labels(known, {"storage_box": p(1.12, -1.16), "storage_box2": p(1.10, -0.4)})
    assert sorted(two) == ["storage_box", "storage_box2"]  # a second one seen whole is one


def test_a_second_microwave_seen_mid_command_is_a_misdetection_and_gets_no_label():
    from llmhrc.perception.pipeline import Percept

    def app(cls, x, y, yaw=0.0):
        pos = np.array([x, y, 0.72])
        return Percept(cls, 0.9, (0, 0, 1, 1), pos, pos, (0.36, 0.5, 0.3), yaw)

    known = {"microwave": app("microwave", 1.0, 0.8)}
    # an open door seen from its side, fitted as a microwave turned 130° elsewhere
    out = carry_labels(
        known, {"microwave": app("microwave", 1.0, 0.8), "microwave2": app("microwave", 0.85, 1.24, 2.26)}
    )
    assert sorted(out) == ["microwave"]
    out = carry_labels(known, {"oven": app("oven", 1.0, -0.3)})  # a class the first scan missed is new
    assert sorted(out) == ["microwave", "oven"]


def test_a_far_detection_only_confirms_an_object_near_where_it_was():
    from llmhrc.perception.pipeline import Percept
    from llmhrc.perception.tracking import FAR_RANGE

    def p(cls, x, y, range_m=1.0):
        pos = np.array([x, y, 0.77])
        return Percept(cls, 0.6, (0, 0, 1, 1), pos, pos, (0.07, 0.07, 0.07), range_m=range_m)

    far = FAR_RANGE + 0.5
    known = {"apple": p("apple", 1.21, 0.95), "cup": p("cup", 1.1, -0.6)}
    # the apple unseen inside the microwave; the bowl's orange 2.8 m away read as an apple
    out = carry_labels(known, {"apple": p("apple", 1.08, -0.83, far), "cup": p("cup", 1.1, -0.61, far)})
    assert sorted(out) == ["apple", "cup"]
    assert out["apple"].position[1] == pytest.approx(0.95)  # not moved to the far detection
    assert out["cup"].position[1] == pytest.approx(-0.61)  # a far re-detection near where it was counts
    assert "apple" in carry_labels(known, {"apple": p("apple", 1.08, -0.83)})  # near the camera: it moved
    assert carry_labels(known, {"apple": p("apple", 1.08, -0.83)})["apple"].position[1] == pytest.approx(-0.83)


def test_after_opening_the_microwave_from_its_side_the_apple_stays_inside_for_perception():
    from llmhrc.core.goals import parse_goal
    from llmhrc.runtime.perceive import recall_hidden
    from llmhrc.runtime.setup import sim_task
    from llmhrc.skills.templates import SkillCall, expand

    robot, world = sim_task("warm_up_apple", 31, parse_goal(["inside(apple, microwave)"]))
    try:
        perceiver = ScanPerceiver(make_detector("yolo", tiles=True))  # as the runtime detects
        scene = recall_hidden(perceiver, perceiver.scene(robot), world.facts())
        ex = Executor(robot, perceiver)
        assert ex.run(expand([SkillCall("open", ("microwave",))], (), scene)).status == "done"
        after = ex.perceive()  # from beside the cabinet, looking down the table at the orange bowl
        truth = world.known_scene().get("apple").p
        assert np.linalg.norm((after.get("apple").p - truth)[:2]) < 0.05
        assert np.linalg.norm((scene.get("apple").p - truth)[:2]) < 0.05
    finally:
        robot.close()


def test_a_container_seen_far_from_where_it_stood_is_not_taken_for_it():
    from llmhrc.perception.pipeline import Percept

    def p(cls, x, y):
        pos = np.array([x, y, 0.77])
        return Percept(cls, 0.4, (0, 0, 1, 1), pos, pos, (0.26, 0.32, 0.1))

    # the box full of bottles goes unseen; a weak detection 0.8 m away must not become it
    known = {"storage_box": p("storage_box", 1.15, -0.55), "cup": p("cup", 1.1, -0.96)}
    out = carry_labels(known, {"storage_box": p("storage_box", 1.28, -1.37), "cup": p("cup", 1.1, -0.96)})
    assert out["storage_box"].position[1] == pytest.approx(-0.55)
    assert out["storage_box2"].position[1] == pytest.approx(-1.37)


def test_the_executor_tells_the_perceiver_where_it_put_what_it_carried():
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.perceive import ScanPerceiver
    from llmhrc.skills.templates import paper_plan

    class Blind(ScanPerceiver):
        """Sees the first scan only, as if the box hid everything put into it afterwards."""

        def scene(self, robot, focus=()):
            if not self.known:
                return super().scene(robot, focus)
            return to_scene(self.known)

    with SimHSR(TASKS["clean_table"].scene_spec(3)) as robot:
        perceiver = Blind(make_detector("segmentation"))
        plan = paper_plan("clean_table", true_scene(robot.world), [])
        carried = plan.subtasks[0].calls[1].args[0]  # move_to_position(bottle1)
        perceiver.scene(robot)
        table = perceiver.known[carried].position.copy()
        out = Executor(robot, perceiver).run(Plan(plan.subtasks[:1]))
        robot.settle(0.3)
        truth = true_scene(robot.world)
    assert out.status == "done", out.detail
    now = perceiver.known[carried].position
    box = truth.get("storage_box").p
    assert np.linalg.norm(table[:2] - box[:2]) > 0.2  # it was taken from the table …
    assert min(np.linalg.norm(now - o.p) for o in truth.of_class("bottle")) < 0.03  # … and is known in the box
    assert np.linalg.norm(now[:2] - box[:2]) < 0.1


class _Without:
    """A robot without some of the simulator's optional abilities (``robot/abilities.py``)."""

    def __init__(self, robot, *missing):
        self._robot, self._missing = robot, set(missing)

    def __getattr__(self, name):
        if name in self._missing:
            raise AttributeError(name)
        return getattr(self._robot, name)


def test_a_robot_without_an_optional_ability_gets_a_clear_refusal_not_a_crash():
    from llmhrc.robot.abilities import HandsOver, HoldsStill, KnowsGrasp, PlansReach, Servoing, SetsDown

    pick = [MotionCall("move_to_position", ("apple",)), MotionCall("gripper_control", ("close_low",))]
    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as sim:
        assert all(isinstance(sim, a) for a in (HandsOver, HoldsStill, KnowsGrasp, PlansReach, Servoing, SetsDown))
        bare = _Without(sim, "table_area", "table_place_pose", "handover_pose")
        assert not isinstance(bare, SetsDown) and not isinstance(bare, HandsOver) and isinstance(bare, KnowsGrasp)
        for target, why in (("table", "cannot find a free spot on the table"), ("person", "no pose to hand")):
            plan = Plan((SubTask("move the apple", (*pick, MotionCall("move_to_position", (target,)))),))
            out = Executor(bare, TruthPerceiver(lambda: true_scene(sim.world))).run(plan)
            assert out.status == "needs_help" and out.failed_at == (0, 2) and why in out.detail
            sim.gripper_control("open")


def test_truth_perception_on_a_robot_that_is_not_the_simulator_says_what_to_use_instead():
    from llmhrc.core import LlmhrcError

    with pytest.raises(LlmhrcError, match="perceive with a detector"):
        TruthPerceiver().scene(object())


def test_an_apple_shut_in_the_microwave_is_recalled_there_and_kept_until_a_scan_sees_it():
    from llmhrc.core.goals import Predicate
    from llmhrc.robot.sim.tasks import set_start, shut_in_facts
    from llmhrc.runtime.perceive import recall_hidden

    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        set_start(robot.world, (Predicate("inside", ("apple", "microwave")),))
        perceiver = ScanPerceiver(make_detector("segmentation"))
        scene = perceiver.scene(robot)
        assert "apple" not in scene  # behind the closed door
        facts = shut_in_facts(robot.world)
        assert facts == (Predicate("inside", ("apple", "microwave")),)
        scene = recall_hidden(perceiver, scene, facts)
        apple = true_scene(robot.world).get("apple").p
        assert np.linalg.norm(scene.get("apple").p - apple) < 0.05
        assert "apple" in perceiver.scene(robot)  # the next scan still does not see it, and keeps it
        assert recall_hidden(perceiver, scene, facts) == scene  # once only
        set_start(robot.world, (Predicate("door_open", ("microwave",)),))
        assert shut_in_facts(robot.world) == ()  # the door is open: the camera's turn
        seen = perceiver.scene(robot)
        assert perceiver.known["apple"].score > 0  # a detection, no longer the recalled place
        assert np.linalg.norm(seen.get("apple").p - true_scene(robot.world).get("apple").p) < 0.03


def _put_beside(seed):
    from llmhrc.core.goals import Predicate
    from llmhrc.robot.sim.tasks import goal_holds
    from llmhrc.skills.templates import SkillCall, expand

    with SimHSR(TASKS["put_stack"].scene_spec(seed)) as robot:
        perceiver = ScanPerceiver(make_detector("segmentation"))
        plan = expand([SkillCall("put_beside", ("apple", "plate"))], (), perceiver.scene(robot))
        out = Executor(robot, perceiver).run(plan)
        robot.settle(0.3)
        held = robot.held.name if robot.held is not None else None
        return out, goal_holds(robot.world, (Predicate("beside", ("apple", "plate")),)), held


def test_put_beside_sets_the_object_down_next_to_the_other_through_physics_where_cups_crowd_it():
    out, (ok, why), _ = _put_beside(22)  # a cup 21 cm from the plate: the spot lies between them
    assert out.status == "done", out.detail
    assert ok, why


def test_put_beside_with_no_room_beside_the_other_says_so_and_keeps_the_object_in_hand():
    out, (ok, _), held = _put_beside(24)  # a cup on one side, the storage box on the other
    assert out.status == "needs_help" and "no free spot for apple beside plate" in out.detail
    assert not ok and held == "apple"  # not set down somewhere else


def test_wait_held_is_false_when_nothing_paused_the_robot():
    control = RunControl()
    assert not control.wait_held(0.05)  # not paused: nothing to wait for
    control.pause()
    assert not control.wait_held(0.05)  # paused, but no control loop has reached a wait yet
