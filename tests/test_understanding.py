"""The understood goal: the model states what a command asks for (or refuses), the search plans it.

The model here is a recorded OpenAI-compatible server over real HTTP; the search, the feasibility
check and the MiniLM confirmation are real.
"""

import json

import pytest

from llmhrc.core.goals import final_goal, goal_words, parse_goal, parse_stages, stages_words
from llmhrc.planner.ambiguity import Clarification
from llmhrc.planner.backends import RecordedServer, Reply
from llmhrc.planner.code import PlanParseError
from llmhrc.planner.confirm import (
    CONFIRM,
    SIMILARITY_MIN,
    YES,
    gist,
    similarity,
    unasked_power,
    unheeded_places,
    unknown_actions,
    unknown_nouns,
    unsaid_objects,
)
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.planner import PlanResult
from llmhrc.planner.understanding import Refusal, Understood, facts, read_understanding, understanding_schema
from llmhrc.planner.validate import PlanRejectedError
from llmhrc.robot.sim.tasks import instance


@pytest.fixture(scope="module")
def kitchen():
    return instance("warm_up_apple", 3)


def _goal(*stages):
    return json.dumps({"goal": [list(s) for s in stages]})


def _plan(srv, command, kitchen, **kw):
    planner = make_planner(srv.backend(), mode="goal", shots=0)
    return planner.plan(command, kitchen.scene, (), kitchen.open_doors, **kw)


def test_a_composition_is_understood_in_stages_and_planned_whole(kitchen):
    answer = _goal(["inside(apple, microwave)"], ["door_closed(microwave)"])
    with RecordedServer([Reply(answer)]) as srv:
        out = _plan(srv, "put the apple in the microwave and shut the door", kitchen)
        sent = srv.requests[0]
    assert isinstance(out, PlanResult)
    assert out.understood.words() == "first the apple in the microwave, then the microwave's door closed"
    assert [st.description for st in out.plan.subtasks] == [
        "open the microwave",
        "put the apple into the microwave",
        "close the microwave",
    ]
    assert out.verdict.feasible and out.plan.goal == parse_goal("inside(apple, microwave) & door_closed(microwave)")
    # the schema sent restricts every fact to this scene's objects
    schema = json.dumps(sent["response_format"])
    assert "inside(apple, microwave)" in schema and "bowl" not in schema


def test_a_refusal_names_its_reason_and_what_the_robot_can_do_instead(kitchen):
    with RecordedServer([Reply(json.dumps({"refuse": "no_skill", "about": "cut"}))]) as srv:
        out = _plan(srv, "cut the apple in half", kitchen)
    assert isinstance(out, Refusal) and out.kind == "no_skill"
    assert "no skill of this robot does 'cut'" in out.message()
    assert any("hand an object to the person" in a for a in out.alternatives)


def test_a_goal_about_nothing_the_command_names_is_asked_about_not_run(kitchen):
    roast = _goal(["inside(apple, oven)", "door_closed(oven)", "powered(oven)"])
    with RecordedServer([Reply(roast)]) as srv:
        out = _plan(srv, "sing me a song", kitchen)
        assert isinstance(out, Clarification) and out.cls == CONFIRM and out.choices == (YES, "no")
        assert out.question.startswith("Did you mean: the apple in the oven")
        # confirmed, the same goal is planned without asking the model again
        again = _plan(srv, "sing me a song", kitchen, understood=out.understood)
        assert len(srv.requests) == 1
    assert isinstance(again, PlanResult) and again.teach  # the oven's door: taught first


def test_a_thing_the_kitchen_does_not_hold_is_asked_about(kitchen):
    with RecordedServer([Reply(_goal(["inside(apple, microwave)"]))]) as srv:
        out = _plan(srv, "put the apple in the dishwasher", kitchen)
    assert isinstance(out, Clarification) and "dishwasher" in out.question


def test_a_verb_no_skill_does_is_asked_about_even_when_the_model_plans_it(kitchen):
    with RecordedServer([Reply(_goal(["holding(apple)"]))]) as srv:
        out = _plan(srv, "break the apple", kitchen)
    assert isinstance(out, Clarification) and out.cls == CONFIRM
    assert "asks to break, which none of my skills does" in out.question
    # what the robot does, in people's words, and a taught skill's action, are not doubted
    scene = kitchen.scene
    assert unknown_actions("please carry the apple to the plate, then could you shut the microwave", scene) == []
    assert unknown_actions("I want the apple on the plate", scene) == []
    assert unknown_actions("wipe the plate", scene) == ["wipe"]
    assert unknown_actions("wipe the plate", scene, taught=["wipe"]) == []
    # a clause of politeness names no action; plural nouns and counts name what is there
    assert unknown_actions("I'd like the apple, please", scene) == []
    assert unknown_actions("stand the apple next to the cup, then run the microwave for me", scene) == []
    assert unknown_nouns("stack up the glasses", scene) == [] and unknown_nouns("stack the two cups", scene) == []
    assert unknown_nouns("put the apple in the dishwashers", scene) == ["dishwashers"]


def test_after_that_is_a_clause_not_a_thing_to_ask_about(kitchen):
    # "after that can you put …": "can" follows "that" as a clause's verb; "that can" names a can
    scene = kitchen.scene
    assert unknown_nouns("put the apple on the plate, after that can you hand me cup1", scene) == []
    assert unknown_nouns("move the apple to the plate, after that give it to me", scene) == []
    assert unknown_nouns("put that can in the microwave", scene) == ["can"]


def test_a_known_class_absent_from_the_scene_is_refused_before_the_model_is_asked(kitchen):
    with RecordedServer([Reply(_goal(["on(apple, plate)"]))]) as srv:
        out = _plan(srv, "put the apple in the bowl", kitchen)
        assert srv.requests == []
    assert isinstance(out, Refusal) and out.kind == "no_object" and "there is no bowl here" in out.message()


def test_turn_off_with_the_knob_already_off_does_nothing_and_says_so(kitchen):
    with RecordedServer([Reply(_goal(["off(microwave)"]))]) as srv:
        out = _plan(srv, "turn off the microwave", kitchen)
        on = _plan(srv, "turn off the microwave", kitchen, facts=parse_goal("powered(microwave)"))
    assert isinstance(out, Refusal) and out.kind == "already_done"
    assert out.message() == "Nothing to do: that holds already: the microwave switched off."
    assert isinstance(on, PlanResult) and [st.description for st in on.plan.subtasks] == ["switch off the microwave"]


def test_a_malformed_answer_gets_one_repair_round(kitchen):
    replies = [Reply('{"goal": [["inside(apple, fridge)"]]}'), Reply(_goal(["given(apple)"]))]
    with RecordedServer(replies) as srv:
        out = _plan(srv, "hand me the apple", kitchen)
        repair = srv.requests[1]["messages"][-1]["content"]
    assert "inside(apple, fridge) cannot be a goal in this scene" in repair
    assert isinstance(out, PlanResult) and out.attempts == 2
    assert [st.description for st in out.plan.subtasks] == ["hand the apple to the person"]


def test_answers_that_cannot_be_a_goal_are_refused_with_the_reason(kitchen):
    scene = kitchen.scene
    with pytest.raises(PlanParseError, match="cannot both hold"):
        read_understanding({"goal": [["door_open(microwave)", "door_closed(microwave)"]]}, scene)
    with pytest.raises(PlanParseError, match="at most 4 stages"):
        read_understanding({"goal": [["powered(oven)"]] * 5}, scene)
    with pytest.raises(PlanParseError, match="refuse must be one of"):
        read_understanding({"refuse": "because"}, scene)
    assert {"holding(apple)", "off(oven)", "beside(apple, plate)"} <= set(facts(scene))
    assert understanding_schema(scene)["anyOf"][1]["properties"]["refuse"]["enum"] == [
        "not_a_request",
        "no_skill",
        "no_object",
    ]


def test_stages_read_in_words_and_the_end_state_keeps_what_no_later_stage_replaces():
    stages = parse_stages([["on(apple, plate)", "door_open(oven)"], ["inside(apple, bowl)"]])
    assert final_goal(stages) == parse_goal("door_open(oven) & inside(apple, bowl)")
    assert stages_words(stages) == "first the apple on the plate, the oven's door open, then the apple in the bowl"
    assert goal_words(parse_goal("inside(apple, microwave) & door_closed(microwave) & powered(microwave)")) == (
        "the apple in the microwave, its door closed, it switched on"
    )


def test_a_remote_models_own_plan_is_checked_against_the_goal_it_states(kitchen):
    from llmhrc.core import Plan
    from llmhrc.planner.schema import plan_to_json
    from llmhrc.skills.templates import SkillCall, expand

    put = plan_to_json(Plan(expand([SkillCall("put", ("apple", "microwave"))], (), kitchen.scene).subtasks))
    opened = plan_to_json(
        Plan(expand([SkillCall("open", ("microwave",)), SkillCall("put", ("apple", "microwave"))]).subtasks)
    )
    goal = [["inside(apple, microwave)"]]
    wrong = Reply(json.dumps({**put, "goal": goal}))  # reaches into the closed microwave
    with RecordedServer([wrong, Reply(json.dumps({**opened, "goal": goal}))]) as srv:
        planner = make_planner(srv.backend(), mode="motions", shots=0)
        out = planner.plan("put the apple in the microwave", kitchen.scene, (), kitchen.open_doors)
        repair = srv.requests[1]["messages"][-1]["content"]
    assert "does not reach the goal it states" in repair and "door is closed" in repair
    assert out.attempts == 2 and out.understood.goal == parse_goal("inside(apple, microwave)")
    assert out.plan.goal == out.understood.goal and out.verdict.feasible
    with RecordedServer([wrong]) as srv:
        planner = make_planner(srv.backend(), mode="motions", shots=0)
        with pytest.raises(PlanRejectedError, match="does not reach the goal it states"):
            planner.plan("put the apple in the microwave", kitchen.scene, (), kitchen.open_doors)


def test_clearing_the_table_reads_as_the_command_and_is_planned_without_asking():
    table = instance("clean_table", 0)
    targets = ["bottle1", "bottle2", "cup"]
    assert sorted(o.name for o in table.scene.objects if o.cls in ("cup", "bottle")) == targets
    stage = [f"inside({o}, storage_box)" for o in targets]
    understood = Understood(parse_stages([stage]))
    # the objects alone read far from "clean the table"; said as the table cleared, they do not
    assert similarity("clean the table", understood.words()) < SIMILARITY_MIN
    assert similarity("clean the table", gist(understood, table.scene)) >= SIMILARITY_MIN
    assert gist(Understood(parse_stages([stage[:2]])), table.scene) == stages_words(parse_stages([stage[:2]]))
    with RecordedServer([Reply(_goal(stage))]) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        out = planner.plan("clean the table", table.scene, (), table.open_doors)
    assert isinstance(out, PlanResult) and len(out.plan.subtasks) == 3


def test_a_refusal_gets_a_second_look_with_solved_examples_and_a_plan_needs_none(kitchen):
    from llmhrc.planner.planner import Planner

    shown = [("put the fruit on the dish", _goal(["on(apple, plate)"]))]
    refusal = json.dumps({"refuse": "no_object", "about": "fruit"})
    with RecordedServer([Reply(refusal), Reply(_goal(["on(apple, plate)"]))]) as srv:
        planner = Planner(srv.backend(), mode="goal", second_look=lambda command: shown)
        out = planner.plan("move the apple onto the plate", kitchen.scene, (), kitchen.open_doors)
        assert isinstance(out, PlanResult) and out.understood.predicates() == "on(apple, plate)"
        assert len(srv.requests) == 2
        first, second = (r["messages"] for r in srv.requests)
        assert len(first) == 2 and [m["content"] for m in second[1:3]] == list(shown[0])  # the example turns
    with RecordedServer([Reply(_goal(["on(apple, plate)"]))]) as srv:
        planner = Planner(srv.backend(), mode="goal", second_look=lambda command: shown)
        assert isinstance(planner.plan("put the apple on the plate", kitchen.scene, ()), PlanResult)
        assert len(srv.requests) == 1  # a plausible plan is not asked again
    with RecordedServer([Reply(json.dumps({"refuse": "not_a_request", "about": ""}))]) as srv:
        planner = Planner(srv.backend(), mode="goal", second_look=lambda command: shown)
        out = planner.plan("tell me a joke", kitchen.scene, ())
        assert isinstance(out, Refusal) and out.kind == "not_a_request" and len(srv.requests) == 2
    clash = _goal(["inside(apple, microwave)", "holding(apple)"])  # invalid, and again after the repair
    with RecordedServer([Reply(json.dumps({"refuse": "no_skill", "about": "slice"})), Reply(clash)]) as srv:
        planner = Planner(srv.backend(), mode="goal", second_look=lambda command: shown)
        out = planner.plan("slice the apple in half", kitchen.scene, ())
        assert isinstance(out, Refusal) and out.about == "slice" and len(srv.requests) == 3  # the first stands


def test_a_goal_that_puts_things_where_the_command_does_not_say_is_asked_about(kitchen):
    scene = kitchen.scene
    plate = Understood((parse_goal("on(apple, plate)"),))
    assert unsaid_objects("place the apple on the table", plate) == ["plate"]
    assert unsaid_objects("put the fruit on the dish", plate) == []
    warm = Understood((parse_goal("inside(apple, microwave) & door_closed(microwave) & powered(microwave)"),))
    assert unsaid_objects("warm up the apple", warm) == []  # "warm" says where
    assert unsaid_objects("cook the apple", warm) == ["microwave"]  # cooking is the oven's
    beside = Understood((parse_goal("beside(cup3, cup1)"),))
    assert unsaid_objects("set down cup3", beside) == ["cup1"]
    assert unsaid_objects("put cup3 next to cup1", beside) == []
    on_cup = Understood((parse_goal("stacked(cup1, cup3)"),))
    assert unsaid_objects("place cup1 on the table", on_cup) == ["cup3"]  # "the table" is not everything on it
    boxed = Understood((parse_goal("inside(cup1, storage_box) & inside(bottle, storage_box)"),))
    assert unsaid_objects("clean the table", boxed) == []
    stack = Understood((parse_goal("stacked(cup1, cup2)"),))
    assert unsaid_objects("stack the cups", stack) == [] and unsaid_objects("put one cup on the other", stack) == []
    with RecordedServer([Reply(_goal(["on(apple, plate)"]))]) as srv:
        out = make_planner(srv.backend(), mode="goal", shots=0, second_look=False).plan(
            "place the apple on the table", scene, (), kitchen.open_doors
        )
    assert isinstance(out, Clarification) and out.cls == CONFIRM
    assert "does not name the plate" in out.question


def test_no_valid_goal_for_an_action_no_skill_does_is_a_refusal_that_names_the_action(kitchen):
    bad = Reply(_goal(["inside(apple, microwave)", "holding(apple)"]))  # cannot both hold, twice
    with RecordedServer([bad, bad]) as srv:
        out = make_planner(srv.backend(), mode="goal", shots=0, second_look=False).plan(
            "slice the apple in half", kitchen.scene, (), kitchen.open_doors
        )
    assert isinstance(out, Refusal) and out.kind == "no_skill" and "'slice'" in out.message()
    with RecordedServer([bad, bad]) as srv, pytest.raises(PlanRejectedError):
        make_planner(srv.backend(), mode="goal", shots=0, second_look=False).plan(
            "put the apple in the microwave", kitchen.scene, (), kitchen.open_doors
        )


def test_heat_asked_for_and_nothing_switched_on_or_the_reverse_is_asked_about():
    warm = Understood((parse_goal("inside(apple, microwave) & door_closed(microwave) & powered(microwave)"),))
    inside = Understood((parse_goal("inside(apple, microwave)"),))
    assert unasked_power("heat the apple up in the microwave", inside) == (
        "the command asks to heat, but the goal switches nothing on"
    )
    assert unasked_power("put the apple in the microwave", warm) == (
        "the goal switches the microwave on, which the command does not ask for"
    )
    assert unasked_power("warm up the apple", warm) is None
    assert unasked_power("microwave the apple", warm) is None
    assert unasked_power("put the apple in the microwave, close it and turn it on", warm) is None
    assert unasked_power("put the apple in the microwave", inside) is None


def test_a_destination_the_goal_leaves_out_is_asked_about():
    down = Understood((parse_goal("on_table(cup2)"),))
    assert unheeded_places("drop cup2 into bowl", down) == ["bowl"]
    assert unheeded_places("remove cup2 from inside the storage_box", down) == []  # a source, not a destination
    assert unheeded_places("put cup2 on the plate", Understood((parse_goal("on(cup2, plate)"),))) == []


def test_a_plural_puts_every_object_of_its_class_where_the_goal_puts_one():
    table = instance("clean_table", 0)
    one_bottle = _goal(["inside(cup, storage_box)", "inside(bottle2, storage_box)"])
    with RecordedServer([Reply(one_bottle)]) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        out = planner.plan("put the cup and the bottles in the storage box", table.scene, (), table.open_doors)
        assert isinstance(out, PlanResult)
        assert set(map(str, out.understood.goal)) == {
            "inside(cup, storage_box)",
            "inside(bottle1, storage_box)",
            "inside(bottle2, storage_box)",
        }
        assert len(out.plan.subtasks) == 3 and out.verdict.feasible
        # one bottle named: the goal stays as the model read it
        out = planner.plan("put the cup and bottle2 in the storage box", table.scene, (), table.open_doors)
        assert isinstance(out, PlanResult) and "bottle1" not in str(out.understood.goal)


def test_a_plural_adds_no_fact_two_objects_cannot_share():
    from llmhrc.planner.plurals import complete_plurals

    scene = instance("put_stack", 0).scene
    assert len(scene.of_class("cup")) == 3  # cup3 is left out of each goal below
    stacked = parse_stages([["stacked(cup1, cup2)"]])
    assert complete_plurals("stack the cups", stacked, scene) == stacked
    held = parse_stages([["holding(cup1)"]])
    assert complete_plurals("pick up the cups", held, scene) == held
