"""The ``llmhrc`` app: the top-level verbs (teach, demo, doctor), each verb group from its module, and ``main``."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from llmhrc.cli.common import SEED_MAX, RobotOpt, connect_robot, console, out_console
from llmhrc.core import LlmhrcError

app = typer.Typer(
    help=(
        "llmhrc: LLM-driven robot manipulation with a human in the loop, on a simulated Toyota HSR.\n\n"
        'Start with `llmhrc doctor`, then `llmhrc demo`. `llmhrc plan "warm up the apple"` shows what the '
        "planner makes of a command. `llmhrc sim --help` lists the simulator tools."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.command()
def teach(
    task: Annotated[str, typer.Argument(help="the sub-task to teach: open_oven, open_cabinet or close_oven")],
    demonstrator: Annotated[
        str, typer.Option(help="scripted (a simulated person) or keyboard (you, in this terminal)")
    ] = "scripted",
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed to teach in")] = 0,
    library: Annotated[
        Path | None,
        typer.Option("--library", help="DMP library file (default: LLMHRC_DMP_LIBRARY, or LLMHRC_HOME's)"),
    ] = None,
    force: Annotated[bool, typer.Option(help="teach even if the sub-task already succeeds")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as one JSON object on stdout")] = False,
    robot: RobotOpt = "sim",
) -> None:
    """Teach TASK by teleoperation: try it, demonstrate it, learn DMPs, save them in the DMP library, resume.

    With --robot ros2 the robot must put the scene back after the first try: `llmhrc sim
    ros2-bridge` can, a real robot cannot (teach it inside `llmhrc run` or `llmhrc serve`)."""
    from llmhrc.runtime.teach import DEMONSTRATORS, TEACH_TASKS
    from llmhrc.runtime.teach import teach as run_teach
    from llmhrc.skills.dmp_library import DMPLibrary, DMPLibraryError
    from llmhrc.teleop.recorder import DemonstrationError

    if task not in TEACH_TASKS:
        raise typer.BadParameter(f"cannot teach {task!r}; choose one of: {', '.join(TEACH_TASKS)}")
    if demonstrator not in DEMONSTRATORS:
        raise typer.BadParameter(f"unknown demonstrator {demonstrator!r}; choose one of: {', '.join(DEMONSTRATORS)}")
    try:
        bot, world = connect_robot(robot, None)
    except LlmhrcError as e:
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    try:
        with DMPLibrary.open(library) as lib:
            report = run_teach(
                task,
                seed,
                lib,
                demonstrator=demonstrator,
                force=force,
                on_event=lambda m: console.print(m),
                robot=bot,
                world=world,  # type: ignore[arg-type]
            )
    except DMPLibraryError as e:  # bad input: the library cannot be used
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    except DemonstrationError as e:
        console.print(f"[red]not taught[/]: {escape(str(e))}")
        raise typer.Exit(1) from None
    finally:
        if bot is not None:
            bot.close()  # type: ignore[attr-defined]
    if as_json:
        sys.stdout.write(json.dumps(report.to_dict()) + "\n")
    else:
        for edit in report.edits:
            console.print(f"  {edit}")
        verdict = "[green]done[/]" if report.success else f"[red]not done[/]: {report.reason}"
        console.print(f"{task} on scene {seed}: {verdict}; skills: {', '.join(report.skills) or 'none taught'}")
    if not report.success:
        raise typer.Exit(1)


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="folder for the videos and the run logs")] = Path("out/demo"),
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed")] = 0,
    detector: Annotated[str, typer.Option(help="yolo (default), segmentation or truth")] = "yolo",
    teach: Annotated[bool, typer.Option(help="also run 'roast the apple', teaching the oven's doors")] = True,
) -> None:
    """The whole system on the embedded defaults: "warm up the apple", then "roast the apple" with teaching.

    Both run from the spoken command through YOLO perception, the embedded planner and the
    simulated HSR. "roast the apple" needs the oven's doors, which the basic library cannot move:
    the scripted demonstrator teaches open_oven and close_oven when the run reaches them, in a
    fresh DMP library under OUT (so the demo can be run again), and the run goes on with the
    taught skills. Writes an MP4 of the head camera and a run log (JSON lines) per command.
    """
    import time

    from llmhrc import media
    from llmhrc.cli.run import print_event
    from llmhrc.core import LlmhrcError
    from llmhrc.planner.backends import make_backend
    from llmhrc.planner.defaults import make_planner
    from llmhrc.runtime.session import Session
    from llmhrc.runtime.setup import SessionConfig

    out.mkdir(parents=True, exist_ok=True)
    library = out / "dmp_library.sqlite"
    for p in (library, library.with_name(library.name + "-wal"), library.with_name(library.name + "-shm")):
        p.unlink(missing_ok=True)
    runs = [("warm up the apple", "warm_up_apple")] + ([("roast the apple", "roast_apple")] if teach else [])
    summary = []
    t_all = time.perf_counter()
    try:
        with make_backend() as backend:
            for command, task in runs:
                t0 = time.perf_counter()
                console.rule(f"[bold]{command}[/] (scene {seed}, {detector} perception, embedded planner)")
                cfg = SessionConfig(
                    task=task,
                    seed=seed,
                    detector=detector,
                    library=library,
                    runs_dir=out / "runs",
                    auto_run=True,
                    demonstrator="scripted",
                    keep_frames=True,
                )
                with Session(cfg, planner=make_planner(backend)) as session:
                    session.bus.subscribe(print_event)
                    session.submit(command)
                    state = session.wait()
                    st = session.status()
                    video = media.save_video(out / f"{task}.mp4", session.frames)
                wall = time.perf_counter() - t0
                verdict = "[green]success[/]" if state == "done" else f"[red]{state}[/]: {st.reason}"
                console.print(f"{verdict} in {st.sim_time:.0f} s simulated, {wall:.0f} s wall")
                console.print(f"video: {video}\nrun log: {st.log}", highlight=False)
                summary.append({"command": command, "state": state, "reason": st.reason, "wall_s": round(wall, 1),
                                "sim_s": st.sim_time, "video": str(video), "log": st.log})  # fmt: skip
    except LlmhrcError as e:
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    total = time.perf_counter() - t_all
    (out / "summary.json").write_text(json.dumps({"runs": summary, "wall_s": round(total, 1)}, indent=2) + "\n")
    console.print(f"demo finished in {total:.0f} s wall; summary: {out / 'summary.json'}")
    if any(r["state"] != "done" for r in summary):
        raise typer.Exit(1)


@app.command()
def doctor() -> None:
    """Check the environment: Python, packages, headless rendering, data folder, model settings."""
    from llmhrc.doctor import run_checks

    rows = run_checks()
    t = Table("check", "status", "detail")
    for r in rows:
        t.add_row(r.name, {"ok": "[green]ok[/]", "warn": "[yellow]warn[/]", "fail": "[red]fail[/]"}[r.status], r.detail)
    out_console.print(t)
    if any(r.status == "fail" for r in rows):
        raise typer.Exit(1)


def _register_planner() -> None:
    from llmhrc.cli import planner as cli_planner

    app.command("plan")(cli_planner.plan)
    app.command("plan-eval")(cli_planner.plan_eval)
    app.add_typer(cli_planner.planner_app, name="planner")


_register_planner()


def _register_sim_and_perception() -> None:
    from llmhrc.cli import perception as cli_perception
    from llmhrc.cli import sim as cli_sim

    app.add_typer(cli_sim.sim_app, name="sim")
    app.add_typer(cli_perception.perception_app, name="perception")
    app.command("perceive")(cli_perception.perceive)


_register_sim_and_perception()


def _register_dmp() -> None:
    from llmhrc.cli import dmp as cli_dmp

    app.add_typer(cli_dmp.dmp_app, name="dmp")


_register_dmp()


def _register_runtime() -> None:
    from llmhrc.cli import run as cli_run
    from llmhrc.cli import serve as cli_serve

    app.command("run")(cli_run.run)
    app.command("serve")(cli_serve.serve)


def _register_eval() -> None:
    from llmhrc.cli import evaluate as cli_eval

    app.command("eval")(cli_eval.eval_command)


_register_eval()


_register_runtime()


DEBUG_ENV = "LLMHRC_DEBUG"  # set to 1 for the full traceback of an unexpected error


def main() -> None:
    """Run the CLI; an error becomes one clear line and exit code 2, never a traceback."""
    from llmhrc.core.errors import LlmhrcError

    try:
        app()
    except (LlmhrcError, ValueError, OSError, RecursionError, MemoryError, OverflowError) as e:
        if os.environ.get(DEBUG_ENV):
            raise
        what = "out of memory" if isinstance(e, MemoryError) else str(e) or type(e).__name__
        console.print(f"[red]error:[/] {escape(what)}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except Exception as e:  # a bug: say so in one line, and how to see more
        if os.environ.get(DEBUG_ENV):
            raise
        console.print(
            f"[red]internal error[/] ({type(e).__name__}): {escape(str(e))}; please report it with the command "
            f"line (set {DEBUG_ENV}=1 for the traceback)",
            highlight=False,
            soft_wrap=True,
        )
        sys.exit(3)


if __name__ == "__main__":
    main()
