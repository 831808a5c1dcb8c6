"""Detections and the detector contract."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from llmhrc.core import LlmhrcError
from llmhrc.core.camera import CameraFrame


class WeightsError(LlmhrcError, RuntimeError):
    """A detector's weights file is missing or cannot be loaded."""


@dataclass(frozen=True)
class Detection:
    """One object found in an image.

    Attributes:
        cls: class name.
        box: (x1, y1, x2, y2) in pixels.
        score: confidence in [0, 1].
        mask: optional (H, W) bool mask of the object's pixels.
    """

    cls: str
    box: tuple[float, float, float, float]
    score: float
    mask: np.ndarray | None = None

    @property
    def center(self) -> tuple[float, float]:
        return ((self.box[0] + self.box[2]) / 2.0, (self.box[1] + self.box[3]) / 2.0)


class Detector(ABC):
    """Turns an RGB image (with the rest of a camera frame) into detections."""

    name: str = "detector"

    @abstractmethod
    def detect(self, frame: CameraFrame) -> list[Detection]:
        """Detections in ``frame`` (a ``robot.CameraFrame``); an empty list when nothing is found."""

    def for_rescan(self, where: Sequence[np.ndarray] = ()) -> Detector:
        """The detector for a scan of objects already found (a rescan keeps an object it does not see
        where it was), to see well at ``where`` (world points: the objects a sub-task works on): this
        one, unless a cheaper pass does as well."""
        return self
