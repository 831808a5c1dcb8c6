"""The ``llmhrc`` command."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

app = typer.Typer(
    help=(
        "llmhrc: LLM-driven robot manipulation with a human in the loop, on a simulated Toyota HSR.\n\n"
        "Start with `llmhrc doctor`, then `llmhrc demo`. `llmhrc sim --help` lists the simulator tools."
    ),
    no_args_is_help=True,
    add_completion=False,
)
sim_app = typer.Typer(
    help="The simulated HSR kitchen: render scenes, list tasks, run the paper's motion sequences.", no_args_is_help=True
)
app.add_typer(sim_app, name="sim")
console = Console(stderr=True)


def _task_ids() -> list[str]:
    from llmhrc.robot.sim.tasks import TASKS

    return list(TASKS)


def _check_task(task: str) -> str:
    if task not in _task_ids():
        raise typer.BadParameter(f"unknown task {task!r}; choose one of: {', '.join(_task_ids())}")
    return task


@sim_app.command("render")
def sim_render(
    seed: Annotated[int, typer.Option(help="scene seed; the same seed gives the same scene")] = 0,
    out: Annotated[Path, typer.Option(help="PNG to write: head-camera RGB and depth side by side")] = Path("scene.png"),
    overview: Annotated[bool, typer.Option(help="add a third panel: the kitchen seen from behind the robot")] = False,
) -> None:
    """Render the head camera's RGB and depth for scene SEED."""
    import numpy as np

    from llmhrc import media
    from llmhrc.robot.sim import kitchen
    from llmhrc.robot.sim.robot import SimHSR

    with SimHSR(kitchen.generate(seed)) as robot:
        _, by, _ = robot.base_pose()
        robot.look_at((1.3, by, kitchen.TABLE_HEIGHT + 0.12))  # the table and what stands on it
        frame = robot.camera_frame()
        panels = [frame.rgb, media.colorize_depth(frame.depth)]
        if overview:
            panels.append(robot.camera.render_free(robot.data, (1.0, 0.0, 0.75), 3.2, 20.0, -30.0))
        path = media.save_image(out, media.side_by_side(*panels))
    valid = frame.depth[frame.depth > 0]
    console.print(f"wrote {path} (depth {float(np.min(valid)):.2f}–{float(np.max(valid)):.2f} m)")


@sim_app.command("tasks")
def sim_tasks() -> None:
    """List the paper's tasks the simulator can run and check."""
    from llmhrc.robot.sim.tasks import TASKS

    t = Table("task", "command", "needs HRC", "objects required")
    for task in TASKS.values():
        t.add_row(task.id, task.command, "yes" if task.needs_hrc else "", ", ".join(task.required))
    Console().print(t)


@sim_app.command("run-sequence")
def sim_run_sequence(
    task: Annotated[str, typer.Option(help="task id (see `llmhrc sim tasks`)")],
    seeds: Annotated[int, typer.Option(min=1, help="number of randomised scenes")] = 10,
    start: Annotated[int, typer.Option(help="first seed")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object on stdout")] = False,
    video: Annotated[Path | None, typer.Option(help="write the head camera of the first seed (MP4 or GIF)")] = None,
    weld_fallback: Annotated[bool, typer.Option(help="hold grasped things by a weld instead of friction")] = False,
) -> None:
    """Run the paper's own motion sequence for TASK on true object poses, over SEEDS scenes."""
    from llmhrc.robot.sim.robot import SimConfig
    from llmhrc.runtime.reference import run_reference_trial

    _check_task(task)
    config = SimConfig(weld_fallback=weld_fallback)
    results = []
    frames: list = []
    with _progress() as progress:
        bar = progress.add_task(f"{task}", total=seeds)
        for seed in range(start, start + seeds):
            on_frame = (lambda f: frames.append(f.rgb)) if video is not None and seed == start else None
            results.append(run_reference_trial(task, seed, config=config, on_frame=on_frame))
            progress.advance(bar)
    if video is not None:
        from llmhrc import media

        console.print(f"wrote {media.save_video(video, frames)}")
    successes = sum(r.success for r in results)
    report = {
        "task": task,
        "trials": len(results),
        "successes": successes,
        "success_rate": successes / len(results),
        "failures": [
            {"seed": r.seed, "reason": r.reason, "failed_call": r.failed_call, "failure": r.failure}
            for r in results
            if not r.success
        ],
        "per_trial": [r.to_dict() for r in results],
    }
    if as_json:
        sys.stdout.write(json.dumps(report) + "\n")
        return
    t = Table("seed", "result", "why", "failed call", "sim s", "wall s")
    for r in results:
        t.add_row(
            str(r.seed),
            "[green]success[/]" if r.success else "[red]failed[/]",
            r.reason,
            f"{r.failed_call} ({r.failure})" if r.failed_call else "",
            f"{r.sim_seconds:.0f}",
            f"{r.wall_seconds:.1f}",
        )
    Console().print(t)
    Console().print(f"{task}: {successes}/{len(results)} succeeded ({100 * successes / len(results):.0f}%)")


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="folder for the video and the run summary")] = Path("out/demo"),
    seed: Annotated[int, typer.Option(help="scene seed")] = 0,
    task: Annotated[str, typer.Option(help="task id")] = "warm_up_apple",
) -> None:
    """Run a whole task in simulation and write the head camera as an MP4.

    Until the planner and runtime land this runs the paper's own motion sequence
    for the task (default: "warm up the apple").
    """
    from llmhrc import media
    from llmhrc.runtime.reference import run_reference_trial

    _check_task(task)
    frames: list = []

    def on_call(rec) -> None:
        mark = "[green]ok[/]" if rec.result.ok else f"[red]{rec.result}[/]"
        console.print(f"  [dim]{rec.subtask}:[/] {rec.call} {mark}")

    console.print(f"[bold]{task}[/] on scene {seed}: the paper's motion sequence")
    result = run_reference_trial(task, seed, on_call=on_call, on_frame=lambda f: frames.append(f.rgb))
    path = media.save_video(out / f"{task}.mp4", frames)
    (out / "summary.json").write_text(json.dumps(result.to_dict(), indent=2) + "\n")
    verdict = "[green]success[/]" if result.success else f"[red]failed[/]: {result.reason}"
    console.print(
        f"{verdict} in {result.sim_seconds:.0f} s simulated ({result.wall_seconds:.1f} s wall); video: {path}"
    )
    if not result.success:
        raise typer.Exit(1)


@app.command()
def doctor() -> None:
    """Check the environment: Python, packages, headless rendering, data folder, model settings."""
    from llmhrc.doctor import run_checks

    rows = run_checks()
    t = Table("check", "status", "detail")
    for r in rows:
        t.add_row(r.name, {"ok": "[green]ok[/]", "warn": "[yellow]warn[/]", "fail": "[red]fail[/]"}[r.status], r.detail)
    Console().print(t)
    if any(r.status == "fail" for r in rows):
        raise typer.Exit(1)


def _progress() -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=not os.environ.get("CI"),
    )


def main() -> None:
    app()


if __name__ == "__main__":
    main()
