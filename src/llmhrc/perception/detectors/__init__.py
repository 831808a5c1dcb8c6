"""Detector plug-ins: ``yolo`` (ONNX, the default) and ``segmentation`` (simulator masks, reference only)."""

from __future__ import annotations

from pathlib import Path

from llmhrc.core.config import setting
from llmhrc.perception.detection import Detector

DEFAULT_WEIGHTS = Path(__file__).resolve().parent.parent / "models" / "kitchen_yolov8n.onnx"


ENV_WEIGHTS = "LLMHRC_YOLO_WEIGHTS"


def default_weights() -> Path:
    """``LLMHRC_YOLO_WEIGHTS``, else ``[perception] weights`` of the config file, else the shipped model."""
    given = setting("perception", "weights", ENV_WEIGHTS)
    return Path(str(given)).expanduser() if given else DEFAULT_WEIGHTS


def make_detector(kind: str = "yolo", weights: Path | None = None, **kwargs: float | bool) -> Detector:
    """A detector by name: ``yolo`` (weights: ONNX file) or ``segmentation``."""
    if kind == "yolo":
        from llmhrc.perception.detectors.yolo import YoloOnnxDetector

        return YoloOnnxDetector(weights or default_weights(), **kwargs)
    if kind == "segmentation":
        from llmhrc.perception.detectors.segmentation import SegmentationDetector

        return SegmentationDetector()
    raise ValueError(f"unknown detector {kind!r}: use 'yolo' or 'segmentation'")
