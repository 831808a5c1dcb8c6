"""Train the kitchen YOLO detector with ultralytics (the ``train-vision`` extra), offline: from
scratch, or fine-tuned from an ONNX model (the shipped one) rebuilt by ``onnx_import``.

ultralytics is kept off the network (``YOLO_OFFLINE``, no auto-install, a local font)
and PyPI's torchvision, which fails to import beside the CPU torch build
(``operator torchvision::nms does not exist``), gets a pure-torch NMS registered for
that operator before it is imported. Nothing here is needed at run time: inference
uses the exported ONNX model with onnxruntime.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from llmhrc.core.paths import data_home
from llmhrc.torch_compat import register_torch_nms

MODEL_CONFIG = "yolov8n.yaml"  # built from the config, no pretrained weights


def offline_environment(config_dir: Path) -> None:
    """Settings that keep ultralytics from downloading anything."""
    config_dir.mkdir(parents=True, exist_ok=True)
    os.environ["YOLO_OFFLINE"] = "true"
    os.environ["YOLO_AUTOINSTALL"] = "false"
    os.environ["YOLO_CONFIG_DIR"] = str(config_dir)
    os.environ.setdefault("OMP_NUM_THREADS", str(os.cpu_count() or 2))
    font_dir = config_dir / "Ultralytics"
    font_dir.mkdir(exist_ok=True)
    if not (font_dir / "Arial.ttf").exists():
        import matplotlib

        ttf = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
        shutil.copy(ttf, font_dir / "Arial.ttf")


def train(
    data_yaml: Path,
    *,
    epochs: int,
    imgsz: int,
    batch: int,
    out_dir: Path,
    workers: int = 2,
    patience: int = 50,
    start: Path | None = None,
) -> Path:
    """Train from scratch, or fine-tune from the ONNX model ``start``; returns the best ``.pt`` weights."""
    offline_environment(data_home() / "ultralytics")
    register_torch_nms()
    from ultralytics import YOLO

    if start is None:
        model = YOLO(MODEL_CONFIG)
        tuning: dict[str, object] = {"pretrained": False}
    else:
        from llmhrc.perception.onnx_import import STAT_IMAGES, model_from_onnx, save_checkpoint

        images = sorted((data_yaml.parent / "images" / "train").glob("*.jpg"))
        rebuilt, _ = model_from_onnx(start, images[:: max(1, len(images) // STAT_IMAGES)])
        model = YOLO(str(save_checkpoint(rebuilt, out_dir / "start" / f"{start.stem}.pt")))
        # a fine-tune: a short warm-up from weights that already detect
        tuning = {"pretrained": True, "warmup_epochs": 1.0}
    model.train(
        data=str(data_yaml),
        epochs=epochs,
        imgsz=imgsz,
        batch=batch,
        device="cpu",
        workers=workers,
        project=str(out_dir),
        name="train",
        exist_ok=True,
        plots=False,
        amp=False,
        patience=patience,
        verbose=False,
        mosaic=1.0,
        close_mosaic=max(1, epochs // 10),
        fliplr=0.0,
        **tuning,
    )
    return out_dir / "train" / "weights" / "best.pt"


def export_onnx(weights: Path, dest: Path, imgsz: int) -> Path:
    """Export trained weights to ONNX (opset that onnxruntime runs), copied to ``dest``."""
    offline_environment(data_home() / "ultralytics")
    register_torch_nms()
    from ultralytics import YOLO

    path = Path(YOLO(str(weights)).export(format="onnx", imgsz=imgsz, simplify=False, dynamic=False))
    dest.parent.mkdir(parents=True, exist_ok=True)
    if path.resolve() != dest.resolve():
        shutil.copy(path, dest)
    return dest
