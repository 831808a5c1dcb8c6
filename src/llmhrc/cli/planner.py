"""``llmhrc plan`` and ``llmhrc plan-eval``: the LLM planner from the terminal."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.syntax import Syntax
from rich.table import Table

from llmhrc.cli.common import (
    COUNT_MAX,
    SEED_MAX,
    SHOTS_MAX,
    ApiKey,
    BaseUrl,
    Examples,
    Gguf,
    Lora,
    MaxTokens,
    Mode,
    Model,
    Shots,
    SimilarityOpt,
    Threads,
    console,
    fail,
    out_console,
    progress_bar,
    provider_backend,
    similarity_choice,
)

Skills = Annotated[
    Path | None,
    typer.Option(help="learned skills the planner may use: a JSON list of declarations, or 'paper' for the "
    "paper's taught skills"),
]  # fmt: skip
LibraryOpt = Annotated[
    Path | None,
    typer.Option(
        "--library", help="a DMP library (SQLite, `llmhrc teach` writes it) whose taught skills the planner uses"
    ),
]
GENERIC_SCENE_TASK = "put_stack"  # its scenes hold an apple, a plate, cups and every appliance


def _skills(path: Path | None, library: Path | None = None):
    from llmhrc.core import LlmhrcError
    from llmhrc.skills.learned import load_skill_declarations
    from llmhrc.skills.paper import paper_skills

    out = []
    try:
        if path is not None:
            out = list(paper_skills()) if str(path) == "paper" else load_skill_declarations(path)
        if library is not None:
            from llmhrc.skills.dmp_library import DMPLibrary

            if not library.is_file():
                raise ValueError(f"no DMP library at {library}: teach a skill first (`llmhrc teach`)")
            with DMPLibrary.open(library) as lib:
                taught = lib.learned()
            out = [s for s in out if s.name not in {t.name for t in taught}] + taught
    except (ValueError, LlmhrcError) as e:
        raise typer.BadParameter(str(e)) from None
    return out


def _planner(backend, learned, max_tokens, mode, examples, shots, similarity):
    from llmhrc.planner.defaults import make_planner

    try:
        return make_planner(backend, learned, mode=mode, shots=shots, examples=examples,
                            similarity=similarity_choice(similarity), max_tokens=max_tokens)  # fmt: skip
    except (FileNotFoundError, ValueError) as e:
        raise typer.BadParameter(str(e)) from None


def _emit(doc: dict, out: Path | None, as_json: bool) -> bool:
    """Write ``doc`` to ``out`` if given; print it as JSON if asked (then the caller prints no table)."""
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
    if as_json:
        out_console.print_json(json.dumps(doc))
    return as_json


def plan(
    command: Annotated[str, typer.Argument(help='what the robot should do, e.g. "warm up the apple"')],
    seed: Annotated[
        int, typer.Option(min=0, max=SEED_MAX, help="scene seed (the simulated kitchen the planner sees)")
    ] = 0,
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
    lora: Lora = None,
    threads: Threads = 2,
    skills: Skills = None,
    library: LibraryOpt = None,
    max_tokens: MaxTokens = None,
    mode: Mode = "goal",
    examples: Examples = None,
    shots: Shots = None,
    similarity: SimilarityOpt = "minilm",
) -> None:
    """Plan COMMAND in a simulated scene: the understood goal, sub-tasks, the paper's Pythonic code, the
    feasibility verdict (against --goal, or the task's goal for the task's own command, when given).

    Nothing moves: this only asks the planner. Exit code 0 = a feasible plan, 1 = a plan
    that fails the feasibility check, a question or a refusal, 2 = no valid plan.
    """
    from llmhrc.core import LlmhrcError
    from llmhrc.core.goals import GoalSyntaxError, format_goal, parse_goal
    from llmhrc.planner.ambiguity import Clarification, with_choice
    from llmhrc.planner.code import to_code
    from llmhrc.planner.confirm import CONFIRM, YES
    from llmhrc.planner.feasibility import check
    from llmhrc.planner.schema import plan_to_json
    from llmhrc.planner.understanding import Refusal
    from llmhrc.robot.sim.tasks import TASKS, instance, task_of_command
    from llmhrc.skills import library_with

    matched = task_of_command(command)
    task_id = task or (matched.id if matched else GENERIC_SCENE_TASK)
    if task_id not in TASKS:
        raise typer.BadParameter(f"unknown task {task_id!r}; choose one of: {', '.join(TASKS)}")
    inst = instance(task_id, seed)
    try:
        the_goal = parse_goal(goal) if goal else (inst.goal if task or matched else ())
    except GoalSyntaxError as e:
        raise typer.BadParameter(str(e)) from None
    learned = _skills(skills, library)
    try:
        with provider_backend(base_url, model, api_key, gguf, threads, lora) as backend:
            planner = _planner(backend, learned, max_tokens, mode, examples, shots, similarity)
            out = planner.plan(command, inst.scene, the_goal, inst.open_doors)
            if isinstance(out, Clarification) and answer:
                if out.cls == CONFIRM:
                    out = (
                        planner.plan(command, inst.scene, the_goal, inst.open_doors, understood=out.understood)
                        if answer == YES
                        else Refusal("not_meant", "", command)
                    )
                else:
                    out = planner.plan(with_choice(command, out, answer), inst.scene, the_goal, inst.open_doors)
    except (LlmhrcError, ValueError) as e:
        if as_json:
            out_console.print_json(json.dumps({"command": command, "executable": False, "error": str(e)}))
        raise fail(e) from None
    if isinstance(out, Refusal):
        if as_json:
            out_console.print_json(json.dumps({"command": command, "executable": False, "refusal": out.to_json()}))
        else:
            console.print(f"[yellow]refused[/]: {escape(out.message())}", highlight=False)
        raise typer.Exit(1)
    if isinstance(out, Clarification):
        if as_json:
            out_console.print_json(json.dumps({"command": command, "question": out.question, "choices": out.choices}))
        else:
            console.print(f"[yellow]?[/] {escape(out.question)} ({', '.join(out.choices)}) — answer with --answer NAME")
        raise typer.Exit(1)
    v = out.verdict
    if the_goal and out.understood is not None:  # the plan reaches its understood goal; is that the one meant?
        v = check(out.plan, inst.scene, the_goal, open_doors=inst.open_doors, learned=planner.learned)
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
            "understood": None
            if out.understood is None
            else {"words": out.understood.words(), "goal": out.understood.to_json()["goal"]},
            "teach": [{"subtask": k, "why": why} for k, why in out.teach],
        }
        out_console.print_json(json.dumps(doc))
    else:
        if out.understood is not None:
            u = out.understood
            console.print(
                f"[bold]I understood:[/] {escape(u.words())}  [dim]({escape(u.predicates())})[/]", highlight=False
            )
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
            console.print(f"[red]not feasible[/]: {escape(v.reason)}")
        for k, why in out.teach:
            console.print(f"[yellow]sub-task {k + 1} must be taught first[/]: {escape(why)}", highlight=False)
    raise typer.Exit(0 if v.feasible else 1)


def plan_eval(
    commands: Annotated[
        Path | None, typer.Option(help="JSON lines {command, seed, goal}; default: the shipped paper set")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the whole result as one JSON object")] = False,
    out: Annotated[Path | None, typer.Option(help="also write the JSON result to this file")] = None,
    limit: Annotated[int | None, typer.Option(min=1, help="only the first N commands")] = None,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    lora: Lora = None,
    threads: Threads = 2,
    skills: Skills = None,
    library: LibraryOpt = None,
    max_tokens: MaxTokens = None,
    mode: Mode = "goal",
    examples: Examples = None,
    shots: Shots = None,
    similarity: SimilarityOpt = "minilm",
) -> None:
    """Plan every command of a set and score goal accuracy, refusals, executability, feasibility and latency."""
    from llmhrc.core import LlmhrcError
    from llmhrc.evaluation.planning import default_commands, evaluate_case, load_commands, summarise

    path = commands or default_commands()
    try:
        cases = load_commands(path)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    cases = cases[:limit] if limit else cases
    learned = _skills(skills, library)
    results = []
    try:
        with provider_backend(base_url, model, api_key, gguf, threads, lora) as backend, progress_bar() as bar:
            planner = _planner(backend, learned, max_tokens, mode, examples, shots, similarity)
            job = bar.add_task("planning", total=len(cases))
            for case in cases:
                results.append(evaluate_case(planner, case))
                bar.advance(job)
            provider = getattr(backend, "model_name", None) or getattr(getattr(backend, "config", None), "model", "")
    except LlmhrcError as e:
        raise fail(e) from None
    doc = summarise(results, commands=str(path), provider=str(provider), skills=[s.name for s in learned])
    if _emit(doc, out, as_json):
        return
    t = Table("task", "n", "executability", "feasibility", title=f"planner on {path.name} ({provider})")
    for task, s in doc["per_task"].items():
        t.add_row(task, str(s["n"]), f"{s['executability']:.0%}", f"{s['feasibility']:.0%}")
    t.add_row("all", str(doc["n"]), f"{doc['executability']:.0%}", f"{doc['feasibility']:.0%}", style="bold")
    out_console.print(t)
    for key, what in (
        ("goal_accuracy", "understood goal = the reference's"),
        ("wrongly_refused", "in-domain commands refused"),
        ("refused_or_asked", "commands to refuse that were refused or asked about"),
    ):
        if doc.get(key) is not None:
            console.print(f"{what}: {doc[key]:.1%}")
    console.print(f"latency median {doc['latency_median_s']:.2f} s, p90 {doc['latency_p90_s']:.2f} s")


planner_app = typer.Typer(
    help="Adapting the on-board planner: the command corpus and the no-LLM baseline.", no_args_is_help=True
)


def _corpus_dir() -> Path:
    from llmhrc.core.paths import data_home

    return data_home() / "corpus"


def shipped_heldout() -> Path:
    from importlib import resources

    return Path(str(resources.files("llmhrc.planner") / "data" / "corpus_heldout.jsonl"))


def shipped_ood() -> Path:
    """The shipped out-of-domain set: held-out commands the planner must refuse."""
    from importlib import resources

    return Path(str(resources.files("llmhrc.planner") / "data" / "ood_heldout.jsonl"))


@planner_app.command("corpus")
def planner_corpus(
    out: Annotated[Path | None, typer.Option(help="folder for train.jsonl, heldout.jsonl and ood.jsonl")] = None,
    train: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="in-domain training examples")] = 2500,
    heldout: Annotated[
        int, typer.Option(min=1, max=COUNT_MAX, help="held-out examples (other phrasings, other scenes)")
    ] = 200,
    refusals: Annotated[int, typer.Option(min=0, max=COUNT_MAX, help="commands to refuse, in training")] = 600,
    ood: Annotated[
        int, typer.Option(min=0, max=COUNT_MAX, help="held-out commands to refuse (other phrasings and fillers)")
    ] = 200,
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="generator seed")] = 0,
    ship: Annotated[
        bool, typer.Option(help="also write the splits into the package (no plans): the planner's examples")
    ] = False,
) -> None:
    """Generate the command corpus: task families, compositions and refusals in many phrasings over random scenes."""
    from llmhrc.evaluation.corpus import write
    from llmhrc.evaluation.refusals import mixed
    from llmhrc.planner.examples import shipped_examples
    from llmhrc.skills.paper import paper_skills

    folder = out or _corpus_dir()
    learned = list(paper_skills())
    jobs = (("train", train, refusals, False), ("heldout", heldout, 0, True), ("ood", 0, ood, True))
    shipped = {"train": shipped_examples(), "heldout": shipped_heldout(), "ood": shipped_ood()}
    with progress_bar() as bar:
        counts = {}
        for name, n, r, held in jobs:
            job = bar.add_task(name, total=n + r)
            rows = mixed(n, r, held, seed, learned)
            bar.update(job, completed=n + r)
            counts[name] = write(folder / f"{name}.jsonl", iter(rows))
            if ship:
                write(shipped[name], iter(rows), with_plan=False)
    console.print(
        f"wrote {counts['train']} training, {counts['heldout']} held-out and {counts['ood']} out-of-domain "
        f"examples to {folder}"
    )


@planner_app.command("baseline")
def planner_baseline(
    train: Annotated[Path | None, typer.Option(help="training split (default: the shipped one)")] = None,
    heldout: Annotated[Path | None, typer.Option(help="held-out split (default: the shipped one)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[Path | None, typer.Option(help="also write the JSON result here")] = None,
    similarity: Annotated[str, typer.Option(help="nearest command by minilm or trigram cosine")] = "trigram",
) -> None:
    """Score the no-LLM baseline (nearest training command's skills + string rules) on the held-out split."""
    from llmhrc.evaluation.baseline import RetrievalBaseline, score_baseline
    from llmhrc.planner.examples import shipped_examples

    train = train or shipped_examples()
    if not train.is_file():
        raise typer.BadParameter(f"{train} does not exist: run `llmhrc planner corpus` first")
    doc = score_baseline(
        RetrievalBaseline.from_file(train, similarity_choice(similarity)), heldout or shipped_heldout()
    )
    if _emit(doc, out, as_json):
        return
    t = Table("family", "n", "exact", "feasible", title="no-LLM baseline on the held-out split")
    for fam, s in doc["per_family"].items():
        t.add_row(fam, str(s["n"]), f"{s['exact']:.0%}", f"{s['feasibility']:.0%}")
    t.add_row("all", str(doc["n"]), f"{doc['exact']:.0%}", f"{doc['feasibility']:.0%}", style="bold")
    out_console.print(t)


@planner_app.command("train")
def planner_train(
    train: Annotated[Path | None, typer.Option(help="training split (default: the corpus folder's)")] = None,
    out: Annotated[Path | None, typer.Option(help="working folder (PEFT adapter, report)")] = None,
    gguf_out: Annotated[
        Path | None, typer.Option(help="where the llama.cpp adapter goes (default: the package's shipped adapter)")
    ] = None,
    mode: Mode = "goal",
    shots: Annotated[
        int, typer.Option(min=0, max=SHOTS_MAX, help="nearest examples in each training prompt (0: zero-shot)")
    ] = 0,
    similarity: Annotated[str, typer.Option(help="how those examples are ranked: minilm or trigram")] = "minilm",
    steps: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="optimiser steps")] = 80,
    batch: Annotated[int, typer.Option(min=1, max=1024, help="examples per step")] = 8,
    lr: Annotated[float, typer.Option(help="learning rate (AdamW, linear decay)")] = 1e-3,
    rank: Annotated[int, typer.Option(help="LoRA rank")] = 16,
    threads: Threads = 2,
    bf16: Annotated[
        bool | None,
        typer.Option(
            help="bfloat16 autocast; default: on where the CPU has AMX or AVX512-BF16 (elsewhere it is ~7× slower)"
        ),
    ] = None,
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="shuffling and initialisation seed")] = 0,
    resume: Annotated[bool, typer.Option(help="go on from the adapter of an earlier run in --out")] = False,
) -> None:
    """Fine-tune the embedded SmolLM2 on the corpus (LoRA) and convert the adapter for llama-server.

    Needs the train-planner extra (torch, transformers, peft). Serve the result with
    `--lora FILE` (env LLMHRC_LLM_LORA); written to the default path, it becomes the
    embedded default.
    """
    from llmhrc.core import LlmhrcError
    from llmhrc.planner.backends.embedded import shipped_adapter
    from llmhrc.planner.training import TrainConfig, cpu_has_bf16, export_gguf, train_adapter

    train = train or _corpus_dir() / "train.jsonl"
    out = out or _corpus_dir().parent / "planner-lora"
    if mode not in ("goal", "skills", "motions"):
        raise typer.BadParameter(f"--mode must be goal, skills or motions, not {mode!r}")
    cfg = TrainConfig(mode=mode, shots=shots, similarity=similarity_choice(similarity), steps=steps, batch=batch, lr=lr,
                      rank=rank, alpha=2 * rank, seed=seed, threads=threads,
                      bf16=cpu_has_bf16() if bf16 is None else bf16, resume=resume)  # fmt: skip
    try:
        with progress_bar() as bar:
            job = bar.add_task("LoRA steps", total=steps)
            report = train_adapter(
                train,
                out,
                cfg,
                progress=lambda s, n, loss: bar.update(job, completed=s, description=f"loss {loss:.3f}"),
            )
        target = export_gguf(out, gguf_out or shipped_adapter())
    except LlmhrcError as e:
        raise fail(e) from None
    console.print(
        f"trained {steps} steps on {report['seen']} examples in "
        f"{report['train_s']:.0f} s (final loss {report['final_loss']:.3f}); adapter: {target}"
    )
