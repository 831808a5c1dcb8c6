"""``llmhrc plan`` and ``llmhrc plan-eval``: the LLM planner from the terminal."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.syntax import Syntax
from rich.table import Table

console = Console(stderr=True)
out_console = Console()

BaseUrl = Annotated[
    str | None,
    typer.Option(help="an OpenAI-compatible server, e.g. http://127.0.0.1:11434/v1 (env LLMHRC_LLM_BASE_URL); "
    "unset: the embedded local model"),
]  # fmt: skip
Model = Annotated[str | None, typer.Option(help="model name at that server (env LLMHRC_LLM_MODEL)")]
ApiKey = Annotated[str | None, typer.Option(help="API key (env LLMHRC_LLM_API_KEY)", show_default=False)]
Gguf = Annotated[Path | None, typer.Option(help="embedded model: your own GGUF file (env LLMHRC_LLM_GGUF)")]
Threads = Annotated[int, typer.Option(help="embedded model: CPU threads")]
Skills = Annotated[
    Path | None,
    typer.Option(help="learned skills the planner may use: a JSON list of declarations, or 'paper' for the "
    "paper's taught skills"),
]  # fmt: skip
Mode = Annotated[str, typer.Option(help="motions: the model writes motion calls; skills: it picks sub-task templates")]
GENERIC_SCENE_TASK = "put_stack"  # its scenes hold an apple, a plate, cups and every appliance
MaxTokens = Annotated[
    int | None,
    typer.Option(help="answer budget in tokens (default: what the plan schema's bounds need); longer = truncated"),
]


def _backend(base_url: str | None, model: str | None, api_key: str | None, gguf: Path | None, threads: int):
    from llmhrc.planner.backends import make_backend

    return make_backend(base_url, model, api_key, gguf=gguf, threads=threads)


def _skills(path: Path | None):
    from llmhrc.evaluation.planning import paper_skills
    from llmhrc.skills.learned import load_skill_declarations

    if path is None:
        return []
    try:
        return list(paper_skills()) if str(path) == "paper" else load_skill_declarations(path)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None


def _fail(e: Exception) -> typer.Exit:
    console.print(f"[red]error:[/] {e}")
    return typer.Exit(2)


def plan(
    command: Annotated[str, typer.Argument(help='what the robot should do, e.g. "warm up the apple"')],
    seed: Annotated[int, typer.Option(help="scene seed (the simulated kitchen the planner sees)")] = 0,
    task: Annotated[
        str | None, typer.Option(help="task whose scene and goal to use; default: the task with this command")
    ] = None,
    goal: Annotated[str | None, typer.Option(help='goal to check, e.g. "on(apple, plate) & powered(oven)"')] = None,
    answer: Annotated[str | None, typer.Option(help="the answer to a clarifying question, e.g. cup2")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object instead of tables")] = False,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    threads: Threads = 2,
    skills: Skills = None,
    max_tokens: MaxTokens = None,
    mode: Mode = "motions",
) -> None:
    """Plan COMMAND in a simulated scene: sub-tasks, the paper's Pythonic code, the feasibility verdict.

    Nothing moves: this only asks the planner. Exit code 0 = a feasible plan, 1 = a plan
    that fails the feasibility check or a question, 2 = no valid plan.
    """
    from llmhrc.core import LlmhrcError
    from llmhrc.core.goals import GoalSyntaxError, format_goal, parse_goal
    from llmhrc.planner.ambiguity import Clarification, with_choice
    from llmhrc.planner.code import to_code
    from llmhrc.planner.planner import Planner
    from llmhrc.planner.schema import plan_to_json
    from llmhrc.robot.sim.tasks import TASKS, instance
    from llmhrc.skills import library_with

    matched = next((t.id for t in TASKS.values() if t.command == command.strip().lower()), None)
    task_id = task or matched or GENERIC_SCENE_TASK
    if task_id not in TASKS:
        raise typer.BadParameter(f"unknown task {task_id!r}; choose one of: {', '.join(TASKS)}")
    inst = instance(task_id, seed)
    try:
        the_goal = parse_goal(goal) if goal else (inst.goal if task or matched else ())
    except GoalSyntaxError as e:
        raise typer.BadParameter(str(e)) from None
    learned = _skills(skills)
    try:
        with _backend(base_url, model, api_key, gguf, threads) as backend:
            planner = Planner(backend, learned, max_tokens=max_tokens, mode=mode)
            out = planner.plan(command, inst.scene, the_goal, inst.open_doors)
            if isinstance(out, Clarification) and answer:
                out = planner.plan(with_choice(command, out, answer), inst.scene, the_goal, inst.open_doors)
    except (LlmhrcError, ValueError) as e:
        if as_json:
            out_console.print_json(json.dumps({"command": command, "executable": False, "error": str(e)}))
        raise _fail(e) from None
    if isinstance(out, Clarification):
        if as_json:
            out_console.print_json(json.dumps({"command": command, "question": out.question, "choices": out.choices}))
        else:
            console.print(f"[yellow]?[/] {out.question} ({', '.join(out.choices)}) — answer with --answer NAME")
        raise typer.Exit(1)
    v = out.verdict
    if as_json:
        doc = {
            "command": out.command,
            "task": task_id,
            "seed": seed,
            "scene": inst.scene.names(),
            "goal": [str(p) for p in out.plan.goal],
            "plan": plan_to_json(out.plan, library_with(learned)),
            "code": to_code(out.plan),
            "executable": True,
            "feasible": v.feasible,
            "reason": v.reason,
            "attempts": out.attempts,
            "latency_s": round(out.latency_s, 3),
            "notes": list(out.notes),
        }
        out_console.print_json(json.dumps(doc))
    else:
        t = Table("sub-task", "motion calls", title=f"{out.command!r} on scene {seed} ({task_id})")
        for st in out.plan.subtasks:
            t.add_row(st.description, "\n".join(str(c) for c in st.calls))
        out_console.print(t)
        out_console.print(Syntax(to_code(out.plan), "python", theme="ansi_dark"))
        repaired = " after one repair" if out.attempts > 1 else ""
        console.print(f"valid plan{repaired} in {out.latency_s:.1f} s; goal: {format_goal(out.plan.goal)}")
        if v.feasible:
            console.print("[green]feasible[/]" + ("" if v.goal_checked else " (preconditions only: no goal known)"))
        else:
            console.print(f"[red]not feasible[/]: {v.reason}")
    raise typer.Exit(0 if v.feasible else 1)


def plan_eval(
    commands: Annotated[
        Path | None, typer.Option(help="JSON lines {command, seed, goal}; default: the shipped paper set")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the whole result as one JSON object")] = False,
    out: Annotated[Path | None, typer.Option(help="also write the JSON result to this file")] = None,
    limit: Annotated[int | None, typer.Option(help="only the first N commands")] = None,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    threads: Threads = 2,
    skills: Skills = None,
    max_tokens: MaxTokens = None,
    mode: Mode = "motions",
    examples: Annotated[
        Path | None, typer.Option(help="retrieval-augmented few-shot: a corpus file whose nearest commands are shown")
    ] = None,
    shots: Annotated[int, typer.Option(help="how many nearest examples to show")] = 3,
) -> None:
    """Plan every command of a set and score executability, feasibility and latency."""
    from llmhrc.cli import _progress
    from llmhrc.core import LlmhrcError
    from llmhrc.evaluation.planning import default_commands, evaluate_case, load_commands, summarise
    from llmhrc.planner.planner import Planner

    path = commands or default_commands()
    try:
        cases = load_commands(path)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    cases = cases[:limit] if limit else cases
    learned = _skills(skills)
    results = []
    try:
        with _backend(base_url, model, api_key, gguf, threads) as backend, _progress() as bar:
            planner = Planner(backend, learned, max_tokens=max_tokens, mode=mode)
            if examples is not None:
                from llmhrc.evaluation.baseline import RetrievalBaseline

                retrieval = RetrievalBaseline.from_file(examples)
                planner.examples = lambda cmd: retrieval.examples(cmd, shots, mode)
            job = bar.add_task("planning", total=len(cases))
            for case in cases:
                results.append(evaluate_case(planner, case))
                bar.advance(job)
            provider = getattr(backend, "model_name", None) or getattr(getattr(backend, "config", None), "model", "")
    except LlmhrcError as e:
        raise _fail(e) from None
    doc = summarise(results, commands=str(path), provider=str(provider), skills=[s.name for s in learned])
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
    if as_json:
        out_console.print_json(json.dumps(doc))
        return
    t = Table("task", "n", "executability", "feasibility", title=f"planner on {path.name} ({provider})")
    for task, s in doc["per_task"].items():
        t.add_row(task, str(s["n"]), f"{s['executability']:.0%}", f"{s['feasibility']:.0%}")
    t.add_row("all", str(doc["n"]), f"{doc['executability']:.0%}", f"{doc['feasibility']:.0%}", style="bold")
    out_console.print(t)
    console.print(f"latency median {doc['latency_median_s']:.1f} s, p90 {doc['latency_p90_s']:.1f} s")


planner_app = typer.Typer(
    help="Adapting the on-board planner: the command corpus and the no-LLM baseline.", no_args_is_help=True
)


def _corpus_dir() -> Path:
    from llmhrc.core.paths import data_home

    return data_home() / "corpus"


def shipped_heldout() -> Path:
    from importlib import resources

    return Path(str(resources.files("llmhrc.planner") / "data" / "corpus_heldout.jsonl"))


@planner_app.command("corpus")
def planner_corpus(
    out: Annotated[Path | None, typer.Option(help="folder for train.jsonl and heldout.jsonl")] = None,
    train: Annotated[int, typer.Option(help="training examples")] = 1500,
    heldout: Annotated[int, typer.Option(help="held-out examples (other phrasings, other scenes)")] = 200,
    seed: Annotated[int, typer.Option(help="generator seed")] = 0,
    ship: Annotated[bool, typer.Option(help="also write the held-out split into the package (no plans)")] = False,
) -> None:
    """Generate the command corpus: the paper's task families in many phrasings over random scenes."""
    from llmhrc.cli import _progress
    from llmhrc.evaluation.corpus import generate, write
    from llmhrc.evaluation.planning import paper_skills

    folder = out or _corpus_dir()
    learned = list(paper_skills())
    with _progress() as bar:
        counts = {}
        for name, n, held in (("train", train, False), ("heldout", heldout, True)):
            job = bar.add_task(name, total=n)

            def tick(examples, job=job):
                for e in examples:
                    bar.advance(job)
                    yield e

            examples = list(tick(generate(n, held, seed, learned)))
            counts[name] = write(folder / f"{name}.jsonl", iter(examples))
            if held and ship:
                write(shipped_heldout(), iter(examples), with_plan=False)
    console.print(f"wrote {counts['train']} training and {counts['heldout']} held-out examples to {folder}")


@planner_app.command("baseline")
def planner_baseline(
    train: Annotated[Path | None, typer.Option(help="training split (default: the corpus folder's)")] = None,
    heldout: Annotated[Path | None, typer.Option(help="held-out split (default: the shipped one)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[Path | None, typer.Option(help="also write the JSON result here")] = None,
) -> None:
    """Score the no-LLM baseline (nearest training command's skills + string rules) on the held-out split."""
    from llmhrc.evaluation.baseline import RetrievalBaseline, score_baseline

    train = train or _corpus_dir() / "train.jsonl"
    if not train.is_file():
        raise typer.BadParameter(f"{train} does not exist: run `llmhrc planner corpus` first")
    doc = score_baseline(RetrievalBaseline.from_file(train), heldout or shipped_heldout())
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
    if as_json:
        out_console.print_json(json.dumps(doc))
        return
    t = Table("family", "n", "exact", "feasible", title="no-LLM baseline on the held-out split")
    for fam, s in doc["per_family"].items():
        t.add_row(fam, str(s["n"]), f"{s['exact']:.0%}", f"{s['feasibility']:.0%}")
    t.add_row("all", str(doc["n"]), f"{doc['exact']:.0%}", f"{doc['feasibility']:.0%}", style="bold")
    out_console.print(t)
