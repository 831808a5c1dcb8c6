"""`llmhrc plan` and `llmhrc plan-eval` through the real CLI and a recorded OpenAI-compatible server."""

import json

import numpy as np
from typer.testing import CliRunner

from llmhrc.cli import app
from llmhrc.core import Plan
from llmhrc.evaluation.planning import CaseResult, default_commands, load_commands, summarise
from llmhrc.planner.backends import RecordedServer, Reply
from llmhrc.planner.schema import plan_to_json
from llmhrc.robot.sim.tasks import PAPER_TASKS, instance
from llmhrc.skills.templates import paper_plan

runner = CliRunner()
MOTIONS = ["--mode", "motions", "--shots", "0"]  # the recorded answers are motion-mode plans


def _paper_answer(task_id: str, seed: int = 0) -> str:
    inst = instance(task_id, seed)
    return json.dumps(plan_to_json(Plan(paper_plan(task_id, inst.scene).subtasks)))


def test_plan_prints_json_with_subtasks_code_and_a_feasible_verdict():
    with RecordedServer([Reply(_paper_answer("warm_up_apple", 2))]) as srv:
        res = runner.invoke(
            app,
            [
                "plan",
                "warm up the apple",
                "--seed",
                "2",
                "--json",
                "--base-url",
                srv.base_url,
                *MOTIONS,
            ],
        )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["executable"] and doc["feasible"], doc["reason"]
    assert [st["description"] for st in doc["plan"]["subtasks"]][-1] == "power on the microwave"
    assert "for sub_task in sub_tasks:" in doc["code"]
    assert "powered(microwave)" in doc["goal"]


def test_plan_reports_an_infeasible_plan_with_exit_code_1_and_the_reason():
    with RecordedServer([Reply(_paper_answer("open_oven"))]) as srv:
        res = runner.invoke(app, ["plan", "open the oven", "--json", "--base-url", srv.base_url, *MOTIONS])
    assert res.exit_code == 1
    doc = json.loads(res.stdout)
    assert doc["executable"] and not doc["feasible"] and "hinges at the bottom" in doc["reason"]


def test_plan_asks_for_an_ambiguous_object_and_plans_with_the_answer():
    res = runner.invoke(
        app,
        [
            "plan",
            "pick up the cup",
            "--json",
            "--base-url",
            "http://127.0.0.1:9/v1",
            "--mode",
            "motions",
            "--shots",
            "0",
        ],
    )
    assert res.exit_code == 1
    assert json.loads(res.stdout)["choices"][:2] == ["cup1", "cup2"]
    answer = json.dumps(
        {"subtasks": [{"description": "pick", "calls": [{"function": "move_to_position", "target": "cup2"}]}]}
    )
    with RecordedServer([Reply(answer)]) as srv:
        res = runner.invoke(
            app,
            [
                "plan",
                "pick up the cup",
                "--answer",
                "cup2",
                "--base-url",
                srv.base_url,
                *MOTIONS,
            ],
        )
    assert res.exit_code == 0, res.output
    assert srv.requests[0]["messages"][1]["content"] == "pick up cup2"


def test_plan_without_a_valid_answer_exits_2_with_the_reason():
    with RecordedServer([Reply("I cannot do that.")]) as srv:
        res = runner.invoke(app, ["plan", "open the microwave", "--base-url", srv.base_url, *MOTIONS])
    assert res.exit_code == 2 and "neither JSON" in res.output


def test_plan_eval_scores_executability_and_feasibility(tmp_path):
    commands = tmp_path / "cmds.jsonl"
    commands.write_text(
        "\n".join(
            json.dumps(d)
            for d in (
                {"command": "warm up the apple", "seed": 1, "goal": "warm_up_apple"},
                {"command": "open the oven", "seed": 1, "goal": "open_oven"},
                {"command": "pick up the cup", "seed": 1, "goal": "ask", "task": "put_stack"},
                {
                    "command": "open the microwave",
                    "seed": 1,
                    "goal": ["door_open(microwave)"],
                    "task": "open_microwave",
                },
            )
        )
    )
    replies = [Reply(_paper_answer("warm_up_apple", 1)), Reply(_paper_answer("open_oven", 1)), Reply("nonsense")]
    with RecordedServer(replies) as srv:
        res = runner.invoke(
            app,
            [
                "plan-eval",
                "--commands",
                str(commands),
                "--json",
                "--base-url",
                srv.base_url,
                *MOTIONS,
            ],
        )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["n"] == 4
    assert doc["executability"] == 0.75  # the last answer never parses
    assert doc["feasibility"] == 0.5  # warm-up and the question; the oven needs HRC
    assert [r["asked"] for r in doc["results"]] == [False, False, True, False]
    assert doc["latency_median_s"] >= 0 and doc["latency_p90_s"] >= doc["latency_median_s"]


def test_the_shipped_command_set_covers_the_papers_seven_tasks_in_several_phrasings():
    cases = load_commands(default_commands())
    per_task = {}
    for c in cases:
        per_task.setdefault(c.task if c.goal is not None else "ask", []).append(c.command)
    paper = set(PAPER_TASKS)
    assert paper <= set(per_task)
    assert all(len(set(per_task[t])) >= 3 for t in paper)
    assert len(per_task["ask"]) >= 2


def test_summarise_computes_the_fractions_and_the_p90():
    rows = [
        CaseResult("c", 0, "t", "g", e, f, lat) for e, f, lat in [(1, 1, 1.0), (1, 0, 2.0), (0, 0, 3.0), (1, 1, 10.0)]
    ]
    s = summarise(rows)
    assert s["executability"] == 0.75 and s["feasibility"] == 0.5
    assert s["latency_median_s"] == 2.5 and s["latency_p90_s"] == 10.0


def test_the_shipped_sets_goals_are_reachable_by_the_papers_own_plans():
    """With the paper's sequences as the model's answers, zero-shot commands are feasible and HRC ones are not."""
    from llmhrc.evaluation.planning import evaluate
    from llmhrc.planner.planner import Planner
    from llmhrc.robot.sim.tasks import TASKS

    cases = [c for c in load_commands(default_commands()) if c.goal == ()]
    replies = [Reply(_paper_answer(c.task, c.seed)) for c in cases]
    with RecordedServer(replies) as srv:
        results = evaluate(Planner(srv.backend()), cases)
    for case, r in zip(cases, results):
        assert r.executable, r.reason
        assert r.feasible is not TASKS[case.task].needs_hrc, (case.command, r.reason)


def test_plan_uses_the_taught_skills_of_a_dmp_library_by_their_exact_names(tmp_path):
    from llmhrc.core import Pose
    from llmhrc.core.goals import parse_goal
    from llmhrc.dmp import CartesianDMP, PoseTrajectory
    from llmhrc.skills.dmp_library import DMPLibrary, StoredSkill

    t = np.linspace(0.0, 1.0, 60)
    pos = np.stack([0.5 + 0.2 * t, 0.0 * t, 0.8 - 0.1 * t], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (60, 1))
    demo = PoseTrajectory(t, pos, quat, np.full(60, 0.02))
    dmp = CartesianDMP().fit(t, pos, quat, demo.gripper)
    frame = Pose((1.4, 0.3, 0.45), (1.0, 0.0, 0.0, 0.0))
    names = {"open_oven_handle": ((), True), "open_oven_handle_ex": (parse_goal("door_open(oven)"), False)}
    with DMPLibrary.open(tmp_path / "kitchen.sqlite") as lib:
        for name, (effects, grasps) in names.items():
            lib.save(StoredSkill(name=name, description=f"taught {name}", target="oven_handle", dmp=dmp, demo=demo,
                                 frame=frame, effects=effects, grasps=grasps, subtask="open the oven"))  # fmt: skip
    answer = json.dumps({"goal": [["door_open(oven)"]]})  # the default goal mode; the search uses the taught skills
    with RecordedServer([Reply(answer)]) as srv:
        res = runner.invoke(app, ["plan", "open the oven", "--json", "--base-url", srv.base_url, "--shots", "0",
                                  "--library", str(tmp_path / "kitchen.sqlite")])  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["feasible"] and "dmp_publish(open_oven_handle)" in doc["code"]
    assert "dmp_publish(open_oven_handle_ex)" in doc["code"]
    missing = runner.invoke(app, ["plan", "open the oven", "--library", str(tmp_path / "none.sqlite")])
    assert missing.exit_code == 2 and "teach a skill first" in missing.output
