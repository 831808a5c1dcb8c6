"""Perception: detect objects in RGB, place them in the world from depth, track their labels, find obstacles."""

from llmhrc.perception.detection import Detection, Detector, WeightsError
from llmhrc.perception.geometry import deproject, robust_depth
from llmhrc.perception.obstacles import obstacles_between

__all__ = [
    "Detection",
    "Detector",
    "WeightsError",
    "deproject",
    "obstacles_between",
    "robust_depth",
]
