"""Boxes from the simulator's instance segmentation: the reference YOLO is measured against."""

from __future__ import annotations

import numpy as np

from llmhrc.core import LlmhrcError
from llmhrc.core.camera import CameraFrame
from llmhrc.perception.detection import Detection, Detector

MIN_PIXELS = 30


class SegmentationDetector(Detector):
    """Turns each labelled instance's visible mask into a box (score 1). Simulator only; never the default."""

    name = "segmentation"

    def detect(self, frame: CameraFrame) -> list[Detection]:
        seg = frame.segmentation
        instances = frame.instances
        if seg is None or instances is None:
            raise LlmhrcError(
                "the segmentation detector needs a frame with instance segmentation "
                "(camera_frame(segmentation=True) in the simulator); use the yolo detector on real cameras"
            )
        out = []
        for i, (_, cls) in sorted(instances.items()):
            mask = seg == i
            n = int(mask.sum())
            if n < MIN_PIXELS:
                continue
            ys, xs = np.nonzero(mask)
            box = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
            out.append(Detection(cls, box, 1.0, mask))
        return out
