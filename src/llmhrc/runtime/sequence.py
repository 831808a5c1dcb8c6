"""Run motion calls and sub-tasks on any ``Robot``, resolving names through a fresh scene."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from llmhrc.core import MotionCall, MotionResult, Scene, SubTask
from llmhrc.robot.base import Robot
from llmhrc.skills import bind


def execute_call(robot: Robot, call: MotionCall, scene: Scene) -> MotionResult:
    """Validate ``call`` against the basic library and run it."""
    args = bind(call, scene.names())
    name = call.name
    if name == "move_to_position":
        return robot.move_to_position(str(args["target"]), scene)
    if name == "gripper_control":
        return robot.gripper_control(args["command"])
    if name == "base_cycle_move":
        return robot.base_cycle_move(float(args["radius"]), float(args["angle"]))
    if name == "close_move":
        return robot.close_move(str(args["object"]), scene)
    if name == "rotate_waist":
        return robot.rotate_waist(float(args["degree"]))
    if name == "look_at":
        return robot.look_at(str(args["target"]), scene)
    raise AssertionError(f"bind() accepted {name!r} but no robot method is mapped to it")


@dataclass(frozen=True)
class CallRecord:
    subtask: str
    call: MotionCall
    result: MotionResult


@dataclass
class SequenceResult:
    records: list[CallRecord] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r.result.ok for r in self.records)

    @property
    def first_failure(self) -> CallRecord | None:
        return next((r for r in self.records if not r.result.ok), None)


def run_subtasks(
    robot: Robot,
    subtasks: Sequence[SubTask],
    scene_source: Callable[[], Scene],
    *,
    on_call: Callable[[CallRecord], None] | None = None,
) -> SequenceResult:
    """Run sub-tasks in order, re-reading the scene before each; stop at the first failed call."""
    out = SequenceResult()
    for st in subtasks:
        scene = scene_source()
        for call in st.calls:
            rec = CallRecord(st.description, call, execute_call(robot, call, scene))
            out.records.append(rec)
            if on_call:
                on_call(rec)
            if not rec.result.ok:
                return out
    return out
