"""``Ros2Robot``: the HSR's basic motion library (``sim.motions``) on a ROS 2 robot.

Motions are planned here, on our robot model (whole-body IK, velocity limits), and carried out by
the robot's ros2_control controllers as ``FollowJointTrajectory`` goals (arm, base, head) and
``GripperCommand`` goals. Joint states and odometry give the robot's state; the camera's pose
comes from them through our model's forward kinematics. Every wait is bounded: an aborted goal,
a timeout, a dead controller or a robot that stopped publishing is a failed ``MotionResult`` with
the reason, and the robot is left holding.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from llmhrc.core import Failure, InvalidArgumentError, MotionResult, Pose
from llmhrc.core.camera import CameraFrame
from llmhrc.core.plan import GRIPPER_COMMANDS, GRIPPER_MAX_WIDTH
from llmhrc.robot.ros2.convert import set_stamp, timed_points
from llmhrc.robot.ros2.link import GoalOutcome, RobotLinkError, Ros2Link
from llmhrc.robot.ros2.mapping import ARM, BASE, HEAD, Ros2Mapping
from llmhrc.robot.sim import hsr_model, kitchen
from llmhrc.robot.sim.camera import HeadCamera
from llmhrc.robot.sim.ik import WholeBodyIK
from llmhrc.robot.sim.motions import MAX_MOTION_S, HsrMotions
from llmhrc.robot.targets import Held

CONTROL_DT = 0.01  # seconds: the teleoperation tick unit and the shortest trajectory segment
POLL_S = 0.002  # wall seconds between checks while a goal runs (stop is seen within this)
PAUSE_HOLD_S = 0.15  # an on_tick call blocking this long is a pause: the robot holds until it returns
GOAL_MARGIN_S = 5.0  # robot seconds a trajectory may run past its own length before it times out
GRASP_LOST_S = 0.15
EMPTY_GRIP = 0.004  # metres: fingers closed this far hold nothing
FRAME_WAIT_S = 3.0  # wall seconds camera_frame waits for an image taken after the call
LIVE_VIEW_HZ = 5.0
HEAD_HOLD_S = 0.3  # seconds a head goal without a wait holds its end
HELD_HEAD_STEP = 0.005  # radians: while paused, a new head goal once the wanted head moved this much


class _HeadModel:
    """Our HSR model with its head and camera, for the camera's pose from joint values."""

    def __init__(self) -> None:
        xml = f"""<mujoco model="hsr_fk"><compiler angle="radian"/>
          <default>{hsr_model.ROBOT_CLASS_DEFAULTS}</default>
          <worldbody>{hsr_model.robot_body_xml()}</worldbody></mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.camera = HeadCamera(self.model)
        self._adr = {n: int(self.model.joint(n).qposadr[0]) for n in (*hsr_model.IK_JOINTS, "torso_lift", *HEAD)}

    def camera_pose(self, q: np.ndarray, head: tuple[float, float]) -> np.ndarray:
        d = self.data
        for name, v in zip(hsr_model.IK_JOINTS, q):
            d.qpos[self._adr[name]] = v
        d.qpos[self._adr["torso_lift"]] = 0.5 * q[3]  # the HSR's torso rises with its arm lift
        d.qpos[self._adr["head_pan"]], d.qpos[self._adr["head_tilt"]] = head
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        return self.camera.pose(d)


class _StereoListeners(list):
    """``on_stereo`` of a robot with a stereo pair: the link subscribes to the pair while it is not
    empty (``StereoView`` appends and removes; nothing else changes it)."""

    def __init__(self, link: Ros2Link) -> None:
        super().__init__()
        self._link = link

    def _deliver(self, left: np.ndarray, right: np.ndarray) -> None:
        for cb in list(self):
            cb(left, right)

    def append(self, cb: Callable[[np.ndarray, np.ndarray], None]) -> None:
        super().append(cb)
        if len(self) == 1:
            self._link.watch_stereo(self._deliver)

    def remove(self, cb: Callable[[np.ndarray, np.ndarray], None]) -> None:
        super().remove(cb)
        if not self:
            with contextlib.suppress(RobotLinkError):  # the link closed: nothing to unsubscribe
                self._link.watch_stereo(None)


class Ros2Robot(HsrMotions):
    """The HSR (or a robot mapped onto it, see ``mapping``) over ROS 2.

    Args:
        mapping: topics, actions and joint names (default: ``Ros2Mapping.load()``).
        link: an open ``Ros2Link`` to use (default: one made for ``mapping``).

    Raises:
        RobotLinkError: ROS 2 is not installed, or the robot did not come up in ``ready_timeout_s``.
    """

    control_dt = CONTROL_DT

    def __init__(self, mapping: Ros2Mapping | None = None, *, link: Ros2Link | None = None) -> None:
        self.mapping = mapping or Ros2Mapping.load()
        self.link = link or Ros2Link(self.mapping)
        try:
            self.link.wait_ready()
        except Exception:
            self.link.close()
            raise
        self.ik = WholeBodyIK(kitchen.BASE_X_MAX)
        self._fk = WholeBodyIK(kitchen.BASE_X_MAX)
        self._fk_lock = threading.Lock()
        self._head_model = _HeadModel()
        self.held: Held | None = None
        self._grasp_candidate = None
        self.gaze: np.ndarray | None = None
        self.stop_event = threading.Event()
        self.estopped = False
        self._stop_seen: float | None = None
        self.on_tick: list[Callable[[], None]] = []
        self.on_frame: list[Callable[[CameraFrame], None]] = []
        self.on_close: list[Callable[[], None]] = []  # after the link is closed (e.g. stop a bridge)
        if self.link.mapping.has_stereo:  # robot.abilities.StreamsStereo only where the mapping names the pair
            self.on_stereo = _StereoListeners(self.link)
        self._active: list[Any] = []  # goal handles in flight
        self._active_lock = threading.Lock()
        self._yaw = self.link.odom()[3]
        self._q_cmd = self.q()
        self._grip_cmd = self.gripper_width()
        self._last_view = 0.0
        self._last_tick = 0.0
        self._paused = False
        self._held_head: tuple[float, float] | None = None
        self._tick_since: float | None = None
        self._closed = threading.Event()
        threading.Thread(target=self._watch, name="ros2-pause-watch", daemon=True).start()

    # ------------------------------------------------------------------ state

    @property
    def time(self) -> float:
        """The robot's clock: the stamp of its latest joint state (simulated time from the bridge)."""
        return self.link.joints().stamp

    def _speed(self) -> float:
        return self.mapping.speed

    def _joint(self, ours: str, sample: dict[str, float] | None = None) -> float:
        pos = sample if sample is not None else self.link.joints().positions
        name = self.mapping.joint(ours)
        if name not in pos:
            raise RobotLinkError(
                f"the robot's joint states have no {name!r} (our {ours}); map it in [robot.ros2] joints"
            )
        return float(pos[name])

    def q(self) -> np.ndarray:
        _, x, y, yaw = self.link.odom()
        # odometry's yaw is wrapped to (-pi, pi]; ours is continuous, so keep it near the last
        yaw = self._yaw + (yaw - self._yaw + np.pi) % (2 * np.pi) - np.pi
        self._yaw = yaw
        pos = self.link.joints().positions
        return np.array([x, y, yaw, *(self._joint(n, pos) for n in ARM)])

    def _q_command(self) -> np.ndarray:
        return self._q_cmd.copy()

    def end_effector_pose(self) -> Pose:
        return self._forward(self.q())

    def commanded_pose(self) -> Pose:
        return self._forward(self._q_command())

    def _forward(self, q: np.ndarray) -> Pose:
        # its own model: any thread may ask (the supervisor's status) while the IK solves a motion
        with self._fk_lock:
            return self._fk.forward(q)

    def base_pose(self) -> tuple[float, float, float]:
        q = self.q()
        return float(q[0]), float(q[1]), float(q[2])

    def gripper_width(self) -> float:
        return self._joint("gripper") / self.mapping.gripper_scale

    def gripper_target(self) -> float:
        return self._grip_cmd

    def _head(self, sample: dict[str, float] | None = None) -> tuple[float, float]:
        return self._joint("head_pan", sample), self._joint("head_tilt", sample)

    def _camera_height(self) -> float:
        return float(self._head_model.camera_pose(self.q(), self._head())[2, 3])

    def camera_frame(self) -> CameraFrame:
        """The first RGB-D pair taken after this call, posed by the joints at its stamp.

        Raises:
            RobotLinkError: no image pair within ``FRAME_WAIT_S`` (the camera, or the robot, is silent).
        """
        since = self.time
        deadline = time.monotonic() + FRAME_WAIT_S
        while (pair := self.link.image_pair(since)) is None:
            if time.monotonic() > deadline:
                m = self.mapping
                why = self.link.alive() or self.link.image_error or "no image pair with matching stamps"
                raise RobotLinkError(
                    f"no camera frame on {m.name(m.rgb)} and {m.name(m.depth)} in {FRAME_WAIT_S:g} s: {why}"
                )
            time.sleep(POLL_S)
        return self._frame(*pair)

    def _frame(self, rgb: Any, depth: Any) -> CameraFrame:
        sample = self.link.joints_at(rgb.stamp).positions
        q = self.q()
        q[3:] = [self._joint(n, sample) for n in ARM]
        T = self._head_model.camera_pose(q, self._head(sample))
        return CameraFrame(rgb.array, depth.array, self.link.intrinsics(), T)

    def close(self) -> None:
        self._closed.set()
        try:
            self.link.close()
        finally:
            for cb in self.on_close:
                cb()

    # ------------------------------------------------------------------ stopping

    def emergency_stop(self) -> None:
        """Cancel every goal now (the controllers hold) and refuse motions until ``reset_stop``."""
        self.estopped = True
        self.stop_event.set()
        self._cancel_active()

    def _cancel_active(self) -> bool:
        with self._active_lock:
            handles, self._active = self._active, []
        ok = self.link.cancel(handles) if handles else True
        if self.stop_event.is_set() and self._stop_seen is None:
            self._stop_seen = time.perf_counter()
        return ok

    def _hold_still(self) -> None:
        self._cancel_active()
        with contextlib.suppress(RobotLinkError):
            self._q_cmd = self.q()

    def settle(self, seconds: float) -> None:
        """Hold still for ``seconds`` of robot time under the controllers (a hold goal for the arm)."""
        if seconds <= 0 or self.stop_event.is_set():
            return
        q = self._q_command()
        self._run_goals({"arm": [(seconds, q[3:])]})

    # ------------------------------------------------------------------ the control loop

    def _tick(self) -> None:
        """Call ``on_tick`` once per control step (a pause blocks there; the watchdog then cancels the
        goals, so the robot holds) and feed the live view."""
        now = time.monotonic()
        if now - self._last_tick < CONTROL_DT:
            return
        self._last_tick = now
        self._paused = False
        self._held_head = None
        if self.on_tick:
            self._tick_since = now
            try:
                for cb in self.on_tick:
                    cb()
            finally:
                self._tick_since = None
        if self.on_frame and now - self._last_view >= 1.0 / LIVE_VIEW_HZ:
            self._last_view = now
            pair = self.link.image_pair(-np.inf)
            if pair is not None:
                frame = self._frame(*pair)
                for cb in self.on_frame:
                    cb(frame)

    def _watch(self) -> None:
        """Hold the robot while an ``on_tick`` call blocks (a pause) for over ``PAUSE_HOLD_S``."""
        while not self._closed.wait(0.02):
            since = self._tick_since
            if since is not None and not self._paused and time.monotonic() - since > PAUSE_HOLD_S:
                self._pause_hold()

    def _pause_hold(self) -> None:
        self._paused = True
        with self._active_lock:
            handles = list(self._active)
        self.link.cancel(handles)

    def _run_goals(
        self, goals: dict[str, list[tuple[float, np.ndarray]]], *, check_grasp: bool = False
    ) -> MotionResult | None:
        """Send trajectories (controller -> timed points, one clock) and wait for them: None when all
        succeeded, else the failure. A pause holds the robot and plays the rest once it resumes."""
        if self.stop_event.is_set():
            self._hold_still()
            return MotionResult.failed(Failure.STOPPED, "the robot is stopped: reset the stop first")

        def start() -> MotionResult | None:
            nonlocal length, t0, waits
            length, t0 = max(pts[-1][0] for pts in goals.values()), self.time
            try:
                handles = self._send(goals)
            except RobotLinkError as e:
                self._hold_still()
                return MotionResult.failed(Failure.TIMEOUT, self.link.alive() or str(e))
            waits = {k: self.link.result_future(h) for k, h in handles.items()}
            return None

        length, t0, waits = 0.0, 0.0, {}
        failed = start()
        if failed is not None:
            return failed
        lost_for, last = 0.0, self.time
        while True:
            time.sleep(POLL_S)
            if self.stop_event.is_set():
                self._hold_still()
                return MotionResult.failed(Failure.STOPPED, "stopped on request")
            why = self.link.alive()
            if why:
                self._hold_still()
                return MotionResult.failed(Failure.TIMEOUT, why)
            self._tick()
            if self._paused:  # the person resumed: play what was left from where the robot stands
                elapsed = self.time - t0
                goals = _rest(goals, elapsed, {k: self._measured(k) for k in goals}, self._vmax(None))
                if not goals:
                    break
                failed = start()
                if failed is not None:
                    return failed
                continue
            now = self.time
            if check_grasp and self.held is not None and self.gripper_width() < EMPTY_GRIP:
                lost_for += now - last
                if lost_for > GRASP_LOST_S:
                    name = self.held.name
                    self.held = None
                    self._hold_still()
                    return MotionResult.failed(Failure.GRASP_LOST, f"{name} slipped out of the gripper")
            else:
                lost_for = 0.0
            last = now
            if all(done.is_set() for _, done in waits.values()):
                break
            if now - t0 > length + GOAL_MARGIN_S:
                self._hold_still()
                return MotionResult.failed(
                    Failure.TIMEOUT, f"the controllers did not finish a {length:.1f} s trajectory in {now - t0:.1f} s"
                )
        with self._active_lock:
            self._active = []
        # the joint states are another channel than the results: read the robot after the trajectory's end
        end = t0 + length
        wall_end = time.monotonic() + self.mapping.stale_s
        while self.time < end and time.monotonic() < wall_end:
            time.sleep(POLL_S)
        for key, (fut, _) in waits.items():
            out = Ros2Link.outcome(fut)
            if out.status != "succeeded":
                self._hold_still()
                return _goal_failure(key, out)
        return None

    def _send(self, goals: dict[str, list[tuple[float, np.ndarray]]], start: float | None = None) -> dict[str, Any]:
        """Send one trajectory per controller, all to start at robot time ``start`` (default: now)."""
        m = self.mapping
        start = self.time if start is None else start
        names = {"arm": ARM, "base": BASE, "head": HEAD}
        handles = {}
        for key, pts in goals.items():
            goal = self.link.trajectory_goal([m.joint(n) for n in names[key]], pts)
            goal.trajectory.points[-1].velocities = [0.0] * len(names[key])
            set_stamp(goal.trajectory.header.stamp, start)
            handles[key] = self.link.send(key, goal)
            with self._active_lock:
                self._active.append(handles[key])
        return handles

    def _measured(self, key: str) -> np.ndarray:
        q = self.q()
        return {"arm": q[3:], "base": q[:3], "head": np.array(self._head())}[key]

    def _goals_for(self, path: Sequence[np.ndarray], durations: Sequence[float], hold: float = 0.0) -> dict[str, list]:
        """The controllers' trajectories for a joint path; ``hold``: seconds to hold the end (the
        joints settle under the controllers, which a simulator runs fast)."""
        path, durations = list(path), list(durations)
        if hold > 0:
            path.append(path[-1])
            durations.append(hold)
        pts = timed_points(path, durations)
        goals: dict[str, list] = {"arm": [(t, q[3:]) for t, q in pts]}
        q0 = self._q_cmd
        if any(np.max(np.abs(q[:3] - q0[:3])) > 1e-5 for q in path):
            goals["base"] = [(t, q[:3]) for t, q in pts]
        if self.gaze is not None:
            end = np.asarray(path[-1])
            pan, tilt = self._head_angles(self.gaze, (float(end[0]), float(end[1]), float(end[2])))
            lo_hi = [hsr_model.JOINTS[n] for n in HEAD]
            head = np.array([np.clip(v, j.lower, j.upper) for v, j in zip((pan, tilt), lo_hi)])
            goals["head"] = [(max(0.3, pts[-1][0]), head)]
        return goals

    # ------------------------------------------------------------------ the motion hooks

    def _track(
        self, path: Sequence[np.ndarray], speed: float | None = None, *, check_grasp: bool = True, settle: float = 0.25
    ) -> MotionResult:
        speed = speed or self._speed()
        vmax = self._vmax(speed)
        q_prev = self._q_command()
        durations = []
        for q in path:
            durations.append(max(float(np.max(np.abs(np.asarray(q) - q_prev) / vmax)), CONTROL_DT))
            q_prev = np.asarray(q)
        total = sum(durations)
        if total > MAX_MOTION_S:
            return MotionResult.failed(
                Failure.TIMEOUT, f"the motion would take {total:.0f} s (limit {MAX_MOTION_S:.0f} s)"
            )
        t0 = self.time
        failed = self._run_goals(self._goals_for(path, durations, hold=settle), check_grasp=check_grasp)
        if failed is not None:
            return MotionResult(False, failed.failure, failed.detail, self.time - t0)
        self._q_cmd = np.asarray(path[-1], dtype=float).copy()
        return MotionResult.success(duration=self.time - t0)

    def _play(self, path: Sequence[np.ndarray], durations: Sequence[float]) -> MotionResult | None:
        durations = [max(d, CONTROL_DT) for d in durations]
        failed = self._run_goals(self._goals_for(path, durations))
        if failed is None:
            self._q_cmd = np.asarray(path[-1], dtype=float).copy()
        return failed

    def _servo_to(self, q_cmd: np.ndarray, dq: np.ndarray, duration: float) -> None:
        """Send the step as the controllers' new goal (it replaces the last) and wait until it is played.

        Raises:
            RobotLinkError: the robot stopped answering (teleoperation must not go on driving a robot
                whose clock no longer moves).
        """
        if self.stop_event.is_set():
            self._hold_still()
            return
        self._raise_if_lost()
        q = q_cmd + dq
        goals: dict[str, list] = {"arm": [(duration, q[3:])]}
        if np.max(np.abs(dq[:3])) > 1e-6:
            goals["base"] = [(duration, q[:3])]
        with self._active_lock:
            self._active = []  # the new goals preempt the last step's
        try:
            handles = self._send(goals)
        except RobotLinkError as e:
            self._hold_still()
            self._raise_if_lost(e)  # why the goal went unanswered
            return
        self._q_cmd = q
        waits = [self.link.result_future(h)[1] for h in handles.values()]
        wall_end = time.monotonic() + duration * 20.0 + self.mapping.stale_s
        while not all(w.is_set() for w in waits) and time.monotonic() < wall_end:
            if self.stop_event.is_set():
                self._hold_still()
                return
            self._raise_if_lost()
            self._tick()
            time.sleep(POLL_S)

    def _raise_if_lost(self, cause: Exception | None = None) -> None:
        """``RobotLinkError`` with the reason, if the robot stopped answering."""
        lost = self.link.alive()
        if lost:
            raise RobotLinkError(lost) from cause

    def _blocked_by(self) -> list[str]:
        return []  # a real robot's contacts are not known here

    def _path_collision(self, path: Sequence[np.ndarray], target: str | None) -> tuple[int, list[str]] | None:
        return None  # no model of the room here; the workspace and reach checks still hold

    def _preshape_gripper(self, width: float) -> None:
        self._send_gripper(width, self.mapping.grip_effort)

    def _move_head(self, pan: float, tilt: float) -> MotionResult:
        cur = np.array(self._head())
        target = np.array([pan, tilt])
        dur = max(0.3, float(np.max(np.abs(target - cur))) / 1.0) + 0.3
        failed = self._run_goals({"head": [(dur, target)]})
        return failed or MotionResult.success()

    def _command_head(self, pan: float, tilt: float) -> None:
        target = np.array([pan, tilt])
        dur = max(4 * CONTROL_DT, float(np.max(np.abs(target - np.array(self._head())))) / 1.0)
        # replaces the head's last goal; nothing waits for it. The end is held a while, so that a robot
        # whose clock runs only while a goal does (the bridge) lets the head settle there too
        self._send({"head": [(dur, target), (dur + HEAD_HOLD_S, target)]})

    def step_held(self, head: tuple[float, float] | None = None) -> None:
        """While a pause holds the robot (``robot.abilities.StepsWhileHeld``): turn the head towards
        ``head`` (a head goal when it moved by over ``HELD_HEAD_STEP``); the controllers hold the rest."""
        if head is None or (
            self._held_head is not None and max(abs(a - b) for a, b in zip(head, self._held_head)) < HELD_HEAD_STEP
        ):
            return
        self._held_head = self.point_head(*head)

    # ------------------------------------------------------------------ the gripper

    def _send_gripper(self, width: float, effort: float) -> Any:
        self._grip_cmd = width
        goal = self.link.gripper_goal(width * self.mapping.gripper_scale, effort)
        handle = self.link.send("gripper", goal)
        with self._active_lock:
            self._active.append(handle)
        return handle

    def set_gripper(self, command: str | float) -> None:
        """Start opening or closing the gripper without waiting (for teleoperation)."""
        if isinstance(command, str) and command not in GRIPPER_COMMANDS:
            raise InvalidArgumentError(f"set_gripper({command!r}): use one of {', '.join(GRIPPER_COMMANDS)} or a width")
        width, effort = self._gripper_goal(command)
        if command == "open":
            self.held, self._grasp_candidate = None, None
        try:
            self._send_gripper(width, effort)
        except RobotLinkError:
            self._hold_still()

    def _gripper_goal(self, command: str | float) -> tuple[float, float]:
        m = self.mapping
        if command == "open":
            return GRIPPER_MAX_WIDTH, m.grip_effort
        if isinstance(command, str):
            return 0.0, m.grip_effort_low if command == "close_low" else m.grip_effort
        return float(np.clip(command, 0.0, GRIPPER_MAX_WIDTH)), m.grip_effort

    def gripper_control(self, command: str | float) -> MotionResult:
        """``open``, ``close``, ``close_low`` (the lower effort, for fragile things) or a width in metres;
        what it holds is the object the hand was last moved to (the gripper cannot tell what it holds)."""
        if self.stop_event.is_set():
            self._hold_still()
            return MotionResult.failed(Failure.STOPPED, "the robot is stopped: reset the stop first")
        if isinstance(command, str):
            if command not in GRIPPER_COMMANDS:
                raise InvalidArgumentError(
                    f"gripper_control({command!r}): use one of {', '.join(GRIPPER_COMMANDS)} "
                    f"or a width in metres (0 to {GRIPPER_MAX_WIDTH:g})"
                )
        elif not 0.0 <= float(command) <= GRIPPER_MAX_WIDTH:
            raise InvalidArgumentError(
                f"gripper_control({command}): width must be between 0 and {GRIPPER_MAX_WIDTH:g} m"
            )
        t0 = self.time
        width, effort = self._gripper_goal(command)
        try:
            handle = self._send_gripper(width, effort)
        except RobotLinkError as e:
            self._hold_still()
            return MotionResult.failed(Failure.TIMEOUT, self.link.alive() or str(e))
        fut, done = self.link.result_future(handle)
        wall_end = time.monotonic() + 10.0
        while not done.wait(POLL_S):
            why = self.link.alive() or ("the gripper did not finish in 10 s" if time.monotonic() > wall_end else "")
            if self.stop_event.is_set():
                self._hold_still()
                return MotionResult.failed(Failure.STOPPED, "stopped on request", self.time - t0)
            if why:
                self._hold_still()
                return MotionResult.failed(Failure.TIMEOUT, why, self.time - t0)
        with self._active_lock:
            self._active = [h for h in self._active if h is not handle]
        out = Ros2Link.outcome(fut)
        if out.status not in ("succeeded", "aborted"):  # a gripper that stalls on an object aborts
            return _goal_failure("gripper", out)
        if command == "open":
            self.held, self._grasp_candidate = None, None
            return MotionResult.success("open", self.time - t0)
        got = (
            float(out.result.position) / self.mapping.gripper_scale if out.result is not None else self.gripper_width()
        )
        if not isinstance(command, str):
            return MotionResult.success(f"width {got * 1000:.0f} mm", self.time - t0)
        if got < EMPTY_GRIP:
            return MotionResult.failed(Failure.GRASP_MISSED, "gripper closed on nothing", self.time - t0)
        cand = self._grasp_candidate
        if cand is None or cand.obj is None:
            return MotionResult.success(f"closed to {got * 1000:.0f} mm", self.time - t0)
        o = cand.obj
        bottom = float(o.position[2] - o.size[2] / 2.0)
        self.held = Held(o.name, o.cls, float(self.end_effector_pose().p[2] - bottom))
        return MotionResult.success(f"holding {o.name}", self.time - t0)


def _goal_failure(key: str, out: GoalOutcome) -> MotionResult:
    what = f"the {key} controller {out.status} the goal" + (f": {out.detail}" if out.detail else "")
    if out.status == "aborted" and "tolerance" in out.detail.lower():
        return MotionResult.failed(Failure.COLLISION, what + " (the joints could not follow: blocked?)")
    return MotionResult.failed(Failure.TIMEOUT, what)


def _rest(
    goals: dict[str, list[tuple[float, np.ndarray]]], elapsed: float, now: dict[str, np.ndarray], vmax: np.ndarray
) -> dict[str, list[tuple[float, np.ndarray]]]:
    """What is left of ``goals`` after ``elapsed`` seconds, re-timed from the joints ``now`` are at."""
    limits = {"arm": vmax[3:], "base": vmax[:3], "head": np.ones(2)}
    out = {}
    for key, pts in goals.items():
        left = [(t - elapsed, q) for t, q in pts if t > elapsed]
        if not left:
            continue
        lead = max(left[0][0], float(np.max(np.abs(left[0][1] - now[key]) / limits[key])), 0.05)
        shift = lead - left[0][0]
        out[key] = [(t + shift, q) for t, q in left]
    return out
