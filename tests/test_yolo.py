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
