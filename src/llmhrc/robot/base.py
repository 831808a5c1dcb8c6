"""The contract every robot backend (simulated or real) fulfils."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from llmhrc.core import CameraFrame, MotionResult, Pose, Scene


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

    The lifecycle: a backend is connected when constructed, ``close`` releases it (cameras, sockets,
    the renderer), and ``time`` is its clock in seconds (simulated or wall). Abilities beyond these are
    the protocols of ``robot.abilities``.
    """

    @property
    def time(self) -> float: ...

    def close(self) -> None: ...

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
