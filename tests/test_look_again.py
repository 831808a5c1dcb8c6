"""The second look: what the first scan could not see, where to look from, and the look itself on
the simulated HSR (MuJoCo physics, rendered frames, the shipped YOLO model)."""

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.runtime.look_again import _boxes, visible

BOX = SceneObject("storage_box", "storage_box", (1.2, 0.0, 0.77), (0.26, 0.32, 0.10))
CUP = SceneObject("cup", "cup", (1.2, 0.5, 0.77), (0.068, 0.068, 0.10))


def test_a_point_behind_a_box_is_hidden_from_low_and_seen_from_high():
    boxes = _boxes(Scene((BOX,)))
    behind = np.array([[1.55, 0.0, 0.76]])
    assert not visible(np.array([0.2, 0.0, 1.05]), behind, boxes)[0]
    assert visible(np.array([0.2, 0.0, 1.40]), behind, boxes)[0]
    beside = np.array([[1.55, 0.40, 0.76]])  # off to the side, nothing in the way
    assert visible(np.array([0.2, 0.0, 1.05]), beside, boxes)[0]


def test_inside_a_container_is_seen_through_its_top_not_through_its_wall():
    boxes = _boxes(Scene((BOX, CUP)))
    inside_box = np.array([[1.2, 0.0, 0.76]])
    inside_cup = np.array([[1.2, 0.5, 0.76]])  # a cup is solid to the camera: nothing is seen in it
    assert visible(np.array([1.2, 0.0, 1.5]), inside_box, boxes)[0]  # from straight above
    assert not visible(np.array([0.2, 0.0, 0.80]), inside_box, boxes)[0]  # level with the wall
    assert not visible(np.array([1.2, 0.5, 1.5]), inside_cup, boxes)[0]


def test_a_point_past_the_far_range_is_not_seen():
    assert not visible(np.array([0.0, 0.0, 1.0]), np.array([[0.0, 2.5, 0.76]]), [])[0]


def test_a_cup_hidden_behind_a_bottle_from_the_first_view_is_found_by_the_second_look():
    """Put&Stack seed 1 with cup1 set down just behind bottle1 on the line of sight from the head
    camera: the scan sees one cup; "stack the cups" needs two; the second look steps sideways with
    the lift raised, sees both, and the executor logs why and how."""
    from llmhrc.evaluation.trials import match_labels
    from llmhrc.perception.detectors import make_detector
    from llmhrc.robot.sim import staging
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.events import EventKind
    from llmhrc.runtime.executor import Executor
    from llmhrc.runtime.perceive import ScanPerceiver
    from llmhrc.runtime.setup import sim_task

    command = TASKS["put_stack"].command
    robot, world = sim_task("put_stack", 1)
    try:
        w = robot.world
        eye = w.data.cam_xpos[w.model.camera("head_rgbd").id]
        staging.set_down(w, "cup1", staging.spot_behind(w, "cup1", "bottle1", eye, gap=0.01))
        w.step(staging.SETTLE_STEPS)
        truth = world.known_scene()
        perceiver = ScanPerceiver(make_detector("yolo", None, tiles=True))
        first = perceiver.scene(robot)
        assert len(first.of_class("cup")) == 1 and "cup1" in match_labels(first, truth).missed

        perceiver.reset()
        start = robot.viewpoint()
        executor = Executor(robot, perceiver)
        events = []
        executor.bus.subscribe(events.append)
        scene = executor.perceive(command)
        [look] = [e for e in events if e.kind is EventKind.LOOKED_AGAIN]
        assert look.data["reasons"] == ["I see one cup; the command needs two (it says cups)"]
        assert look.data["views"] and look.data["views"][0]["found"]
        assert len(scene.of_class("cup")) == 2
        match = match_labels(scene, truth)
        assert not [n for n in match.missed if n.startswith("cup")] and not match.phantoms
        assert {match.to_true[o.name] for o in scene.of_class("cup")} == {"cup1", "cup2"}
        (bx, by, _yaw), lift = robot.viewpoint()  # back where it stood
        assert np.allclose((bx, by), start[0][:2], atol=0.02) and abs(lift - start[1]) < 0.02
    finally:
        robot.close()


def test_a_scan_that_sees_what_the_command_needs_takes_no_second_look():
    from llmhrc.perception.detectors import make_detector
    from llmhrc.runtime.look_again import look_again
    from llmhrc.runtime.perceive import ScanPerceiver
    from llmhrc.runtime.setup import sim_task

    robot, _world = sim_task("put_stack", 2)
    try:
        perceiver = ScanPerceiver(make_detector("yolo", None, tiles=True))
        perceiver.scene(robot)
        t = robot.time
        assert look_again(robot, perceiver, "put the apple on the plate and stack the cups") is None
        assert robot.time == t  # nothing moved
    finally:
        robot.close()


def test_a_sub_task_scan_takes_only_the_views_of_its_objects_and_keeps_the_rest():
    from llmhrc.perception.detectors import make_detector
    from llmhrc.runtime.perceive import SCAN_OFFSETS, ScanPerceiver
    from llmhrc.runtime.setup import sim_task

    robot, _world = sim_task("warm_up_apple", 2)
    try:
        perceiver = ScanPerceiver(make_detector("segmentation"))
        first = perceiver.scene(robot)
        again = perceiver.scene(robot, focus=["apple"])
        assert 1 <= len(perceiver.last.frames) < len(SCAN_OFFSETS)
        assert "apple" in {p.cls for ps in perceiver.last.detections_per_frame for p in ps}  # seen afresh
        assert set(again.names()) == set(first.names())  # what the other views showed is kept
        assert np.linalg.norm(again.get("apple").p - first.get("apple").p) < 0.02
    finally:
        robot.close()
