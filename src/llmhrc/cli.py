"""The ``llmhrc`` command."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from llmhrc.cli_options import COUNT_MAX, SEED_MAX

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
    Console().print(t)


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

    _check_task(task)
    config = SimConfig(weld_fallback=weld_fallback)
    skills = _library_skills(library) if library is not None else None
    results = []
    frames: list = []
    with _progress() as progress:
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
    Console().print(t)
    Console().print(f"{task}: {successes}/{len(results)} succeeded ({100 * successes / len(results):.0f}%)")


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
) -> None:
    """Teach TASK by teleoperation: try it, demonstrate it, learn DMPs, save them in the DMP library, resume."""
    from llmhrc.runtime.teach import DEMONSTRATORS, TEACH_TASKS
    from llmhrc.runtime.teach import teach as run_teach
    from llmhrc.skills.dmp_library import DMPLibrary, DMPLibraryError
    from llmhrc.teleop.recorder import DemonstrationError

    if task not in TEACH_TASKS:
        raise typer.BadParameter(f"cannot teach {task!r}; choose one of: {', '.join(TEACH_TASKS)}")
    if demonstrator not in DEMONSTRATORS:
        raise typer.BadParameter(f"unknown demonstrator {demonstrator!r}; choose one of: {', '.join(DEMONSTRATORS)}")
    try:
        with DMPLibrary.open(library) as lib:
            report = run_teach(
                task, seed, lib, demonstrator=demonstrator, force=force, on_event=lambda m: console.print(m)
            )
    except DMPLibraryError as e:  # bad input: the library cannot be used
        console.print(f"[red]error:[/] {escape(str(e))}")
        raise typer.Exit(2) from None
    except DemonstrationError as e:
        console.print(f"[red]not taught[/]: {escape(str(e))}")
        raise typer.Exit(1) from None
    if as_json:
        sys.stdout.write(json.dumps(report.to_dict()) + "\n")
    else:
        for edit in report.edits:
            console.print(f"  {edit}")
        verdict = "[green]done[/]" if report.success else f"[red]not done[/]: {report.reason}"
        console.print(f"{task} on scene {seed}: {verdict}; skills: {', '.join(report.skills) or 'none taught'}")
    if not report.success:
        raise typer.Exit(1)


perception_app = typer.Typer(
    help="The detector: render a labelled dataset, train YOLO (needs the train-vision extra), evaluate it.",
    no_args_is_help=True,
)
app.add_typer(perception_app, name="perception")


def _default_dataset() -> Path:
    from llmhrc.core.paths import data_home

    return data_home() / "datasets" / "kitchen"


@perception_app.command("dataset")
def perception_dataset(
    out: Annotated[Path | None, typer.Option(help="dataset folder (default: LLMHRC_HOME/datasets/kitchen)")] = None,
    train: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="training images")] = 1000,
    val: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="validation images")] = 120,
    test: Annotated[
        int, typer.Option(min=1, max=COUNT_MAX, help="held-out test images (scenes training never sees)")
    ] = 200,
) -> None:
    """Render randomised kitchens from the head camera and write YOLO-format boxes from segmentation."""
    from llmhrc.robot.sim import dataset

    root = out or _default_dataset()
    counts = {"train": train, "val": val, "test": test}
    with _progress() as progress:
        bars = {k: progress.add_task(k, total=n) for k, n in counts.items()}
        yaml = dataset.write_yolo_dataset(root, counts, progress=lambda split: progress.advance(bars[split]))
    console.print(f"wrote {sum(counts.values())} images; data file: {yaml}")


@perception_app.command("train")
def perception_train(
    data: Annotated[Path | None, typer.Option(help="data.yaml of a dataset (default: the default dataset's)")] = None,
    epochs: Annotated[int, typer.Option(min=1, max=10_000)] = 35,
    imgsz: Annotated[int, typer.Option(min=32, max=4096, help="training image size")] = 320,
    batch: Annotated[int, typer.Option(min=1, max=1024)] = 16,
    weights_out: Annotated[Path | None, typer.Option(help="where to write the ONNX model")] = None,
) -> None:
    """Train yolov8n from scratch on CPU and export it to ONNX (install with `pip install -e .[train-vision]`)."""
    from llmhrc.core.paths import data_home
    from llmhrc.perception.detectors import DEFAULT_WEIGHTS
    from llmhrc.perception.training import export_onnx, train

    data = data or _default_dataset() / "data.yaml"
    if not data.is_file():
        raise typer.BadParameter(f"{data} does not exist: run `llmhrc perception dataset` first")
    try:
        best = train(data, epochs=epochs, imgsz=imgsz, batch=batch, out_dir=data_home() / "runs")
    except ModuleNotFoundError as e:
        console.print(
            f"[red]{e}[/]: training needs the train-vision extra: "
            "pip install torch==2.13.0 torchvision==0.28.0 ultralytics onnx"
        )
        raise typer.Exit(1) from e
    dest = export_onnx(best, weights_out or DEFAULT_WEIGHTS, imgsz)
    console.print(f"trained {best}; ONNX model: {dest}")


@perception_app.command("eval")
def perception_eval(
    data: Annotated[Path | None, typer.Option(help="dataset folder with a test split")] = None,
    weights: Annotated[
        Path | None, typer.Option(help="ONNX model (default: LLMHRC_YOLO_WEIGHTS or the shipped one)")
    ] = None,
    scenes: Annotated[
        int, typer.Option(min=1, max=COUNT_MAX, help="fresh held-out scenes for the 3-D position error")
    ] = 30,
    out: Annotated[Path, typer.Option(help="JSON file for the results")] = Path("out/perception_eval.json"),
) -> None:
    """mAP50 and mAP50-95 on the held-out split, 3-D error against the AR-marker truth, time per frame."""
    from llmhrc.evaluation.perception import detection_map, position_errors
    from llmhrc.perception.detectors import make_detector

    root = data or _default_dataset()
    if not (root / "images" / "test").is_dir():
        raise typer.BadParameter(f"{root} has no test split: run `llmhrc perception dataset` first")
    yolo = make_detector("yolo", weights)
    seg = make_detector("segmentation")
    result: dict[str, object] = {"weights": str(yolo.weights)}  # type: ignore[attr-defined]
    console.print("detection on the held-out split …")
    # mAP is computed over the whole precision-recall curve: keep low-score detections too
    result["yolo_detection"] = detection_map(make_detector("yolo", weights, conf=0.01), root, "test")
    with _progress() as progress:
        bar = progress.add_task("3-D error", total=scenes)
        result["position_error"] = position_errors(
            {"segmentation": seg, "yolo": yolo}, scenes, progress=lambda: progress.advance(bar)
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    det = result["yolo_detection"]
    pos = result["position_error"]
    console.print(
        f"YOLO mAP50 {det['mAP50']:.3f}, mAP50-95 {det['mAP50_95']:.3f}, {det['ms_per_image_median']} ms/image; "
        f"3-D error median: segmentation {pos['segmentation']['median_mm']} mm, yolo {pos['yolo']['median_mm']} mm; "
        f"written to {out}"
    )


@app.command()
def perceive(
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed")] = 0,
    detector: Annotated[str, typer.Option(help="yolo (default) or segmentation (simulator reference)")] = "yolo",
    weights: Annotated[Path | None, typer.Option(help="ONNX model for yolo")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the scene as JSON on stdout")] = False,
    out: Annotated[Path | None, typer.Option(help="folder for the annotated image")] = None,
) -> None:
    """Scan the table with the head camera in scene SEED and print what perception finds, labelled."""
    from llmhrc.perception.detectors import make_detector
    from llmhrc.runtime.perceive import annotate, scan_scene

    if detector not in ("yolo", "segmentation"):
        raise typer.BadParameter(f"unknown detector {detector!r}: use yolo or segmentation")
    det = make_detector(detector, weights, tiles=True) if detector == "yolo" else make_detector(detector)
    from llmhrc.robot.sim import kitchen
    from llmhrc.robot.sim.robot import SimHSR

    with SimHSR(kitchen.generate(seed)) as robot:
        result = scan_scene(robot, det)
    if out is not None:
        from llmhrc import media

        path = media.save_image(out / f"perceive_{seed}.png", annotate(result))
        console.print(f"wrote {path}")
    objs = [
        {"name": n, "class": p.cls, "position": [round(float(v), 4) for v in p.position], "score": round(p.score, 3)}
        for n, p in result.labelled.items()
    ]
    if as_json:
        sys.stdout.write(json.dumps({"objects": objs}) + "\n")
        return
    t = Table("name", "class", "position (m)", "score")
    for o in objs:
        t.add_row(o["name"], o["class"], ", ".join(f"{v:.3f}" for v in o["position"]), f"{o['score']:.2f}")
    Console().print(t)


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
    from llmhrc.cli_run import print_event
    from llmhrc.core import LlmhrcError
    from llmhrc.planner.backends import make_backend
    from llmhrc.planner.defaults import make_planner
    from llmhrc.runtime.session import Session, SessionConfig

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
                verdict = "[green]success[/]" if state == "done" else f"[red]{state}[/]: {st['reason']}"
                console.print(f"{verdict} in {st['sim_time']:.0f} s simulated, {wall:.0f} s wall")
                console.print(f"video: {video}\nrun log: {st['log']}", highlight=False)
                summary.append({"command": command, "state": state, "reason": st["reason"], "wall_s": round(wall, 1),
                                "sim_s": st["sim_time"], "video": str(video), "log": st["log"]})  # fmt: skip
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
    Console().print(t)
    if any(r.status == "fail" for r in rows):
        raise typer.Exit(1)


def _register_planner() -> None:
    from llmhrc import cli_planner

    app.command("plan")(cli_planner.plan)
    app.command("plan-eval")(cli_planner.plan_eval)
    app.add_typer(cli_planner.planner_app, name="planner")


_register_planner()


def _register_dmp() -> None:
    from llmhrc import cli_dmp

    app.add_typer(cli_dmp.dmp_app, name="dmp")


_register_dmp()


def _register_runtime() -> None:
    from llmhrc import cli_run, cli_serve

    app.command("run")(cli_run.run)
    app.command("serve")(cli_serve.serve)


def _register_eval() -> None:
    from llmhrc import cli_eval

    app.command("eval")(cli_eval.eval_command)


_register_eval()


_register_runtime()


def _progress() -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=not os.environ.get("CI"),
    )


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
