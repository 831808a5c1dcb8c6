"""The symbolic feasibility checker: the paper's sequences pass, what the basic library cannot do fails."""

import pytest

from llmhrc.core import MotionCall, Plan, SubTask
from llmhrc.core.goals import GoalSyntaxError, Predicate, parse_goal
from llmhrc.planner.code import parse_code
from llmhrc.planner.feasibility import check
from llmhrc.robot.sim.tasks import TASKS, instance
from llmhrc.skills import library_with
from llmhrc.skills.learned import load_skill_declarations
from llmhrc.skills.paper import paper_skills_file
from llmhrc.skills.templates import paper_plan

ZERO_SHOT = [t.id for t in TASKS.values() if not t.needs_hrc]
PAPER_SKILLS = load_skill_declarations(paper_skills_file())


def _paper_plan(task_id: str, seed: int = 0):
    inst = instance(task_id, seed)
    return inst, Plan(paper_plan(task_id, inst.scene).subtasks, inst.goal)


def _c(name, *args):
    return MotionCall(name, tuple(args))


@pytest.mark.parametrize("task_id", ZERO_SHOT)
@pytest.mark.parametrize("seed", [0, 1])
def test_the_papers_sequence_for_each_zero_shot_task_is_feasible(task_id, seed):
    inst, plan = _paper_plan(task_id, seed)
    v = check(plan, inst.scene, open_doors=inst.open_doors)
    assert v.feasible, v.reason
    assert v.goal_checked and not v.unmet


@pytest.mark.parametrize(
    ("task_id", "needle"),
    [
        ("open_oven", "hinges at the bottom"),
        ("open_cabinet", "push-to-open latch"),
        ("roast_apple", "hinges at the bottom"),
    ],
)
def test_the_basic_library_cannot_do_the_hrc_tasks(task_id, needle):
    inst, plan = _paper_plan(task_id)
    v = check(plan, inst.scene, open_doors=inst.open_doors)
    assert not v.feasible
    assert needle in v.reason and "base_cycle_move" in v.reason
    assert v.failed_at == (0, 2)


def test_the_papers_dmp_listings_open_the_oven_and_the_cabinet():
    functions = list(library_with(PAPER_SKILLS))
    for task_id, code in (
        ("open_oven", "dmp_publish(open_oven_handle)\ndmp_publish(open_oven_handle_ex)"),
        ("open_cabinet", "dmp_publish(open_cabinet)\ndmp_publish(open_cabinet_ex)"),
    ):
        inst = instance(task_id, 0)
        plan = parse_code(code, functions, command=task_id)
        v = check(plan, inst.scene, inst.goal, learned=PAPER_SKILLS)
        assert v.feasible, v.reason


def test_roast_is_feasible_once_opening_and_closing_the_oven_are_learned():
    inst, plan = _paper_plan("roast_apple")
    subtasks = list(plan.subtasks)
    subtasks[0] = SubTask(
        "open the oven", (_c("dmp_publish", "open_oven_handle"), _c("dmp_publish", "open_oven_handle_ex"))
    )
    subtasks[2] = SubTask("close the oven", (_c("dmp_publish", "close_oven"), _c("move_to_position", "init")))
    v = check(Plan(tuple(subtasks), inst.goal), inst.scene, learned=PAPER_SKILLS)
    assert v.feasible, v.reason


def test_an_unknown_learned_skill_is_infeasible():
    inst = instance("open_oven", 0)
    v = check(Plan((SubTask("open", (_c("dmp_publish", "open_oven"),)),)), inst.scene, inst.goal, learned=PAPER_SKILLS)
    assert not v.feasible and "no learned skill 'open_oven'" in v.reason


@pytest.mark.parametrize(
    ("calls", "needle"),
    [
        ([_c("move_to_position", "apple"), _c("gripper_control", "close"), _c("move_to_position", "microwave_inside")],
         "door is closed"),
        ([_c("move_to_position", "apple"), _c("gripper_control", "close"), _c("move_to_position", "init"),
          _c("gripper_control", "open")], "would drop apple"),
        ([_c("move_to_position", "microwave_knob"), _c("rotate_waist", 90)], "needs a grasped knob"),
        ([_c("move_to_position", "microwave_knob"), _c("gripper_control", "close"), _c("rotate_waist", -90)],
         "already off"),
        ([_c("move_to_position", "microwave_handle"), _c("gripper_control", "close"), _c("base_cycle_move", 0.3, -88)],
         "must be positive"),
        ([_c("move_to_position", "microwave_handle"), _c("gripper_control", "close"), _c("base_cycle_move", 0.9, 88)],
         "hinge-to-handle distance"),
        ([_c("move_to_position", "microwave_handle"), _c("gripper_control", "close"), _c("move_to_position", "init")],
         "still grips microwave_handle"),
        ([_c("move_to_position", "apple"), _c("gripper_control", "close"), _c("move_to_position", "cup")],
         "the hand holds apple"),
        ([_c("close_move", "oven")], "hinges at the bottom"),
    ],
)  # fmt: skip
def test_preconditions_catch_what_would_fail_on_the_robot(calls, needle):
    inst = instance("warm_up_apple", 0)
    v = check(Plan((SubTask("t", tuple(calls)),)), inst.scene)
    assert not v.feasible
    assert needle in v.reason, v.reason


def test_a_valid_plan_that_stops_short_fails_on_the_goal_and_names_what_is_missing():
    inst, plan = _paper_plan("warm_up_apple")
    short = Plan(plan.subtasks[:2], inst.goal)  # opened and loaded, never closed or powered
    v = check(short, inst.scene)
    assert not v.feasible and v.failed_at is None
    assert set(map(str, v.unmet)) == {"door_closed(microwave)", "powered(microwave)"}


def test_without_a_goal_only_preconditions_are_checked():
    inst, plan = _paper_plan("warm_up_apple")
    v = check(Plan(plan.subtasks[:1]), inst.scene)
    assert v.feasible and not v.goal_checked


def test_a_door_that_starts_open_can_be_closed_and_one_that_starts_closed_is_already():
    inst, plan = _paper_plan("close_microwave")
    assert inst.open_doors == ("microwave",)
    assert not check(Plan(()), inst.scene, inst.goal, open_doors=inst.open_doors).feasible
    assert check(plan, inst.scene, open_doors=inst.open_doors).feasible


def test_goals_read_from_text_and_reject_unknown_predicates():
    assert parse_goal("on(apple, plate) & powered(oven)") == (
        Predicate("on", ("apple", "plate")),
        Predicate("powered", ("oven",)),
    )
    with pytest.raises(GoalSyntaxError, match="unknown goal predicate 'hot'"):
        parse_goal("hot(apple)")
    with pytest.raises(GoalSyntaxError, match="takes 2"):
        parse_goal(["on(apple)"])


def test_a_gripper_width_grasps_what_is_wider_and_releases_when_opened_past_it():
    inst = instance("put_stack", 0)
    calls = (
        _c("move_to_position", "apple"),
        _c("gripper_control", 0.05),  # narrower than the apple (74 mm): holds it
        _c("move_to_position", "plate_above"),
        _c("gripper_control", 0.1),  # wider: lets go over the plate
    )
    v = check(Plan((SubTask("t", calls),)), inst.scene, inst.goal[:1])
    assert v.feasible, v.reason
    wide = (calls[0], _c("gripper_control", 0.1), calls[2], calls[3])
    v = check(Plan((SubTask("t", wide),)), inst.scene, inst.goal[:1])
    assert not v.feasible and "on(apple, plate)" in v.reason


def test_stacking_the_cups_either_way_up_meets_the_stacked_goal():
    inst = instance("put_stack", 0)
    goal = (Predicate("stacked", ("cup1", "cup2")),)
    for top, bottom in (("cup1", "cup2"), ("cup2", "cup1")):
        calls = (
            _c("move_to_position", top),
            _c("gripper_control", "close"),
            _c("move_to_position", f"{bottom}_above"),
            _c("gripper_control", "open"),
        )
        v = check(Plan((SubTask("t", calls),)), inst.scene, goal)
        assert v.feasible, v.reason
    v = check(Plan((SubTask("t", (_c("move_to_position", "init"),)),)), inst.scene, goal)
    assert not v.feasible and "stacked(cup1, cup2)" in v.reason
