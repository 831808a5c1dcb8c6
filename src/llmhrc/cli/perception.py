"""``llmhrc perception`` (the detector's dataset, training and evaluation) and ``llmhrc perceive``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from llmhrc.cli.common import COUNT_MAX, SEED_MAX, console, out_console, progress_bar

perception_app = typer.Typer(
    help="The detector: render a labelled dataset, train YOLO (needs the train-vision extra), evaluate it.",
    no_args_is_help=True,
)


def _default_dataset() -> Path:
    from llmhrc.core.paths import data_home

    return data_home() / "datasets" / "kitchen"


@perception_app.command("dataset")
def perception_dataset(
    out: Annotated[Path | None, typer.Option(help="dataset folder (default: LLMHRC_HOME/datasets/kitchen)")] = None,
    train: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="training images")] = 1500,
    val: Annotated[int, typer.Option(min=1, max=COUNT_MAX, help="validation images")] = 120,
    test: Annotated[
        int, typer.Option(min=1, max=COUNT_MAX, help="held-out test images (scenes training never sees)")
    ] = 200,
    test_staged: Annotated[
        int,
        typer.Option(
            min=0, max=COUNT_MAX, help="held-out images of staged scenes: things inside containers, behind others"
        ),
    ] = 200,
) -> None:
    """Render randomised kitchens from the head camera and write YOLO-format boxes from segmentation.

    Half the training scenes are staged as the runtime meets them: things inside the storage box, the
    bowl or an open appliance, and things standing behind others.
    """
    from llmhrc.robot.sim import dataset

    root = out or _default_dataset()
    counts = {"train": train, "val": val, "test": test, "test_staged": test_staged}
    counts = {k: n for k, n in counts.items() if n}
    with progress_bar() as progress:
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
    start: Annotated[
        str,
        typer.Option(
            "--from", help="'shipped' (fine-tune the shipped model), 'scratch', or an ONNX model to fine-tune"
        ),
    ] = "shipped",
) -> None:
    """Fine-tune yolov8n (or train it from scratch) on CPU and export it to ONNX.

    Needs the train-vision extra: `pip install -e .[train-vision]`.
    """
    from llmhrc.core.paths import data_home
    from llmhrc.perception.detectors import DEFAULT_WEIGHTS
    from llmhrc.perception.training import export_onnx, train

    data = data or _default_dataset() / "data.yaml"
    if not data.is_file():
        raise typer.BadParameter(f"{data} does not exist: run `llmhrc perception dataset` first")
    init = None if start == "scratch" else DEFAULT_WEIGHTS if start == "shipped" else Path(start)
    if init is not None and not init.is_file():
        raise typer.BadParameter(f"--from {start}: {init} is not a file; use shipped, scratch or an ONNX model")
    try:
        best = train(data, epochs=epochs, imgsz=imgsz, batch=batch, out_dir=data_home() / "runs", start=init)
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
    baseline: Annotated[
        Path | None, typer.Option(help="a second ONNX model measured side by side on the same images")
    ] = None,
    scenes: Annotated[
        int, typer.Option(min=0, max=COUNT_MAX, help="fresh held-out scenes for the 3-D position error (0: none)")
    ] = 30,
    out: Annotated[Path, typer.Option(help="JSON file for the results")] = Path("out/perception_eval.json"),
) -> None:
    """mAP50 and mAP50-95 on the held-out splits (plain and staged), 3-D error against the AR-marker
    truth, time per frame; with --baseline, the same detection figures for a second model."""
    from llmhrc.evaluation.perception import detection_map, position_errors
    from llmhrc.perception.detectors import make_detector

    root = data or _default_dataset()
    if not (root / "images" / "test").is_dir():
        raise typer.BadParameter(f"{root} has no test split: run `llmhrc perception dataset` first")
    if baseline is not None and not baseline.is_file():
        raise typer.BadParameter(f"--baseline {baseline} is not a file")
    splits = [s for s in ("test", "test_staged") if (root / "images" / s).is_dir()]

    def detection(model: Path | None) -> dict[str, object]:
        # mAP is computed over the whole precision-recall curve: keep low-score detections too
        det = make_detector("yolo", model, conf=0.01)
        found = {"weights": str(det.weights)}  # type: ignore[attr-defined]
        for split in splits:
            console.print(f"detection on the held-out split {split!r} with {Path(found['weights']).name} …")
            found[split] = detection_map(det, root, split)
        return found

    result: dict[str, object] = {"yolo_detection": detection(weights)}
    if baseline is not None:
        result["baseline_detection"] = detection(baseline)
    if scenes:
        yolo, seg = make_detector("yolo", weights), make_detector("segmentation")
        with progress_bar() as progress:
            bar = progress.add_task("3-D error", total=scenes)
            result["position_error"] = position_errors(
                {"segmentation": seg, "yolo": yolo}, scenes, progress=lambda: progress.advance(bar)
            )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    t = Table("model", *(f"{s} mAP50 / mAP50-95" for s in splits), "ms/image")
    for key in ("yolo_detection", "baseline_detection"):
        if key in result:
            r = result[key]
            cells = [f"{r[s]['mAP50']:.3f} / {r[s]['mAP50_95']:.3f}" for s in splits]  # type: ignore[index]
            t.add_row(Path(r["weights"]).name, *cells, str(r[splits[0]]["ms_per_image_median"]))  # type: ignore[index]
    out_console.print(t)
    if "position_error" in result:
        pos = result["position_error"]
        console.print(
            f"3-D error median: segmentation {pos['segmentation']['median_mm']} mm, "  # type: ignore[index]
            f"yolo {pos['yolo']['median_mm']} mm"  # type: ignore[index]
        )
    console.print(f"written to {out}")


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
    out_console.print(t)
