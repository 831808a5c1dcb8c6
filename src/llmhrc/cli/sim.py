"""``llmhrc sim``: the simulated kitchen's tools (render, tasks, the paper's motion sequences)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from llmhrc.cli.common import COUNT_MAX, SEED_MAX, check_task, console, out_console, progress_bar

sim_app = typer.Typer(
    help="The simulated HSR kitchen: render scenes, list tasks, run the paper's motion sequences.", no_args_is_help=True
)


@sim_app.command("render")
def sim_render(
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed; the same seed gives the same scene")] = 0,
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
    out_console.print(t)


@sim_app.command("run-sequence")
def sim_run_sequence(
    task: Annotated[str, typer.Option(help="task id (see `llmhrc sim tasks`)")],
    seeds: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="number of randomised scenes")] = 10,
    start: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="first seed")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object on stdout")] = False,
    video: Annotated[Path | None, typer.Option(help="write the head camera of the first seed (MP4 or GIF)")] = None,
    weld_fallback: Annotated[bool, typer.Option(help="hold grasped things by a weld instead of friction")] = False,
    library: Annotated[
        Path | None,
        typer.Option("--library", help="use the skills taught into this DMP library (`llmhrc teach`); default: none"),
    ] = None,
) -> None:
    """Run the paper's own motion sequence for TASK on true object poses, over SEEDS scenes.

    With --library, steps the library has taught skills for run them (dmp_publish) instead of the
    basic motion functions (which cannot open the oven or the cabinet).
    """
    from llmhrc.robot.sim.robot import SimConfig
    from llmhrc.runtime.reference import run_reference_trial

    check_task(task)
    config = SimConfig(weld_fallback=weld_fallback)
    skills = _library_skills(library) if library is not None else None
    results = []
    frames: list = []
    with progress_bar() as progress:
        bar = progress.add_task(f"{task}", total=seeds)
        for seed in range(start, start + seeds):
            on_frame = (lambda f: frames.append(f.rgb)) if video is not None and seed == start else None
            results.append(run_reference_trial(task, seed, config=config, on_frame=on_frame, skills=skills))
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
        "library": str(library) if library is not None else None,
        "skills": sorted(skills) if skills else [],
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
    out_console.print(t)
    out_console.print(f"{task}: {successes}/{len(results)} succeeded ({100 * successes / len(results):.0f}%)")


def _library_skills(path: Path) -> dict:
    """Every skill of the DMP library at ``path``, or a clear error."""
    from llmhrc.runtime.reference import library_skills
    from llmhrc.skills.dmp_library import DMPLibrary, DMPLibraryError

    if not path.is_file():
        raise typer.BadParameter(f"no DMP library at {path}: teach skills into it first (`llmhrc teach open_oven`)")
    try:
        with DMPLibrary.open(path) as lib:
            return library_skills(lib)
    except DMPLibraryError as e:
        raise typer.BadParameter(str(e)) from None


@sim_app.command("ros2-bridge")
def sim_ros2_bridge(
    task: Annotated[str, typer.Option(help="task whose kitchen to serve (see `llmhrc sim tasks`)")] = "warm_up_apple",
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed")] = 0,
    start: Annotated[
        list[str] | None, typer.Option(help='a fact set up first, e.g. "inside(apple, microwave)"; repeat for more')
    ] = None,
    max_speed: Annotated[
        float, typer.Option(min=1.0, max=50.0, help="simulated seconds per wall second at most while a goal runs")
    ] = 10.0,
) -> None:
    """Serve the simulated HSR in TASK's kitchen as a ROS 2 robot until Ctrl-C.

    Joint states and odometry at 100 Hz, head RGB-D with CameraInfo at 10 Hz, FollowJointTrajectory
    servers for the arm, head and omni base, a GripperCommand server, named as config.toml's
    robot.ros2 table says (defaults: an HSR-B). Then, in another terminal: llmhrc run --robot ros2 "warm up the apple".
    The domain is ROS_DOMAIN_ID's.
    """
    import os
    import signal

    check_task(task)
    from llmhrc.robot.ros2.dds import ros_available

    missing = ros_available()
    if missing:
        console.print(f"[red]error:[/] {missing}")
        raise typer.Exit(2)
    from llmhrc.core import LlmhrcError
    from llmhrc.core.goals import parse_goal
    from llmhrc.robot.ros2.bridge import SimBridge
    from llmhrc.robot.ros2.mapping import Ros2Mapping
    from llmhrc.runtime.setup import sim_task

    try:
        robot, _ = sim_task(task, seed, parse_goal(list(start or ())))
    except (ValueError, KeyError, LlmhrcError) as e:
        raise typer.BadParameter(str(e), param_hint="--start") from None
    bridge = SimBridge(robot, Ros2Mapping.load(), task=task, seed=seed, max_speed=max_speed)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: bridge.shutdown())
    console.print(
        f"serving {task} (seed {seed}) as a ROS 2 robot on domain {os.environ.get('ROS_DOMAIN_ID', '0')}; Ctrl-C stops"
    )
    try:
        bridge.run()
    finally:
        robot.close()
