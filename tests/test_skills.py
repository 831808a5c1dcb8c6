import pytest

from llmhrc.core import InvalidArgumentError, MotionCall, UnknownObjectError
from llmhrc.skills import BASIC_LIBRARY, bind

OBJECTS = ["apple", "plate", "microwave", "microwave_handle"]


def test_the_library_holds_the_papers_functions():
    for name in ("move_to_position", "base_cycle_move", "close_move", "gripper_control", "rotate_waist"):
        assert name in BASIC_LIBRARY and BASIC_LIBRARY[name].description


def test_bind_accepts_a_valid_call_and_names_its_arguments():
    assert bind(MotionCall("move_to_position", ("plate_above",)), OBJECTS) == {"target": "plate_above"}
    assert bind(MotionCall("base_cycle_move", (0.3,)), OBJECTS) == {"radius": 0.3, "angle": 90.0}
    assert bind(MotionCall("move_to_position", ("init",)), OBJECTS) == {"target": "init"}


@pytest.mark.parametrize(
    ("call", "needle"),
    [
        (MotionCall("fly_to", ("apple",)), "unknown motion function"),
        (MotionCall("gripper_control", ("squeeze",)), "open, close, close_low"),
        (MotionCall("gripper_control", (0.5,)), "0 to 0.13"),
        (MotionCall("base_cycle_move", (3.0, 90.0)), "outside"),
        (MotionCall("rotate_waist", ("lots",)), "must be a number"),
        (MotionCall("move_to_position", ()), "takes 1 to 1 arguments"),
    ],
)
def test_bind_rejects_bad_calls_with_the_reason(call, needle):
    with pytest.raises(InvalidArgumentError, match=needle):
        bind(call, OBJECTS)


def test_bind_rejects_an_unknown_object_and_lists_the_scene():
    with pytest.raises(UnknownObjectError, match="plate"):
        bind(MotionCall("move_to_position", ("banana_above",)), OBJECTS)
