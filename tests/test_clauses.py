"""A command of several steps is translated one step at a time, where each step stands alone."""

import json

import pytest

from llmhrc.planner.backends import RecordedServer, Reply
from llmhrc.planner.clauses import split_clauses
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.planner import PlanResult
from llmhrc.planner.understanding import Refusal
from llmhrc.robot.sim.tasks import instance


@pytest.mark.parametrize(
    ("command", "steps"),
    [
        (
            "first put bottle2 on the plate, after that stash the apple in the bowl, then give bottle1 to me",
            ["put bottle2 on the plate", "stash the apple in the bowl", "give bottle1 to me"],
        ),
        ("put the apple on the plate and stack the cups", ["put the apple on the plate", "stack the cups"]),
        ("open the cabinet. Then open the oven.", ["open the cabinet", "open the oven"]),
        (
            "I need you to first place cup2 on cup1, then pass me the apple",
            ["I need you to place cup2 on cup1", "pass me the apple"],
        ),
        (
            "remove cup2 from the microwave and close the microwave",
            ["remove cup2 from the microwave", "close the microwave"],
        ),
    ],
)
def test_steps_that_stand_alone_are_cut_apart(command, steps):
    assert split_clauses(command) == steps


@pytest.mark.parametrize(
    "command",
    [
        "put the cup and bottle1 in the storage box",  # one step, two things
        "open the microwave and put the apple in there",  # "there": the other step says where
        "put the apple in the microwave and shut the door",  # which door: the other step says
        "put the apple in the microwave, close it and turn it on",
        "put cup2 in the bowl and cup1 too",
        "open the microwave door, then put cup2 inside",
        "put the first cup on top of the second cup",
        "warm up the apple",
    ],
)
def test_a_step_that_leans_on_another_keeps_the_command_whole(command):
    assert split_clauses(command) == [command]


def _goal(*facts):
    return json.dumps({"goal": [list(facts)]})


def test_each_step_is_translated_by_itself_and_the_goals_join_as_stages_in_order():
    kitchen = instance("put_stack", 0)
    replies = [Reply(_goal("on(apple, plate)")), Reply(_goal("stacked(cup1, cup2)"))]
    with RecordedServer(replies) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        out = planner.plan("put the apple on the plate and stack the cups", kitchen.scene, (), kitchen.open_doors)
        asked = [r["messages"][-1]["content"] for r in srv.requests]
    assert asked == ["put the apple on the plate", "stack the cups"]
    assert isinstance(out, PlanResult)
    assert out.understood.predicates() == "on(apple, plate) ; then stacked(cup1, cup2)"
    assert out.verdict.feasible and len(out.answers) == 2


def test_a_step_refused_on_its_own_sends_the_whole_command_to_the_model():
    kitchen = instance("put_stack", 0)
    refused = json.dumps({"refuse": "no_skill", "about": "sing"})
    replies = [Reply(_goal("on(apple, plate)")), Reply(refused), Reply(refused)]
    with RecordedServer(replies) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0, second_look=False)
        out = planner.plan("put the apple on the plate, then sing a song", kitchen.scene, (), kitchen.open_doors)
        asked = [r["messages"][-1]["content"] for r in srv.requests]
    assert asked == ["put the apple on the plate", "sing a song", "put the apple on the plate, then sing a song"]
    assert isinstance(out, Refusal) and out.kind == "no_skill"  # nothing of it is done
