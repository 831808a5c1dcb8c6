"""The shipped YOLO model, run by onnxruntime, on frames the simulator renders."""

import numpy as np
import pytest

from llmhrc.perception.detectors import DEFAULT_WEIGHTS, make_detector
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.runtime.perceive import scan_scene


@pytest.fixture(scope="module")
def yolo():
    return make_detector("yolo", DEFAULT_WEIGHTS)


def test_the_shipped_model_knows_the_kitchen_classes(yolo):
    assert {"apple", "cup", "microwave_handle", "oven_knob"} <= set(yolo.classes)


def test_yolo_finds_the_apple_and_the_three_cups_in_a_rendered_scene(yolo):
    with SimHSR(kitchen.generate(4, required=("cup", "cup", "cup", "apple"), distractor_p=0.0)) as robot:
        labelled = scan_scene(robot, yolo).labelled
    classes = sorted(p.cls for p in labelled.values())
    assert classes.count("cup") == 3 and "apple" in classes
    assert {"cup1", "cup2", "cup3", "apple"} <= set(labelled)


def test_yolo_finds_nothing_in_a_blank_image(yolo):
    assert yolo.detect_rgb(np.full((480, 640, 3), 200, np.uint8)) == []


def test_tiled_detection_finds_a_plate_far_across_the_table():
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.perceive import SCAN_DISTANCE, SCAN_HEIGHT

    plain, tiled = make_detector("yolo"), make_detector("yolo", tiles=True)
    seg = make_detector("segmentation")
    with SimHSR(TASKS["put_stack"].scene_spec(16)) as robot:  # the plate lies 1.5 m to the robot's side
        x, y, yaw = robot.base_pose()
        p = np.array([x, y]) + SCAN_DISTANCE * np.array([np.cos(yaw), np.sin(yaw)])
        p += -1.5 * np.array([-np.sin(yaw), np.cos(yaw)])
        robot.look_at((float(p[0]), float(p[1]), SCAN_HEIGHT))
        frame = robot.camera_frame(segmentation=True)
    truth = [d for d in seg.detect(frame) if d.cls == "plate"]
    assert truth and truth[0].box[2] - truth[0].box[0] < 60  # small in the image
    assert not [d for d in plain.detect(frame) if d.cls == "plate"]
    found = [d for d in tiled.detect(frame) if d.cls == "plate"]
    assert len(found) == 1
    tb, fb = np.array(truth[0].box), np.array(found[0].box)
    assert np.abs(tb - fb).max() < 8  # the crop's box, back in frame pixels
    # the tiles add nothing twice: one box per object the full frame also sees
    full = sorted(d.cls for d in plain.detect(frame))
    merged = sorted(d.cls for d in tiled.detect(frame))
    assert all(merged.count(c) <= max(1, full.count(c)) + 1 for c in set(merged))


@pytest.mark.parametrize("seed", [3, 7, 11, 13, 17])
def test_a_bottle_inside_the_storage_box_is_detected(seed):
    """The scan from where the robot starts finds the storage box and, in it, the bottle (the
    detector's training set stages things inside containers)."""
    from llmhrc.core.catalog import CONTAINERS
    from llmhrc.robot.sim import staging

    spec = kitchen.generate(seed, required=("bottle", "storage_box"), exclusive=("bottle", "storage_box"))
    with SimHSR(spec) as robot:
        staging.place_inside(robot.world, "bottle", "storage_box", np.random.default_rng(seed))
        robot.world.step(staging.SETTLE_STEPS)
        box_at = robot.world.body_pos("storage_box")
        scene = scan_scene(robot, make_detector("yolo", DEFAULT_WEIGHTS, tiles=True)).labelled
    [box] = [p for p in scene.values() if p.cls == "storage_box"]
    assert np.linalg.norm(box.position[:2] - box_at[:2]) < 0.05
    c = CONTAINERS["storage_box"]
    bottles = [p for p in scene.values() if p.cls == "bottle"]
    inside = [p for p in bottles if np.linalg.norm(p.position[:2] - box_at[:2]) < c.radius_y]
    assert len(inside) == 1


def test_the_first_scan_is_tiled_and_a_rescan_tiles_only_where_its_sub_tasks_objects_are():
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.perceive import ScanPerceiver

    tiled = make_detector("yolo", tiles=True)
    runs = []

    class Counting:  # the onnxruntime session, counted
        def __init__(self, session):
            self.session = session

        def run(self, *args, **kwargs):
            runs.append(1)
            return self.session.run(*args, **kwargs)

    tiled.session = Counting(tiled.session)
    perceiver = ScanPerceiver(tiled)
    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        first = perceiver.scene(robot)
        frames = len(perceiver.last.frames)
        assert len(runs) == 10 * frames and "apple" in first
        runs.clear()
        again = perceiver.scene(robot, focus=["apple"])
        n = len(perceiver.last.frames)
        assert n <= len(runs) <= 2 * n  # the frame, and the one or two crops that take in the apple
        assert set(again.names()) == set(first.names())  # what it did not see is where it was
        assert np.linalg.norm(np.subtract(again.get("apple").p, first.get("apple").p)) < 0.01
        runs.clear()
        perceiver.scene(robot)  # a rescan of no object in particular: the frames alone
        assert len(runs) == len(perceiver.last.frames)
    assert tiled.tiles and not tiled.for_rescan().tiles and tiled.for_rescan().session is tiled.session
