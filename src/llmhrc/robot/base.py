"""The contract every robot backend (simulated or real) fulfils."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from llmhrc.core import MotionResult, Pose, Scene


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


class PoseTrajectoryLike(Protocol):
    """A timed end-effector path, as ``llmhrc.dmp.PoseTrajectory`` holds one (world frame)."""

    @property
    def times(self) -> np.ndarray: ...  # (n,) seconds, increasing

    @property
    def positions(self) -> np.ndarray: ...  # (n, 3) metres

    @property
    def quaternions(self) -> np.ndarray: ...  # (n, 4) unit quaternions (w, x, y, z)

    @property
    def gripper(self) -> np.ndarray | None: ...  # (n,) gripper widths in metres, or None


@runtime_checkable
class Robot(Protocol):
    """The basic motion library as a robot backend implements it.

    Every call returns a MotionResult (ok, or failed with a reason) and never hangs;
    joint, velocity and workspace limits are the backend's to enforce. ``target`` and
    ``obj`` are poses or object names resolved through ``scene``.
    """

    def move_to_position(self, target: Pose | str, scene: Scene | None = None) -> MotionResult: ...

    def gripper_control(self, command: str | float) -> MotionResult: ...

    def base_cycle_move(self, radius: float, angle: float = 90.0) -> MotionResult: ...

    def close_move(self, obj: str, scene: Scene | None = None) -> MotionResult: ...

    def rotate_waist(self, degree: float) -> MotionResult: ...

    def look_at(self, target: Pose | str | tuple[float, float, float], scene: Scene | None = None) -> MotionResult: ...

    def follow(self, trajectory: PoseTrajectoryLike, target: str | None = None) -> MotionResult:
        """Follow a timed end-effector path (what ``dmp_publish`` plays); refused before moving when it
        leaves the workspace, is out of reach or would collide. ``target``: the object it manipulates."""
        ...

    def end_effector_pose(self) -> Pose: ...

    def base_pose(self) -> tuple[float, float, float]: ...

    def camera_frame(self) -> CameraFrame: ...
