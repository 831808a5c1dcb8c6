"""``llmhrc run "COMMAND"``: one command through a Session, from the terminal."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.prompt import Prompt
from rich.table import Table

from llmhrc.cli.common import (
    SEED_MAX,
    ApiKey,
    BaseUrl,
    Gguf,
    Lora,
    Mode,
    Model,
    RobotOpt,
    Threads,
    check_robot,
    connect_robot,
    console,
    finite,
    provider_backend,
)

if TYPE_CHECKING:
    from llmhrc.runtime.events import Event
    from llmhrc.runtime.session import Session


STYLE = {
    "step_succeeded": "green",
    "step_failed": "red",
    "help_needed": "yellow",
    "question": "yellow",
    "understood": "bold",
    "refused": "bold yellow",
    "task_done": "bold green",
    "task_failed": "bold red",
    "taught": "bold cyan",
    "obstacle": "magenta",
    "stopped": "red",
    "estopped": "bold red",
}
QUIET = ("perceived", "message")


def print_event(ev: Event) -> None:
    """One line per event for a person at the terminal."""
    kind = ev.kind.value
    if kind in QUIET and not ev.data.get("text", "").startswith(("saved", "demonstration", "recorded", "stop")):
        return
    if kind == "plan_ready":
        return  # printed as a table
    style = STYLE.get(kind, "dim" if kind.startswith("step_started") else "")
    prefix = "  " if kind.startswith("step") else ""
    if ev.data.get("removal"):
        prefix += "[magenta](clearing)[/] "
    label = kind.replace("_", " ")
    text = escape(ev.text())  # it may quote the command, which is not markup
    console.print(f"{prefix}[{style}]{label}[/]: {text}" if style else f"{prefix}{label}: {text}", highlight=False)


def print_plan(session: Session) -> None:
    st = session.status()
    assert st.plan is not None
    t = Table("#", "sub-task", "motion calls", title=escape(f"plan for {session.command!r}"))
    for i, sub in enumerate(st.plan.subtasks):
        mark = " [yellow](cannot: teach it)[/]" if sub.infeasible else ""
        t.add_row(str(i), escape(sub.description) + mark, escape("\n".join(c.text for c in sub.calls)))
    console.print(t)
    verdict = "[green]feasible[/]" if st.feasible else f"[yellow]not feasible[/]: {escape(st.reason)}"
    console.print(f"feasibility: {verdict}", highlight=False)


def drive_session(
    session: Session,
    command: str,
    *,
    answer: str | None,
    yes: bool,
    demonstrator: str,
    run_infeasible: bool = False,
) -> str:
    """Submit ``command`` and see it through, asking the person where needed; the final state.

    A plan the feasibility check rejects (at a step no teaching fixes) is never run, ``yes`` or not,
    unless ``run_infeasible``; the state is then ``review``.
    """
    from llmhrc.runtime.setup import SessionError

    session.submit(command)
    while True:
        try:
            state = session.wait()
        except KeyboardInterrupt:
            console.print("[red]stopping[/]: the robot holds where it is")
            session.stop()
            state = session.wait(30.0)
        st = session.status()
        if state == "question":
            q = st.question
            assert q is not None
            choice = answer
            if choice is None:
                if not sys.stdin.isatty():
                    console.print(escape(f"? {q.question} — give --answer one of {', '.join(q.choices)}"))
                    return "question"
                choice = Prompt.ask(escape(q.question), choices=list(q.choices), console=console)
            answer = None
            session.answer(choice)
            continue
        if state == "review":
            print_plan(session)
            blocked = st.blocked
            if blocked:
                if not run_infeasible:
                    if yes or not sys.stdin.isatty():
                        console.print(
                            f"[yellow]not running this plan[/]: {escape(blocked)}. Rephrase the command, or pass "
                            "--run-infeasible to run it all the same",
                            highlight=False,
                        )
                        return "review"
                    if Prompt.ask("the plan is not feasible: run it anyway?", choices=["y", "n"], default="n",
                                  console=console) != "y":  # fmt: skip
                        return "review"
                session.approve_anyway()
                continue
            if not yes:
                if not sys.stdin.isatty():
                    console.print("[yellow]review the plan, then run again with --yes to execute it[/]")
                    return "review"
                if Prompt.ask("run this plan?", choices=["y", "n"], default="y", console=console) != "y":
                    return "review"
            session.approve()
            continue
        if state == "needs_help":
            help_ = st.help or {}
            console.print(f"[yellow]help needed[/]: {escape(help_.get('reason', st.reason))}", highlight=False)
            options = [o for o in help_.get("options", []) if o != "run anyway"] or ["abort"]
            choice = "teach" if yes and "teach" in options else None
            if choice is None:
                if not sys.stdin.isatty():
                    return "needs_help"
                choice = Prompt.ask("what now?", choices=[*options, "run anyway"], default=options[0], console=console)
            try:
                if choice == "teach":
                    session.teach_start(None, demonstrator)
                    state = session.wait()
                    if state == "teach_review":
                        p = session.status().teach
                        assert p is not None
                        if yes or Prompt.ask(f"save as {', '.join(p.names)}?", choices=["y", "n"], default="y") == "y":
                            session.teach_save()
                        else:
                            session.teach_discard()
                            return "needs_help"
                elif choice == "retry":
                    session.retry()
                elif choice == "skip":
                    session.skip()
                elif choice == "run anyway":
                    session.approve_anyway()
                else:
                    return "needs_help"
            except SessionError as e:
                console.print(f"[red]{escape(str(e))}[/]")
                return "needs_help"
            continue
        return state


def run(
    command: Annotated[str, typer.Argument(help='what the robot should do, e.g. "warm up the apple"')],
    task: Annotated[
        str | None,
        typer.Option(help="simulated task whose scene (and goal) to use; default: the task with this command"),
    ] = None,
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed")] = 0,
    detector: Annotated[str, typer.Option(help="yolo (default), segmentation (simulator masks) or truth")] = "yolo",
    library: Annotated[
        Path | None, typer.Option(help="DMP library (default: LLMHRC_DMP_LIBRARY or the user's)")
    ] = None,
    answer: Annotated[str | None, typer.Option(help="answer to the planner's question, e.g. cup2")] = None,
    yes: Annotated[
        bool, typer.Option("--yes", "-y", help="run a feasible plan and teach (scripted) without asking")
    ] = False,
    run_infeasible: Annotated[
        bool,
        typer.Option(help="also run a plan the feasibility check rejects (it says why); never implied by --yes"),
    ] = False,
    demonstrator: Annotated[str, typer.Option(help="who teaches a sub-task: scripted or keyboard")] = "scripted",
    video: Annotated[Path | None, typer.Option(help="write the head camera to this MP4 or GIF")] = None,
    runs_dir: Annotated[
        Path | None, typer.Option(help="folder for the run log (default: the data folder's runs/)")
    ] = None,
    realtime: Annotated[
        float,
        typer.Option(min=0.0, max=100.0, callback=finite, help="pace the simulation to the wall clock (1.0); 0: fast"),
    ] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="print the outcome as one JSON object")] = False,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    lora: Lora = None,
    threads: Threads = 2,
    mode: Mode = "goal",
    robot: RobotOpt = "sim",
) -> None:
    """Run COMMAND on the robot: perceive, plan, review, execute, teach where needed.

    The robot is the simulated HSR in this process, or with --robot ros2 the ROS 2 robot that
    the robot.ros2 table of config.toml names (`llmhrc sim ros2-bridge` serves the simulator that way).

    Prints every step as it happens and writes a run log (JSON lines). Ctrl-C stops the robot
    (it holds where it is). A plan the feasibility check rejects is shown with the reason and not
    run, even with --yes (--run-infeasible runs it). Exit code 0: the task succeeded; 1: it did not
    (or needs a person, or the plan was not run); 2: it could not start.
    """
    from llmhrc import media
    from llmhrc.core import LlmhrcError
    from llmhrc.planner.defaults import make_planner
    from llmhrc.robot.sim.tasks import task_of_command
    from llmhrc.runtime.session import Session
    from llmhrc.runtime.setup import SessionConfig

    check_robot(robot)
    matched = task_of_command(command)
    task_id = task or (matched.id if matched else "warm_up_apple")
    try:
        bot, world = connect_robot(robot, task)
    except LlmhrcError as e:
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    if world is not None:
        task_id = getattr(world, "task", None)  # the bridge's task; a real robot has none
    cfg = SessionConfig(
        task=task_id,
        seed=seed,
        detector=detector,
        library=library,
        runs_dir=runs_dir,
        realtime=realtime,
        auto_run=False,
        demonstrator=demonstrator,
        keep_frames=video is not None,
    )
    try:
        backend = provider_backend(base_url, model, api_key, gguf, threads, lora)
    except (LlmhrcError, ValueError) as e:
        if bot is not None:
            bot.close()  # type: ignore[attr-defined]
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    try:
        with backend, Session(cfg, planner=make_planner(backend, mode=mode), robot=bot, world=world) as session:  # type: ignore[arg-type]
            session.bus.subscribe(print_event)
            state = drive_session(
                session, command, answer=answer, yes=yes, demonstrator=demonstrator, run_infeasible=run_infeasible
            )
            st = session.status()
            if video is not None and session.frames:
                console.print(f"video: {media.save_video(video, session.frames)}")
    except (LlmhrcError, ValueError) as e:
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    console.print(f"run log: {st.log}", highlight=False)
    if as_json:
        sys.stdout.write(json.dumps({**st.to_json(), "final": state}) + "\n")
    if state != "done":
        raise typer.Exit(1)
