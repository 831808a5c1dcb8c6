"""The prompt and the output schema are generated from the skill registry and the scene."""

import json

import pytest

from llmhrc.core import MotionCall, Scene, SceneObject
from llmhrc.planner import PlanParseError, plan_from_json, plan_schema, system_prompt
from llmhrc.planner.prompt import AMBIGUITY_QUESTION, EXAMPLE_CALLS, HIERARCHY_RULE, MISSION
from llmhrc.skills import BASIC_LIBRARY, bind

SCENE = Scene(
    (
        SceneObject("apple", "apple", (1.1, 0.0, 0.75)),
        SceneObject("cup1", "cup", (1.1, 0.3, 0.77)),
        SceneObject("cup2", "cup", (1.1, 0.1, 0.77)),
        SceneObject("plate", "plate", (1.1, -0.3, 0.73)),
        SceneObject("microwave", "microwave", (1.0, 0.6, 0.72)),
    )
)


def test_the_prompt_carries_the_papers_instructions_and_each_function_once():
    p = system_prompt(SCENE, learned=[("open_oven_handle", "open the oven by its handle")])
    for text in (MISSION, HIERARCHY_RULE, AMBIGUITY_QUESTION, "put the apple on the plate"):
        assert text in p
    for spec in BASIC_LIBRARY.values():
        assert p.count(spec.description) == 1
    assert "cup1, cup2" in p and "cup ×2" in p
    assert "open_oven_handle: open the oven by its handle" in p


def test_the_papers_instructive_example_is_valid_for_the_library():
    for call in EXAMPLE_CALLS:
        bind(call, ["apple", "plate"])


def test_the_schema_limits_functions_and_arguments_to_what_exists():
    schema = plan_schema(SCENE.names())
    calls = schema["properties"]["subtasks"]["items"]["properties"]["calls"]["items"]["anyOf"]
    assert {c["properties"]["function"]["const"] for c in calls} == set(BASIC_LIBRARY)
    move = next(c for c in calls if c["properties"]["function"]["const"] == "move_to_position")
    targets = move["properties"]["target"]["enum"]
    assert {"init", "apple", "plate_above", "microwave_inside", "cup2"} <= set(targets)
    assert "banana" not in targets
    json.dumps(schema)  # serialisable as sent to the server


def test_a_schema_shaped_answer_becomes_a_typed_plan():
    answer = {
        "subtasks": [
            {
                "description": "open the microwave",
                "calls": [
                    {"function": "move_to_position", "target": "microwave_handle"},
                    {"function": "gripper_control", "command": "close"},
                    {"function": "base_cycle_move", "radius": 0.3},
                ],
            }
        ]
    }
    plan = plan_from_json(answer)
    assert plan.calls() == [
        MotionCall("move_to_position", ("microwave_handle",)),
        MotionCall("gripper_control", ("close",)),
        MotionCall("base_cycle_move", (0.3,)),
    ]


@pytest.mark.parametrize("answer", [[], {"plan": []}, {"subtasks": [{"calls": [{"function": "fly"}]}]}])
def test_a_malformed_answer_is_a_clear_error(answer):
    with pytest.raises(PlanParseError):
        plan_from_json(answer)
