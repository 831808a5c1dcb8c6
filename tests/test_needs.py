"""How many objects a command needs, and the planner saying so when the scene holds fewer.

The planner runs on a recorded OpenAI-compatible server over real HTTP: a shortfall is refused
before the model is asked.
"""

import json
from dataclasses import replace

import pytest

from llmhrc.core import Scene
from llmhrc.core.errors import UnknownObjectError
from llmhrc.planner.backends import RecordedServer, Reply
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.needs import needed_counts, shortfalls
from llmhrc.planner.planner import PlanResult
from llmhrc.planner.understanding import Refusal
from llmhrc.robot.sim.tasks import instance


@pytest.mark.parametrize(
    ("command", "needs"),
    [
        ("put the apple on the plate and stack the cups", {"apple": 1, "plate": 1, "cup": 2}),
        ("put the two bottles in the box", {"bottle": 2, "storage_box": 1}),
        ("put cup3 on the plate", {"cup": 3, "plate": 1}),
        ("put both mugs in the storage box", {"cup": 2, "storage_box": 1}),
        ("put a pair of glasses on the dish", {"cup": 2, "plate": 1}),
        ("open the microwave oven", {"microwave": 1}),  # the longer phrase wins: no oven
        ("clean the table", {}),
    ],
)
def test_a_command_needs_as_many_as_its_words_and_labels_say(command, needs):
    assert {c: n for c, (n, _why) in needed_counts(command).items()} == needs


@pytest.fixture(scope="module")
def put_stack():
    return instance("put_stack", 1)


def _one_cup(scene: Scene) -> Scene:
    cups = sorted(o.name for o in scene.of_class("cup"))
    kept = [o for o in scene.objects if o.name != cups[1]]
    return Scene(tuple(replace(o, name="cup") if o.name == cups[0] else o for o in kept))


def test_stack_the_cups_with_one_cup_seen_is_refused_saying_what_was_not_seen(put_stack):
    scene = _one_cup(put_stack.scene)
    [short] = shortfalls("put the apple on the plate and stack the cups", scene)
    assert (short.cls, short.needed, short.seen) == ("cup", 2, 1)
    with RecordedServer([Reply(json.dumps({"goal": [["stacked(cup, cup)"]]}))]) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        out = planner.plan("put the apple on the plate and stack the cups", scene, (), put_stack.open_doors)
        assert srv.requests == []  # said before the model is asked
    assert isinstance(out, Refusal) and out.kind == "too_few"
    assert out.message().startswith("I won't do that: I see one cup; the command needs two (it says cups).")


def test_a_label_past_what_is_seen_is_a_clear_error_in_skill_mode(put_stack):
    scene = _one_cup(put_stack.scene)
    with RecordedServer([Reply('{"plan": []}')]) as srv:
        planner = make_planner(srv.backend(), mode="skills", shots=0)
        with pytest.raises(UnknownObjectError, match="I see one cup; the command needs two"):
            planner.plan("put cup2 on the plate", scene, (), put_stack.open_doors)
        assert srv.requests == []


def test_with_both_cups_seen_the_plan_goes_ahead(put_stack):
    answer = json.dumps({"goal": [["on(apple, plate)", "stacked(cup1, cup2)"]]})
    with RecordedServer([Reply(answer)]) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        out = planner.plan("put the apple on the plate and stack the cups", put_stack.scene, (), put_stack.open_doors)
    assert shortfalls("put the apple on the plate and stack the cups", put_stack.scene) == []
    assert isinstance(out, PlanResult)
