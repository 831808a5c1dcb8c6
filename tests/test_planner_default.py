"""The embedded default planner — SmolLM2 + the shipped LoRA adapter, goal mode, zero-shot prompts.

These run the real model through llama-server; the commands are from the shipped held-out
split (phrasings and scenes the adapter never saw in training).
"""

import json

import pytest

from llmhrc.cli.planner import shipped_heldout
from llmhrc.evaluation.planning import evaluate_case, load_commands
from llmhrc.planner.ambiguity import Clarification, with_choice
from llmhrc.planner.backends import EmbeddedBackend, EmbeddedConfig
from llmhrc.planner.backends.embedded import shipped_adapter
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.planner import PlanResult
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills.learned import LearnedSkill, load_skill_declarations

HELD_OUT = [  # a composition with a start state, a new family, a paper family with a taught skill
    ("remove the red apple from the microwave and close the microwave", 235357),
    ("place the red apple alongside the bowl", 253603),
    ("bake the apple for me", 267588),
]


@pytest.fixture(scope="module")
def backend():
    with EmbeddedBackend(EmbeddedConfig(threads=2)) as b:
        yield b


@pytest.fixture(scope="module")
def planner(backend):
    return make_planner(backend)


def test_the_default_serves_the_shipped_adapter_with_zero_shot_prompts(backend, planner):
    assert shipped_adapter().is_file() and shipped_adapter().stat().st_size < 50e6
    assert backend.server.lora == shipped_adapter()
    assert backend.model_name.endswith("+ planner-lora.gguf")
    assert planner.mode == "goal" and planner.examples is None
    assert planner.second_look is not None  # a refusal or a doubtful goal is looked at again with examples


def test_three_held_out_commands_plan_correctly(planner):
    cases = {(c.command, c.seed): c for c in load_commands(shipped_heldout())}
    rows = {(r["command"], r["seed"]): r for r in map(json.loads, shipped_heldout().read_text().splitlines())}
    for key in HELD_OUT:
        result = evaluate_case(planner, cases[key])
        assert result.executable and result.feasible, (key, result.reason, result.calls)
        assert result.goal_correct, (key, result.understood)
        assert {str(p) for p in cases[key].goal} == set(rows[key]["goal"])


def test_the_ambiguity_question_and_ordinal_labels_with_the_embedded_model(planner):
    inst = instance("put_stack", 0)  # three cups
    out = planner.plan("put the cup on the plate", inst.scene, ())
    assert isinstance(out, Clarification) and out.choices == ("cup1", "cup2", "cup3")
    chosen = planner.plan(with_choice("put the cup on the plate", out, "cup3"), inst.scene, ())
    assert isinstance(chosen, PlanResult) and "move_to_position(cup3)" in map(str, chosen.plan.calls())
    middle = planner.plan("put the middle cup on the plate", inst.scene, ())
    assert isinstance(middle, PlanResult)
    assert [str(c) for c in middle.plan.calls()][1:3] == ["move_to_position(cup2)", "gripper_control(close)"]


def test_a_skill_registered_in_a_temporary_library_is_used_by_its_exact_name(planner, tmp_path):
    taught = tmp_path / "skills.json"
    skill = {
        "name": "open_microwave_handle",
        "description": "pull the microwave door open by its handle",
        "target": "microwave_handle",
        "effects": ["door_open(microwave)"],
        "grasps": False,
    }
    taught.write_text(json.dumps([skill]))
    learned = load_skill_declarations(taught)
    inst = instance("open_microwave", 0)
    with_skill = make_planner(planner.backend, learned)
    out = with_skill.plan("open the microwave door", inst.scene, inst.goal, inst.open_doors)
    assert isinstance(out, PlanResult) and out.verdict.feasible, out.verdict.reason
    assert "dmp_publish(open_microwave_handle)" in [str(c) for c in out.plan.calls()]
    assert "base_cycle_move" not in to_names(out)  # the taught skill replaced the basic sequence


def to_names(out: PlanResult) -> list[str]:
    return [c.name for c in out.plan.calls()]


def test_a_skill_only_callable_by_name_is_called_when_the_command_says_its_action(planner):
    wipe = LearnedSkill("wipe_plate", "wipe the plate with the sponge", "plate")
    inst = instance("put_stack", 0)
    with_skill = make_planner(planner.backend, [wipe], mode="skills")  # a skill with no declared effect: no goal
    out = with_skill.plan("wipe the plate", inst.scene, ())
    assert isinstance(out, PlanResult) and "dmp_publish(wipe_plate)" in [str(c) for c in out.plan.calls()]
    other = with_skill.plan("put the apple on the plate", inst.scene, ())
    assert isinstance(other, PlanResult) and "dmp_publish" not in to_names(other)
