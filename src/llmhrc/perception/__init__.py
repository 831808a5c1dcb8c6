"""Perception: detect objects in RGB, place them in the world from depth, label them, find obstacles."""

from llmhrc.perception.detection import Detection, Detector, WeightsError
from llmhrc.perception.geometry import deproject, robust_depth
from llmhrc.perception.labelling import label_left_to_right
from llmhrc.perception.obstacles import obstacles_between

__all__ = [
    "Detection",
    "Detector",
    "WeightsError",
    "deproject",
    "label_left_to_right",
    "obstacles_between",
    "robust_depth",
]
