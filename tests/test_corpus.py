"""The planner corpus: feasible targets, a split disjoint in phrasing and scene, and the no-LLM baseline."""

import json

import pytest

from llmhrc.cli.planner import shipped_heldout
from llmhrc.core.catalog import NOUNS
from llmhrc.core.goals import parse_goal
from llmhrc.evaluation.baseline import RetrievalBaseline
from llmhrc.evaluation.corpus import HELDOUT_SEEDS, TRAIN_SEEDS, generate, templates_of, write
from llmhrc.evaluation.planning import load_commands
from llmhrc.evaluation.refusals import mixed
from llmhrc.planner.ambiguity import mentioned
from llmhrc.planner.confirm import unasked_power, unheeded_places, unsaid_objects
from llmhrc.planner.examples import ExampleBank, parse_skill_call, shipped_examples
from llmhrc.planner.feasibility import check
from llmhrc.planner.schema import plan_from_json
from llmhrc.planner.understanding import Understood
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills import library_with
from llmhrc.skills.learned import load_skill_declarations
from llmhrc.skills.paper import paper_skills_file
from llmhrc.skills.templates import SkillCall, expand

LEARNED = load_skill_declarations(paper_skills_file())


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("corpus")
    write(folder / "train.jsonl", generate(300, False, 0, LEARNED))
    write(folder / "heldout.jsonl", generate(60, True, 0, LEARNED))
    return folder


def _rows(path):
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def test_every_target_plan_passes_the_feasibility_checker(corpus):
    for row in _rows(corpus / "train.jsonl") + _rows(corpus / "heldout.jsonl"):
        inst = instance(row["task"], row["seed"])
        plan = plan_from_json(row["plan"], library_with(LEARNED))
        start = parse_goal(row["start"])
        v = check(plan, inst.scene, parse_goal(row["goal"]), open_doors=inst.open_doors, learned=LEARNED, facts=start)
        assert v.feasible, (row["command"], v.reason)
        calls = [parse_skill_call(s) for s in row["skills"]]
        assert expand(calls, LEARNED if row["learned"] else (), inst.scene).subtasks == plan.subtasks


def test_the_split_shares_no_phrasing_template_and_no_scene(corpus):
    assert not templates_of(corpus / "train.jsonl") & templates_of(corpus / "heldout.jsonl")
    assert all(r["seed"] in TRAIN_SEEDS for r in _rows(corpus / "train.jsonl"))
    assert all(r["seed"] in HELDOUT_SEEDS for r in _rows(corpus / "heldout.jsonl"))
    assert not templates_of(corpus / "train.jsonl") & templates_of(shipped_heldout())


def test_the_shipped_training_split_is_what_the_generator_makes_and_shares_no_template_with_the_heldout():
    shipped = _rows(shipped_examples())
    refusals = sum(1 for r in shipped if r.get("refusal"))
    again = [e.command for e in mixed(len(shipped) - refusals, refusals, False, 0, LEARNED)]
    assert [r["command"] for r in shipped] == again and len(shipped) - refusals >= 1500 and refusals >= 500
    assert not templates_of(shipped_examples()) & templates_of(shipped_heldout())


def test_the_shipped_heldout_split_is_what_the_generator_makes_and_plan_eval_reads_it():
    shipped = _rows(shipped_heldout())
    again = [e.command for e in mixed(len(shipped), 0, True, 0, LEARNED)]
    assert [r["command"] for r in shipped] == again
    cases = load_commands(shipped_heldout())
    assert len(cases) == len(shipped) >= 200 and all(c.goal for c in cases)
    assert any(c.learned for c in cases)  # roast / oven / cabinet commands plan with the taught skills


def test_commands_use_synonyms_and_position_words(corpus):
    rows = _rows(corpus / "train.jsonl")
    text = " ".join(r["command"] for r in rows)
    assert "fruit" in text and "mug" in text and "dish" in text
    moved = [r for r in rows if r["command"] != r["resolved"]]
    synonyms = [w for words in NOUNS.values() for w in words[1:]]
    said = ("left", "right", "middle", "first", "second", "last", *synonyms)
    assert moved and all(any(w in r["command"] for w in said) for r in moved)
    assert not any(f" {w} " in f" {r['resolved']} " for r in rows for w in ("mug", "fruit", "dish", "storage bin"))


def test_the_baseline_reuses_the_nearest_commands_skills_with_this_commands_objects(corpus):
    base = RetrievalBaseline.from_file(corpus / "train.jsonl")
    warm = instance("warm_up_apple", 5).scene
    # the baseline, like the model, reads grounded commands ("the fruit" → "the apple")
    assert base.plan("please heat up the apple in the microwave", warm) == [SkillCall("warm_up", ("apple",))]
    stack = instance("put_stack", 5).scene
    assert base.plan("put cup2 on top of cup1", stack) == [SkillCall("put", ("cup2", "cup1"))]


def test_mentioned_objects_come_in_spoken_order_and_the_longest_phrase_wins():
    scene = instance("warm_up_apple", 0).scene
    assert mentioned("put the fruit in the microwave oven", scene) == ["apple", "microwave"]


def test_the_baseline_command_scores_exact_match_and_feasibility(corpus):
    from typer.testing import CliRunner

    from llmhrc.cli import app

    res = CliRunner().invoke(
        app,
        [
            "planner",
            "baseline",
            "--train",
            str(corpus / "train.jsonl"),
            "--heldout",
            str(corpus / "heldout.jsonl"),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["n"] == 60 and 0.4 < doc["exact"] <= doc["feasibility"]  # an exact plan is a feasible one
    assert sum(r["exact"] for r in doc["results"]) == round(doc["exact"] * 60)


def test_few_shot_examples_come_from_the_nearest_training_commands_in_either_answer_format(corpus):
    bank = ExampleBank.from_file(corpus / "train.jsonl", "trigram")
    shots = bank.examples("heat up the apple in the microwave", k=3, mode="skills")
    assert len(shots) == 3 and all(json.loads(a)["skills"] for _, a in shots)
    (_cmd, answer), *_ = bank.examples("heat up the apple in the microwave", k=1, mode="motions")
    assert json.loads(answer)["subtasks"][0]["calls"][0]["function"] == "move_to_position"


def test_minilm_retrieval_finds_paraphrases_that_share_few_letters(corpus):
    bank = ExampleBank.from_file(corpus / "train.jsonl", "minilm")
    (i,) = bank.nearest("heat up the apple", k=1)
    assert [c.name for c in bank.skills[i]] == ["warm_up"], bank.commands[i]
    (i,) = bank.nearest("tidy everything away", k=1)
    assert [c.name for c in bank.skills[i]] == ["clean_table"], bank.commands[i]


def test_a_malformed_example_file_names_its_bad_line(tmp_path):
    bad = tmp_path / "train.jsonl"
    bad.write_text(
        '{"resolved": "put cup on plate", "skills": ["put(cup, plate)"], "task": "put_stack", "seed": 1}\n{oops\n'
    )
    with pytest.raises(ValueError, match=r"train.jsonl line 2 is not valid JSON"):
        ExampleBank.from_file(bad, "trigram")
    with pytest.raises(FileNotFoundError, match="llmhrc planner corpus"):
        ExampleBank.from_file(tmp_path / "missing.jsonl")


def test_no_reference_goal_puts_things_or_heat_where_its_command_does_not_say():
    # the confirmation's unsaid_objects and unasked_power rules must not doubt what the corpus means
    rows = _rows(shipped_examples()) + _rows(shipped_heldout())
    doubted = [
        r["command"]
        for r in rows
        if r.get("goal") and not r.get("refusal")
        and _doubted(r["resolved"], Understood(tuple(parse_goal(s) for s in r["stages"] or [r["goal"]])))
    ]  # fmt: skip
    assert len(rows) > 2000 and doubted == []


def _doubted(command, understood):
    return (
        unsaid_objects(command, understood)
        or unasked_power(command, understood)
        or (unheeded_places(command, understood))
    )
