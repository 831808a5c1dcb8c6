"""Run a teleoperator on a robot that servos (``robot.abilities.Servoing``) at a fixed rate, recording.

Each tick the driver shows the teleoperator the robot's state, takes its velocity command (clipped
to ``MAX_LINEAR`` / ``MAX_ANGULAR``; a position command becomes the velocity towards it), integrates
it into a commanded grasp-site pose, turns the head where the command says, and hands that
pose to the robot's ``servo`` (the simulated HSR's clips it to the workspace and solves whole-body
IK within joint and velocity limits). Where the robot could not follow (out of reach, too fast),
the command is re-anchored to what it reached, so it never runs ahead of the hand.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from llmhrc.core import Pose
from llmhrc.core.geometry import axis_angle, rot_z, rotvec
from llmhrc.core.plan import GRIPPER_MAX_WIDTH
from llmhrc.robot.abilities import PointsHead, Servoing
from llmhrc.teleop.devices import MAX_ANGULAR, MAX_LINEAR, TeleopCommand, Teleoperator, TeleopState
from llmhrc.teleop.recorder import Recorder

DEFAULT_RATE_HZ = 25.0
MAX_TICK_STRETCH = 3.0  # a step integrates at most this many ticks of velocity
REANCHOR_M = 0.01  # a command further than this from what the IK reached is pulled back to it


@dataclass(frozen=True)
class DriveResult:
    """How a teleoperation session ended."""

    recorder: Recorder
    ticks: int
    seconds: float  # robot time driven
    finished: bool  # the teleoperator said done (False: the time limit ran out or it was stopped)
    limited_ticks: int  # ticks where a limit (reach, velocity, workspace) held the hand back


def _clip(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


def integrate(pose: Pose, linear: np.ndarray, angular: np.ndarray, dt: float) -> Pose:
    """``pose`` moved by a world-frame twist (angular about the pose's own origin) for ``dt`` seconds."""
    p = pose.p + linear * dt
    ang = float(np.linalg.norm(angular)) * dt
    r = pose.rotation if ang < 1e-12 else axis_angle(angular, ang) @ pose.rotation
    return Pose.from_matrix(p, r)


def commanded_width(command: str | float) -> float:
    """The finger gap a gripper command asks for: 0 for a grasp, the maximum for open."""
    if command == "open":
        return GRIPPER_MAX_WIDTH
    if isinstance(command, str):
        return 0.0
    return float(command)


def to_world(cmd: TeleopCommand, base_yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """The command's linear and angular velocity in the world frame, clipped to the limits."""
    lin = np.asarray(cmd.linear, dtype=float)
    ang = np.asarray(cmd.angular, dtype=float)
    if cmd.frame == "base":
        r = rot_z(base_yaw)
        lin, ang = r @ lin, r @ ang
    return _clip(lin, MAX_LINEAR), _clip(ang, MAX_ANGULAR)


def drive(
    robot: Servoing,
    teleop: Teleoperator,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_seconds: float = 120.0,
    recorder: Recorder | None = None,
    on_tick: Callable[[TeleopState, TeleopCommand], None] | None = None,
    realtime: bool = False,
) -> DriveResult:
    """Let ``teleop`` drive ``robot`` until it says done (or ``max_seconds`` of robot time pass), recording.

    ``realtime`` paces the simulation to the wall clock (a person at the keyboard); otherwise it runs
    as fast as it can (the scripted demonstrator).
    """
    dt, control_dt = 1.0 / rate_hz, robot.control_dt
    if abs(dt / control_dt - round(dt / control_dt)) > 1e-6 or dt < control_dt:
        ms = control_dt * 1000
        raise ValueError(f"rate {rate_hz} Hz: the tick must be a multiple of {ms:.0f} ms (e.g. 20, 25 or 50 Hz)")
    rec = recorder or Recorder(rate_hz=rate_hz)
    cmd_pose = robot.commanded_pose()  # where the servos hold the hand: no jump at the first tick
    t_end = robot.time + max_seconds
    ticks = limited = 0
    finished = False
    grip = robot.gripper_target()
    rec.sample(robot.time, cmd_pose, robot.gripper_width(), grip)
    wall0, sim0 = time.monotonic(), robot.time
    t_prev = robot.time
    while robot.time < t_end:
        if robot.stop_event.is_set():
            break
        if realtime:
            ahead = (robot.time - sim0) - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)
        state = TeleopState(robot.time, robot.end_effector_pose(), cmd_pose, robot.gripper_width(), robot.base_pose())
        cmd = teleop.command(state)
        if on_tick is not None:
            on_tick(state, cmd)
        if cmd.mark:
            rec.mark(robot.time)
        if cmd.done:
            finished = True
            break
        if cmd.gripper is not None:
            robot.set_gripper(cmd.gripper)
            grip = commanded_width(cmd.gripper)
        if cmd.head is not None and isinstance(robot, PointsHead):
            robot.point_head(*cmd.head)
        lin, ang = to_world(cmd, state.base[2])
        # the velocities hold over the robot time that really passed: a robot over a network may take
        # longer than a tick per step (the simulator takes exactly one)
        elapsed = float(np.clip(state.time - t_prev, dt, MAX_TICK_STRETCH * dt)) if ticks else dt
        t_prev = state.time
        if cmd.position is not None:  # towards the position, no faster than MAX_LINEAR
            lin = _clip((np.asarray(cmd.position, float) - cmd_pose.p) / elapsed, MAX_LINEAR)
        if cmd.rotation is not None:  # and the rotation, no faster than MAX_ANGULAR
            target = np.asarray(cmd.rotation, float).reshape(3, 3)
            ang = _clip(rotvec(target @ cmd_pose.rotation.T) / elapsed, MAX_ANGULAR)
        cmd_pose = integrate(cmd_pose, lin, ang, elapsed)
        step = robot.servo(cmd_pose, dt)
        if not step.converged or step.limited:
            limited += 1
            if float(np.linalg.norm(step.pose.p - cmd_pose.p)) > REANCHOR_M or not step.converged:
                cmd_pose = step.pose
        ticks += 1
        rec.sample(robot.time, robot.end_effector_pose(), robot.gripper_width(), grip)
    return DriveResult(rec, ticks, ticks * dt, finished, limited)
