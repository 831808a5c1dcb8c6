"""What a camera gives: one RGB-D frame with its intrinsics and pose (robots produce it, perception reads it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraFrame:
    """One RGB-D frame from the head camera.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32, metres along the optical axis.
        K: 3x3 intrinsics (OpenCV convention: x right, y down, z forward).
        T_cw: 4x4 camera-to-world transform (P_w = T_cw @ P_c).
        segmentation: (H, W) int32 instance ids (-1: nothing labelled), only where the
            backend can give them (the simulator, for tests and datasets); None otherwise.
        instances: instance id → (instance name, class), for ``segmentation``.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_cw: np.ndarray
    segmentation: np.ndarray | None = None
    instances: dict[int, tuple[str, str]] | None = None
