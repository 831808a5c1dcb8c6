"""The plan search: from an understood goal and the symbolic kitchen to the shortest feasible plan."""

import math
from dataclasses import replace

import numpy as np
import pytest

from llmhrc.core import Scene
from llmhrc.core.goals import parse_goal, parse_stages
from llmhrc.planner.feasibility import WorldState, check
from llmhrc.planner.search import NoPlanError, search
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills.paper import paper_skills


@pytest.fixture(scope="module")
def kitchen():
    return instance("warm_up_apple", 3)


def _calls(found):
    return [str(c) for c in found.calls]


def test_putting_into_a_closed_appliance_opens_its_door_first(kitchen):
    found = search(parse_stages([["inside(apple, microwave)"]]), kitchen.scene)
    assert _calls(found) == ["open(microwave)", "put(apple, microwave)"]
    assert check(found.plan, kitchen.scene).feasible


def test_warm_up_is_found_in_the_papers_order_and_switches_on_with_the_door_shut(kitchen):
    goal = [["inside(apple, microwave)", "door_closed(microwave)", "powered(microwave)"]]
    found = search(parse_stages(goal), kitchen.scene)
    assert _calls(found) == ["open(microwave)", "put(apple, microwave)", "close(microwave)", "power_on(microwave)"]
    assert [st.description for st in found.plan.subtasks][-1] == "power on the microwave"


def test_a_door_the_basic_library_cannot_open_is_marked_for_teaching(kitchen):
    found = search(parse_stages([["door_open(oven)"]]), kitchen.scene)
    assert _calls(found) == ["open(oven)"]
    (k, why), *_ = found.teach
    assert k == 0 and "teach it by demonstration" in why
    assert not check(found.plan, kitchen.scene).feasible  # the check says the same: Table II


def test_with_the_taught_skill_the_same_goal_needs_no_teaching(kitchen):
    found = search(parse_stages([["door_open(oven)"]]), kitchen.scene, learned=paper_skills())
    assert found.teach == ()
    assert any(c.name == "dmp_publish" for c in found.plan.calls())
    assert check(found.plan, kitchen.scene, learned=paper_skills()).feasible


def test_taking_out_of_a_closed_appliance_opens_it_and_stages_run_in_order(kitchen):
    start = parse_goal("inside(apple, microwave)")
    found = search(parse_stages([["on_table(apple)"], ["door_closed(microwave)"]]), kitchen.scene, facts=start)
    assert _calls(found) == ["open(microwave)", "put_down(apple)", "close(microwave)"]
    assert found.plan.subtasks[1].description == "take the apple out of the microwave"
    assert check(found.plan, kitchen.scene, facts=start).feasible


def test_a_knob_already_off_needs_no_plan_and_one_that_is_on_is_turned_back(kitchen):
    assert search(parse_stages([["off(microwave)"]]), kitchen.scene).calls == ()
    found = search(parse_stages([["off(microwave)"]]), kitchen.scene, facts=parse_goal("powered(microwave)"))
    assert _calls(found) == ["switch_off(microwave)"]
    assert any(c.name == "rotate_waist" and c.args[0] < 0 for c in found.plan.calls())


def test_an_earlier_stage_holds_at_the_end_unless_a_later_one_replaces_it(kitchen):
    found = search(parse_stages([["door_open(microwave)"], ["inside(apple, microwave)"]]), kitchen.scene)
    end = check(found.plan, kitchen.scene).state
    assert end.holds(parse_goal("door_open(microwave)")[0]) and end.holds(parse_goal("inside(apple, microwave)")[0])
    found = search(parse_stages([["on(apple, plate)"], ["given(apple)"]]), kitchen.scene)
    assert _calls(found) == ["put(apple, plate)", "hand_over(apple)"]
    assert found.plan.goal == parse_goal("given(apple)")


def test_what_stands_on_an_object_is_moved_before_the_object(kitchen):
    start = WorldState.from_scene(kitchen.scene)
    start.where["cup"] = ("on", "apple")
    found = search(parse_stages([["inside(apple, storage_box)"]]), kitchen.scene, start=start)
    assert _calls(found)[-1] == "put(apple, storage_box)" and len(found.calls) == 2


def test_a_goal_naming_an_absent_object_has_no_plan(kitchen):
    with pytest.raises(NoPlanError, match="bowl"):
        search(parse_stages([["inside(apple, bowl)"]]), kitchen.scene)


def test_place_of_an_object_is_read_from_where_perception_sees_it(kitchen):
    micro = kitchen.scene.get("microwave")
    inside = micro.p + np.array([0.15 * math.cos(micro.yaw), 0.15 * math.sin(micro.yaw), 0.05])
    apple = replace(kitchen.scene.get("apple"), position=tuple(float(v) for v in inside))
    scene = Scene(tuple(apple if o.name == "apple" else o for o in kitchen.scene.objects))
    assert WorldState.from_scene(scene).where["apple"] == ("inside", "microwave")
