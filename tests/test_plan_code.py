"""The paper's Pythonic plan code: every snippet of section IV parses; the whitelist refuses the rest."""

import pytest

from llmhrc.core import MotionCall, Plan, SubTask
from llmhrc.planner import PlanParseError, normalise_code, parse_code, to_code
from llmhrc.skills import BASIC_LIBRARY

FUNCTIONS = [*BASIC_LIBRARY, "dmp_publish"]

# the code lines of the listings in the paper's section IV, as printed (LaTeX escapes included)
PAPER_SNIPPETS = {
    "put_stack": r"""
# Move to the first object's position
move\_to\_position(object1)
# Close gripper
gripper\_control(close)
# Move to the second object's above position
move\_to\_position(object2\_above/inside)
# Open gripper
gripper\_control(open)
""",
    "open": r"""
move\_to\_position(microwave\_handle)
gripper\_control(close)
base\_cycle\_move(radius\_door2axis)
gripper\_control(open)
""",
    "close": r"close\_move(object)",
    "power_on": r"""
move\_to\_position(microwave\_knob)
rotate\_waist(degree)
""",
    "warm_up": r"""
# Generate sub-tasks
sub-tasks = ['open the microwave', 'put the apple into the microwave', 'close the microwave', 'power on the microwave']
# Execute the functions of the sub-task in order
for sub-task in sub-tasks:
    execute(sub-task)
""",
    "clean_table": r"""
sub-tasks = ['put the cup in the storage', 'put the first bottle in the storage',
             'put the second bottle in the storage']
for sub-task in sub-tasks:
    execute(sub-task)
""",
    "open_oven_hrc": r"""
dmp\_publish(open\_oven\_handle)
dmp\_publish(open\_oven\_handle\_ex)
""",
    "close_oven_hrc": r"dmp\_publish(close\_oven)",
    "open_cabinet_hrc": r"""
dmp\_publish(open\_cabinet)
dmp\_publish(open\_cabinet\_ex)
""",
    "roast": r"""
sub-tasks = ['open the oven', 'put the apple into oven', 'close the oven', 'power on the oven']
for sub-task in sub-tasks:
    execute(sub-task)
""",
    "instructive_example": r"""
move_to_position(init)
move_to_position(apple)
gripper_control(close_low)
move_to_position(init)
move_to_position(plate)
gripper_control(open)
move_to_position(init)
""",
}


@pytest.mark.parametrize("name", PAPER_SNIPPETS)
def test_every_snippet_of_the_papers_section_iv_parses(name):
    plan = parse_code(PAPER_SNIPPETS[name], FUNCTIONS, command=name)
    assert isinstance(plan, Plan) and plan.subtasks


def test_the_put_snippet_becomes_typed_motion_calls():
    plan = parse_code(PAPER_SNIPPETS["put_stack"], FUNCTIONS, command="put")
    assert plan.calls() == [
        MotionCall("move_to_position", ("object1",)),
        MotionCall("gripper_control", ("close",)),
        MotionCall("move_to_position", ("object2_above",)),
        MotionCall("gripper_control", ("open",)),
    ]


def test_the_warm_up_snippet_is_a_long_horizon_plan_of_four_subtasks():
    plan = parse_code(PAPER_SNIPPETS["warm_up"], FUNCTIONS)
    assert plan.long_horizon
    assert [st.description for st in plan.subtasks] == [
        "open the microwave",
        "put the apple into the microwave",
        "close the microwave",
        "power on the microwave",
    ]
    assert all(not st.calls for st in plan.subtasks)  # listed only: the validator rejects empty sub-tasks


def test_normalising_fixes_the_papers_names_and_leaves_strings_alone():
    out = normalise_code("sub-tasks = ['a sub-task / b']\nmove\\_to\\_position(object2\\_above/inside)")
    assert out.splitlines() == ["sub_tasks = ['a sub-task / b']", "move_to_position(object2_above)"]


def test_a_plan_round_trips_through_its_code_view():
    plan = Plan(
        (
            SubTask(
                "open the microwave",
                (
                    MotionCall("move_to_position", ("microwave_handle",)),
                    MotionCall("gripper_control", ("close",)),
                    MotionCall("base_cycle_move", (0.3, 88.0)),
                ),
            ),
            SubTask("power on the microwave", (MotionCall("rotate_waist", (-90.0,)),)),
        )
    )
    code = to_code(plan)
    assert "for sub_task in sub_tasks:" in code
    assert parse_code(code, FUNCTIONS) == plan


def test_a_short_plan_round_trips_too():
    plan = Plan((SubTask("put", (MotionCall("move_to_position", ("apple",)), MotionCall("gripper_control", (0.05,)))),))
    assert parse_code(to_code(plan), FUNCTIONS, command="put") == plan


@pytest.mark.parametrize(
    ("code", "needle"),
    [
        ("import os\nos.system('rm -rf /')", "not allowed"),
        ("exec('print(1)')", "unknown function 'exec'"),
        ("__import__('os').system('x')", "only plain function calls"),
        ("move_to_position(apple.__class__)", "names or literals"),
        ("move_to_position(target=apple)", "keyword arguments"),
        ("x = 1", "not allowed"),
        ("fly_to(apple)", "unknown function 'fly_to'"),
        ("def sub():\n    import os", "may only call motion functions"),
        ("move_to_position(", "not valid Python"),
        ("[move_to_position(x) for x in ['apple', 'plate']]", "not allowed"),
        ("move_to_position([t for t in targets])", "names or literals"),
        ("sub_tasks = [s for s in 'ab']", "must be a list of strings"),
        ("move_to_position(lambda: 0)", "names or literals"),
    ],
)
def test_the_whitelist_refuses_anything_but_motion_calls(code, needle):
    with pytest.raises(PlanParseError, match=needle):
        parse_code(code, FUNCTIONS)
