"""Run motion calls and sub-tasks on any ``Robot``, resolving names through a fresh scene.

``dmp_publish(NAME)`` plays a taught skill: its DMP is rolled out from the hand's current pose to
the skill's goal in its target's *current* frame (the demonstration is stored relative to that
frame, so the skill follows the oven when the oven has moved) and the robot follows the result.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from llmhrc.core import Failure, InvalidArgumentError, MotionCall, MotionResult, Pose, Scene, SubTask
from llmhrc.core.catalog import APPLIANCES, Kind, kind_of_label
from llmhrc.core.geometry import axis_angle, rot_z
from llmhrc.dmp import CartesianDMP, PoseTrajectory, from_frame, pose_to_frame
from llmhrc.robot.abilities import Gazes
from llmhrc.robot.base import Robot
from llmhrc.skills import bind
from llmhrc.skills.learned import DMP_PUBLISH


class PlayableSkill(Protocol):
    """What ``dmp_publish`` needs of a taught skill (``skills.dmp_library.StoredSkill`` has it)."""

    @property
    def name(self) -> str: ...

    @property
    def target(self) -> str: ...

    @property
    def dmp(self) -> CartesianDMP: ...

    @property
    def demo(self) -> PoseTrajectory: ...


def door_angle_of(scene: Scene, appliance: str) -> float:
    """An appliance's door angle (radians, 0 closed) from where its handle is (the catalog's door geometry)."""
    g = APPLIANCES[scene.get(appliance).cls]
    o = scene.get(appliance)
    local = rot_z(-o.yaw) @ (scene.get(f"{appliance}_handle").p - o.p)
    out = g.door_thickness + g.handle_standoff
    if g.hinge == "bottom":
        v = local - np.array([0.0, g.width / 2.0 - g.door_width / 2.0, g.wall])
        theta = np.arctan2(v[2], v[0]) - np.arctan2(g.handle_offset, -out)
    else:
        v = local - np.array([0.0, g.width / 2.0, 0.0])
        theta = np.arctan2(-g.handle_offset, -out) - np.arctan2(v[1], v[0])
    return float((theta + np.pi) % (2.0 * np.pi) - np.pi)


def target_frame(scene: Scene, target: str) -> Pose:
    """The current frame of ``target`` in ``scene``, which taught skills are stored relative to.

    An object's frame is its position turned by its yaw; a handle's is the handle's position
    oriented like its door (the appliance's frame turned about the hinge by the door's angle), so a
    skill recorded against a door ajar at one angle finds the handle at another.
    """
    o = scene.get(target)
    rot = rot_z(o.yaw)
    if kind_of_label(target) is Kind.HANDLE:
        appliance = target.removesuffix("_handle")
        g = APPLIANCES[scene.get(appliance).cls]
        a = scene.get(appliance)
        axis = np.array([0.0, -1.0, 0.0]) if g.hinge == "bottom" else np.array([0.0, 0.0, -1.0])
        rot = rot_z(a.yaw) @ axis_angle(axis, door_angle_of(scene, appliance))
    return Pose.from_matrix(o.p, rot)


def skill_trajectory(skill: PlayableSkill, start: Pose, scene: Scene) -> PoseTrajectory:
    """The world-frame trajectory of ``skill`` from ``start`` to its goal in its target's current frame.

    The gripper plays the demonstration's commanded widths at the same phase (open and close are
    steps; the DMP's smooth gripper channel would close early).
    """
    frame = target_frame(scene, skill.target)
    p0, q0 = pose_to_frame(start.position, start.quaternion, frame.position, frame.quaternion)
    traj = skill.dmp.rollout(np.concatenate([p0, q0]), duration=skill.dmp.duration)
    demo = skill.demo
    if demo.gripper is not None and len(demo.times) > 1:
        span = float(demo.times[-1] - demo.times[0])
        phase = (np.asarray(demo.times) - demo.times[0]) / span
        at = traj.times / traj.times[-1]
        idx = np.clip(np.searchsorted(phase, at, side="right") - 1, 0, len(phase) - 1)
        traj = replace(traj, gripper=np.asarray(demo.gripper, dtype=float)[idx])
    return from_frame(traj, frame.position, frame.quaternion)


def _dmp_publish(robot: Robot, call: MotionCall, scene: Scene, skills: Mapping[str, PlayableSkill]) -> MotionResult:
    name = str(call.args[0]) if call.args else ""
    skill = skills.get(name)
    if skill is None:
        known = ", ".join(sorted(skills)) or "none (no DMP library given)"
        return MotionResult.failed(
            Failure.UNREACHABLE,
            f"{call}: no learned skill {name!r}; learned skills: {known}. Teach it (`llmhrc teach`) "
            "or pass the DMP library that holds it (--library)",
        )
    if skill.target not in scene:
        return MotionResult.failed(
            Failure.UNREACHABLE, f"{call}: the skill is relative to {skill.target!r}, which the scene does not hold"
        )
    traj = skill_trajectory(skill, robot.end_effector_pose(), scene)
    if isinstance(robot, Gazes):  # the head watches what the skill works on
        robot.gaze = scene.get(skill.target).p
    res = robot.follow(traj, skill.target)
    if res.ok:
        return MotionResult.success(f"played {name}", res.duration)
    return MotionResult.failed(res.failure or Failure.UNREACHABLE, f"{name}: {res.detail}", res.duration)


def execute_call(
    robot: Robot, call: MotionCall, scene: Scene, skills: Mapping[str, PlayableSkill] | None = None
) -> MotionResult:
    """Validate ``call`` against the basic library (and ``dmp_publish`` of ``skills``) and run it."""
    skills = skills or {}
    name = call.name
    if name == DMP_PUBLISH.name:
        if len(call.args) != 1:
            raise InvalidArgumentError(f"{call}: {DMP_PUBLISH.signature()} takes the name of one learned skill")
        return _dmp_publish(robot, call, scene, skills)  # an unknown name is a failed result, with the reason
    args = bind(call, scene.names())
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
    skills: Mapping[str, PlayableSkill] | None = None,
) -> SequenceResult:
    """Run sub-tasks in order, re-reading the scene before each; stop at the first failed call.

    ``skills``: the taught skills ``dmp_publish`` may play, by name.
    """
    out = SequenceResult()
    for st in subtasks:
        scene = scene_source()
        for call in st.calls:
            if call.name == DMP_PUBLISH.name:
                scene = scene_source()  # a taught skill needs its target where it is now
            rec = CallRecord(st.description, call, execute_call(robot, call, scene, skills))
            out.records.append(rec)
            if on_call:
                on_call(rec)
            if not rec.result.ok:
                return out
    return out
