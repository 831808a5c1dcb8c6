"""Abilities a robot backend may have beyond the basic library, each a protocol the runtime checks with
``isinstance`` (in place of probing attributes): what it lacks, the runtime does without or refuses clearly.

The simulated HSR has them all. A real backend declares what it can by implementing the members.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from llmhrc.core import MotionResult, Pose, Scene
from llmhrc.core.camera import CameraFrame
from llmhrc.robot.targets import Held


@dataclass(frozen=True)
class ServoStep:
    """What one teleoperation step (``Servoing.servo``) reached.

    Attributes:
        pose: the grasp-site pose of the new joint targets.
        converged: the IK reached the commanded pose (False: out of reach or clipped).
        limited: a joint velocity limit shortened the step.
        clipped: the commanded pose lay outside the workspace and was clipped to it.
    """

    pose: Pose
    converged: bool
    limited: bool
    clipped: bool


@runtime_checkable
class Servoing(Protocol):
    """Follows a hand pose commanded tick by tick (teleoperation), and says where the servos hold it."""

    control_dt: float  # seconds: a teleoperation tick is a whole number of these
    stop_event: threading.Event

    @property
    def time(self) -> float: ...

    def commanded_pose(self) -> Pose: ...

    def servo(self, pose: Pose, duration: float) -> ServoStep: ...

    def set_gripper(self, command: str | float) -> None: ...

    def gripper_target(self) -> float: ...

    def gripper_width(self) -> float: ...

    def end_effector_pose(self) -> Pose: ...

    def base_pose(self) -> tuple[float, float, float]: ...


@runtime_checkable
class HoldsStill(Protocol):
    """Holds every joint where it is (after a failed step, a stop, or for a person to look)."""

    def hold(self) -> None: ...


def hold_still(robot: object) -> None:
    """Hold ``robot`` where it is, where it can (``HoldsStill``); a robot that cannot is left as it is."""
    if isinstance(robot, HoldsStill):
        robot.hold()


@runtime_checkable
class KnowsGrasp(Protocol):
    """Knows what its gripper holds (None: nothing), so that the held object is never an obstacle."""

    @property
    def held(self) -> Held | None: ...


@runtime_checkable
class PlansReach(Protocol):
    """Says where its base will stand to reach a target (Algorithm 2's triangle starts there)."""

    def reach_base(self, target: str, scene: Scene) -> tuple[float, float, float]: ...


@runtime_checkable
class SetsDown(Protocol):
    """Sets what it holds down on the table: the reachable area, and the hand's pose over a spot in it."""

    def table_area(self) -> tuple[tuple[float, float], tuple[float, float]]: ...

    def table_place_pose(self, x: float, y: float) -> Pose: ...


@runtime_checkable
class HandsOver(Protocol):
    """Holds an object out to the person in front of it."""

    def handover_pose(self) -> Pose: ...


@runtime_checkable
class Gazes(Protocol):
    """Keeps its head on a point while it moves (None: the head stays where it is)."""

    gaze: object


@runtime_checkable
class PointsHead(Protocol):
    """Turns its head to a pan and tilt without waiting (a person's head in VR turns it)."""

    def point_head(self, pan: float, tilt: float) -> tuple[float, float]: ...


@runtime_checkable
class MovesViewpoint(Protocol):
    """Moves its head camera to another viewpoint for a second look: a base pose and a lift height."""

    def viewpoint(self) -> tuple[tuple[float, float, float], float]: ...  # (base x, y, yaw), lift (m)

    def lift_range(self) -> tuple[float, float]: ...

    def camera_from(self, base: tuple[float, float, float], lift: float) -> np.ndarray: ...  # (x, y, z) there

    def move_viewpoint(self, base: tuple[float, float, float], lift: float) -> MotionResult: ...


@runtime_checkable
class StreamsStereo(Protocol):
    """Calls each of ``on_stereo`` with its stereo pair (left, right RGB) while any listen (VR)."""

    on_stereo: list[Callable[[np.ndarray, np.ndarray], None]]


@runtime_checkable
class StepsWhileHeld(Protocol):
    """Goes on while a pause holds it: the head turns (a person in VR looks around), the rest holds."""

    control_dt: float  # seconds a held step stands for

    def step_held(self, head: tuple[float, float] | None = None) -> None: ...


@runtime_checkable
class Snapshots(Protocol):
    """Saves its whole state and goes back to it (a simulator can; teaching restarts a sub-task from it)."""

    def snapshot(self) -> object: ...

    def restore(self, snap: object) -> None: ...


@runtime_checkable
class Settles(Protocol):
    """Lets the world come to rest for ``seconds`` before the goal is checked."""

    def settle(self, seconds: float) -> None: ...


def settle(robot: object, seconds: float) -> None:
    """Let ``robot``'s world come to rest for ``seconds`` where it can (``Settles``); a real world
    simply is where it is."""
    if isinstance(robot, Settles):
        robot.settle(seconds)


@runtime_checkable
class StreamsFrames(Protocol):
    """Calls each of ``on_frame`` with every head-camera frame it renders while it moves (the live view)."""

    on_frame: list[Callable[[CameraFrame], None]]


@runtime_checkable
class Stoppable(Protocol):
    """Stops at its next control step when asked, from any thread; latches an emergency stop.

    Its control loop calls each of ``on_tick`` once per step (pause and real-time pacing hook in
    there) and holds once ``stop_event`` is set. A Session runs only a robot that has this.
    """

    stop_event: threading.Event
    on_tick: list[Callable[[], None]]

    def stop_observed_at(self) -> float | None: ...  # perf_counter() of the tick that held, None if not yet

    def emergency_stop(self) -> None: ...

    def reset_stop(self) -> None: ...

    @property
    def time(self) -> float: ...
