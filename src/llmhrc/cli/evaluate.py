"""``llmhrc eval``: the paper's task suite in simulation, Tables I and II beside the paper's figures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from llmhrc.cli.common import (
    COUNT_MAX,
    WORKERS_MAX,
    ApiKey,
    BaseUrl,
    Examples,
    Gguf,
    Lora,
    MaxTokens,
    Mode,
    Model,
    RobotOpt,
    Shots,
    SimilarityOpt,
    Threads,
    check_robot,
    console,
    finite,
    progress_bar,
    similarity_choice,
)


def _tasks(text: str | None) -> tuple[str, ...]:
    from llmhrc.robot.sim.tasks import PAPER_TASKS, TASKS

    if not text:
        return PAPER_TASKS
    ids = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in ids if t not in TASKS]
    if unknown:
        raise typer.BadParameter(f"unknown task(s) {', '.join(unknown)}; choose from: {', '.join(TASKS)}")
    return ids


def eval_command(
    tasks: Annotated[
        str | None,
        typer.Option(help="comma-separated task ids (`llmhrc sim tasks`); default: the paper's seven"),
    ] = None,
    commands: Annotated[
        Path | None,
        typer.Option(
            help="JSON lines of your own commands {command, task (the scene), seed, goal, start} run end to end "
            "instead of the tasks, each on --trials seeds from its own"
        ),
    ] = None,
    trials: Annotated[
        int, typer.Option(min=1, max=COUNT_MAX, help="trials per task, on seeds 1…N (the paper: 23)")
    ] = 23,
    without_hrc_trials: Annotated[
        int,
        typer.Option(
            min=0, max=COUNT_MAX, help="Table II: trials of open_oven / open_cabinet with the basic library (paper: 1)"
        ),
    ] = 1,
    detector: Annotated[
        str, typer.Option(help="yolo (default: real detection noise), segmentation (simulator masks) or truth")
    ] = "yolo",
    weights: Annotated[Path | None, typer.Option(help="ONNX model for yolo (default: the shipped one)")] = None,
    workers: Annotated[
        int, typer.Option(min=1, max=WORKERS_MAX, help="parallel worker processes (or Ray tasks at once)")
    ] = 2,
    timeout: Annotated[
        float, typer.Option(min=1.0, max=86_400.0, callback=finite, help="wall-clock limit per trial, seconds")
    ] = 300.0,
    out: Annotated[Path, typer.Option(help="folder for report.md, trials.csv and the plots")] = Path("out/eval"),
    ray: Annotated[
        str | None,
        typer.Option(help="run the trials as Ray tasks at this address (auto, ray://host:10001) or 'local'"),
    ] = None,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    lora: Lora = None,
    threads: Threads = 1,
    mode: Mode = "goal",
    examples: Examples = None,
    shots: Shots = None,
    similarity: SimilarityOpt = "minilm",
    max_tokens: MaxTokens = None,
    robot: RobotOpt = "sim",
) -> None:
    """Run the paper's seven tasks (or your --commands) over randomised scenes: perception, planning,
    feasibility, execution.

    HRC tasks use skills taught once by the scripted demonstrator on seed 0 into a fresh library.
    Writes report.md (Tables I and II beside the paper's figures), trials.csv and plots into OUT.
    The embedded LLM server is started once and shared by the workers. With --robot ros2 each trial
    runs on the simulator served over ROS 2 (its own `llmhrc sim ros2-bridge` process and DDS
    domain); the skills are still taught in process.
    """
    from llmhrc.core import LlmhrcError
    from llmhrc.evaluation.metrics import table_one
    from llmhrc.evaluation.report import write_report
    from llmhrc.evaluation.runner import EvalConfig, evaluate
    from llmhrc.evaluation.trials import DETECTORS, TrialRecord, TrialSettings, run_trial, run_trial_ros2

    trial_fn = run_trial_ros2 if check_robot(robot) == "ros2" else run_trial

    if detector not in DETECTORS:
        raise typer.BadParameter(f"--detector must be one of {', '.join(DETECTORS)}, not {detector!r}")
    if mode not in ("goal", "skills", "motions"):
        raise typer.BadParameter(f"--mode must be goal, skills or motions, not {mode!r}")
    cases: tuple = ()
    if commands is not None:
        from llmhrc.evaluation.planning import load_commands

        try:
            cases = tuple(c for c in load_commands(commands) if not c.refuse and c.goal is not None)
        except (ValueError, OSError) as e:
            raise typer.BadParameter(str(e)) from None
        if not cases:
            raise typer.BadParameter(f"{commands} holds no command with a goal to reach")
    if weights is not None and not weights.is_file():
        raise typer.BadParameter(f"no ONNX model at {weights}")
    # what the trials would each find wrong with a given file, found once here before any work starts
    try:
        if weights is not None:
            from llmhrc.perception.detectors import make_detector

            make_detector("yolo", weights)
        if examples is not None:
            from llmhrc.planner.examples import read_examples

            read_examples(examples)
    except (LlmhrcError, ValueError, OSError) as e:
        raise typer.BadParameter(str(e)) from None
    settings = TrialSettings(
        detector=detector,
        weights=str(weights) if weights else None,
        mode=mode,
        shots=shots,
        examples=str(examples) if examples else None,
        similarity=similarity_choice(similarity),
        max_tokens=max_tokens,
    )
    config = EvalConfig(
        tasks=_tasks(tasks),
        trials=trials,
        without_hrc_trials=without_hrc_trials,
        workers=workers,
        trial_timeout_s=timeout,
        ray=ray,
        settings=settings,
        commands=cases,
    )
    provider = {"base_url": base_url, "model": model, "api_key": api_key, "gguf": gguf, "lora": lora,
                "threads": threads}  # fmt: skip
    tally = {"done": 0, "ok": 0}
    try:
        with progress_bar() as bar:
            job = bar.add_task("teaching and starting the LLM", total=None)

            def started(n: int) -> None:
                bar.update(job, total=n, description="trials")

            def finished(rec: TrialRecord) -> None:
                tally["done"] += 1
                tally["ok"] += rec.success
                last = f"{rec.task} seed {rec.seed}: {'ok' if rec.success else rec.failure}"
                bar.update(job, advance=1, description=f"{tally['ok']}/{tally['done']} succeeded · {last}")

            result = evaluate(
                config,
                provider=provider,
                keep_library=out / "taught.sqlite",
                on_record=finished,
                on_start=started,
                say=lambda m: bar.console.print(m),
                trial_fn=trial_fn,
            )
    except (LlmhrcError, ValueError) as e:
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    paths = write_report(result.records, out, result.meta)
    total = next((r for r in table_one(result.records) if r.label == "Total"), None)
    if total is not None:
        r = total.rates
        console.print(
            f"{r.n} trials in {result.wall_s:.0f} s: executability {r.executability:.1%}, "
            f"feasibility {r.feasibility:.1%}, success {r.success_rate:.1%}"
        )
    console.print(f"wrote {paths['report']} and {paths['trials']}")
