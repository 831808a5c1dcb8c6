"""Validation (executability) and the schema as a real JSON-schema validator sees it."""

import json

import jsonschema
import pytest

from llmhrc.core import MotionCall, Plan, SubTask
from llmhrc.planner.schema import plan_schema, plan_to_json
from llmhrc.planner.validate import validate
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills import LearnedSkill, library_with
from llmhrc.skills.templates import paper_plan


@pytest.fixture(scope="module")
def scene():
    return instance("warm_up_apple", 0).scene


def _plan(*calls, description="t"):
    return Plan((SubTask(description, tuple(MotionCall(n, tuple(a)) for n, *a in calls)),))


def test_the_papers_plans_validate(scene):
    assert validate(paper_plan("warm_up_apple", scene), scene) == []


@pytest.mark.parametrize(
    ("plan", "needle"),
    [
        (Plan(()), "no sub-tasks"),
        (Plan((SubTask("open the microwave", ()),)), "has no motion calls"),
        (_plan(("teleport", "apple")), "unknown motion function 'teleport'"),
        (_plan(("move_to_position", "banana")), "unknown object 'banana'"),
        (_plan(("move_to_position", "banana_above")), "unknown object 'banana'"),
        (_plan(("move_to_position",)), "takes 1 to 1 arguments"),
        (_plan(("gripper_control", "squeeze")), "use one of open, close, close_low"),
        (_plan(("gripper_control", 0.5)), "gripper width must be 0 to 0.13"),
        (_plan(("base_cycle_move", 0.3, 400)), "outside -120"),
        (_plan(("rotate_waist", "ninety")), "must be a number"),
        (_plan(("dmp_publish", "open_oven_handle")), "unknown motion function 'dmp_publish'"),
        (_plan(("close_move", "apple")), "must be an appliance (microwave, cabinet, oven)"),
    ],
)
def test_each_kind_of_invalid_plan_is_rejected_with_a_precise_reason(scene, plan, needle):
    problems = validate(plan, scene)
    assert problems and any(needle in p for p in problems), problems


def test_every_problem_is_reported_with_its_sub_task_and_call(scene):
    plan = Plan(
        (
            SubTask("open", (MotionCall("move_to_position", ("microwave_handle",)),)),
            SubTask("put", (MotionCall("move_to_position", ("pear",)), MotionCall("gripper_control", ("grab",)))),
        )
    )
    problems = validate(plan, scene)
    assert len(problems) == 2
    assert problems[0].startswith("sub-task 2 ('put'), call 1") and problems[1].startswith("sub-task 2 ('put'), call 2")


def test_learned_skills_validate_only_by_their_own_names(scene):
    learned = [LearnedSkill("open_oven_handle", "approach", "oven_handle", grasps=True)]
    assert validate(_plan(("dmp_publish", "open_oven_handle")), scene, learned) == []
    assert "no learned skill 'open_oven'" in validate(_plan(("dmp_publish", "open_oven")), scene, learned)[0]


def test_the_schema_accepts_the_papers_plan_and_rejects_unknown_names(scene):
    schema = plan_schema(scene.names())
    jsonschema.validate(plan_to_json(paper_plan("warm_up_apple", scene)), schema)
    for bad in (
        {"subtasks": [{"description": "x", "calls": [{"function": "fly", "target": "apple"}]}]},
        {"subtasks": [{"description": "x", "calls": [{"function": "move_to_position", "target": "banana"}]}]},
        {"subtasks": [{"description": "x", "calls": [{"function": "gripper_control", "command": "squeeze"}]}]},
        {"subtasks": [{"description": "x", "calls": [{"function": "rotate_waist", "degree": 999}]}]},
        {"subtasks": [{"description": "x", "calls": [{"function": "close_move", "object": "apple"}]}]},
        {"subtasks": [{"description": "x", "calls": []}]},
        {"subtasks": []},
    ):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)


def test_the_schema_offers_dmp_publish_only_with_the_learned_names(scene):
    learned = [LearnedSkill("close_oven", "close it", "oven_handle")]
    schema = plan_schema(scene.names(), library_with(learned), ["close_oven"])
    ok = {"subtasks": [{"description": "x", "calls": [{"function": "dmp_publish", "name": "close_oven"}]}]}
    jsonschema.validate(ok, schema)
    bad = json.loads(json.dumps(ok).replace('"close_oven"', '"close_oven_handle"'))
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_the_prompts_answer_format_example_follows_the_schema(scene):
    from llmhrc.planner.planner import format_instructions

    text = format_instructions()
    example = json.loads(text[text.index('{"subtasks":[') :])
    jsonschema.validate(example, plan_schema(["apple", "plate"]))
    assert [c["function"] for c in example["subtasks"][0]["calls"]][:2] == ["move_to_position", "move_to_position"]


def test_the_prompt_lists_every_learned_skill_with_its_description(scene):
    from llmhrc.planner.backends.recorded import RecordedServer, Reply
    from llmhrc.planner.planner import Planner

    learned = [LearnedSkill("close_oven", "push the oven door up until it is closed", "oven_handle")]
    with RecordedServer([Reply("{}")]) as srv:
        system = Planner(srv.backend(), learned).messages("close the oven", scene)[0]["content"]
    assert "- close_oven: push the oven door up until it is closed" in system
    assert "'dmp_publish()' plays back a skill learned from a human demonstration" in system


@pytest.mark.parametrize(
    ("target", "ok"),
    [
        ("apple_above", True),
        ("storage_box_inside", True),
        ("microwave_inside", True),
        ("microwave_knob_inside", False),
        ("microwave_above", False),
        ("apple_inside", False),
    ],
)
def test_suffixes_are_allowed_only_where_they_make_sense(scene, target, ok):
    problems = validate(_plan(("move_to_position", target)), scene)
    assert (problems == []) is ok, problems
    schema = plan_schema(scene.names())
    answer = {"subtasks": [{"description": "x", "calls": [{"function": "move_to_position", "target": target}]}]}
    if ok:
        jsonschema.validate(answer, schema)
    else:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(answer, schema)
