"""The simulated HSR served as a ROS 2 robot, on exactly the interface ``Ros2Robot`` expects.

``llmhrc sim ros2-bridge`` runs this: the MuJoCo kitchen's physics in one thread; joint states and
odometry at 100 Hz and RGB-D with CameraInfo at 10 Hz (of wall time at most, when faster than real
time; lower while the clock stands), and the head's stereo pair at 20 Hz while anyone subscribes to
it (a person in VR); ``FollowJointTrajectory`` servers for the
arm, the head and the omni base and a ``GripperCommand`` server, which drive the simulator's joint
servos as ros2_control's controllers drive a real robot's (a new goal replaces the one running;
a cancelled goal holds where the joints are). Messages are stamped with simulated time, which
advances only while a goal runs (in lock-step with the client), up to ``max_speed`` times real time.

The simulator also publishes its whole state (``STATE_TOPIC``, JSON: the task, the seed, qpos, the
door latches and the stereo pairs sent), from which a client rebuilds the same world to check the
task's goal and to let the scripted demonstrator see the kitchen (``mirror``). A real robot has no
such topic.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from llmhrc.core.plan import GRIPPER_MAX_WIDTH
from llmhrc.robot.ros2.convert import fill_image, set_stamp, stamp_seconds
from llmhrc.robot.ros2.dds import SWITCH_INTERVAL_S, prepare_environment
from llmhrc.robot.ros2.mapping import ARM, BASE, HEAD, Ros2Mapping
from llmhrc.robot.sim.robot import CONTROL_DT, STEPS_PER_TICK, SimHSR

STATE_TOPIC = "/llmhrc_sim/state"
REQUEST_TOPIC = "/llmhrc_sim/request"  # JSON {"id", "op": "snapshot" | "restore", "snapshot"}
REPLY_TOPIC = "/llmhrc_sim/reply"  # JSON {"id", "ok", "snapshot", "time", "error"}
SNAPSHOTS_KEPT = 32
CAMERA_PERIOD = 0.1  # seconds, simulated and wall: RGB-D at 10 Hz
STEREO_PERIOD = 0.05  # the stereo pair at 20 Hz, only while someone subscribes (a person in VR)
STEREO_CHECK_S = 0.2  # wall seconds between looks at whether anyone subscribes to the pair
STATE_PERIOD = 0.02
STATE_WALL_PERIOD = 0.01
SYNC_WALL_S = 0.03  # wall seconds after a goal arrives at real time: the rest of its batch arrives
IDLE_PERIOD = 0.1  # wall seconds between the state's messages while the clock stands
JOINTS_WALL_PERIOD = 0.01  # faster than real time, joint states at most this often (wall seconds): 100 Hz
IDLE_JOINTS_PERIOD = 0.05  # while the clock stands, the unchanged joint states this often (wall seconds)
IDLE_CAMERA_PERIOD = 0.5  # and the unchanged camera frame this often
GRIPPER_S = 0.6  # the gripper's goals take this long (the simulator's gripper_control settles as long)


@dataclass
class _Goal:
    handle: Any
    joints: tuple[str, ...]  # ours
    points: list[tuple[float, np.ndarray]]
    start_q: np.ndarray
    t0: float | None = None  # simulated time it started
    stamp: float = 0.0  # the start its client asked for (goals sent together share it)
    done: threading.Event = field(default_factory=threading.Event)
    status: str = ""  # succeeded, aborted, canceled
    detail: str = ""


@dataclass
class _GripGoal:
    handle: Any
    width: float
    effort: float
    t0: float | None = None
    done: threading.Event = field(default_factory=threading.Event)
    status: str = ""
    position: float = 0.0
    stalled: bool = False


class SimBridge:
    """Serve ``robot`` over ROS 2 as ``mapping`` names it; ``run`` until ``shutdown``.

    Args:
        robot: the simulated HSR (its scene, task and seed already set up).
        task, seed: published on the state topic, so that a client can rebuild the same kitchen.
        max_speed: at most this many simulated seconds per wall second while a goal runs.
    """

    def __init__(
        self,
        robot: SimHSR,
        mapping: Ros2Mapping | None = None,
        *,
        task: str | None = None,
        seed: int = 0,
        max_speed: float = 10.0,
    ) -> None:
        prepare_environment()
        # the executor's threads answer cancels and results; the default 5 ms GIL switch interval
        # lets a busy thread (the physics, a frame being copied) keep them waiting
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        import rclpy
        from control_msgs.action import FollowJointTrajectory, GripperCommand
        from nav_msgs.msg import Odometry
        from rclpy.action import ActionServer, CancelResponse, GoalResponse
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image, JointState
        from std_msgs.msg import String

        self.robot = robot
        self.mapping = m = mapping or Ros2Mapping()
        self.task, self.seed, self.max_speed = task, seed, max_speed
        self._msgs = {
            "JointState": JointState,
            "Odometry": Odometry,
            "Image": Image,
            "CameraInfo": CameraInfo,
            "String": String,
            "FJT": FollowJointTrajectory,
            "Grip": GripperCommand,
        }
        self._lock = threading.Lock()
        self._goals: dict[str, _Goal] = {}
        self._grip: _GripGoal | None = None
        self._stop = threading.Event()
        self._frame: Any = None
        self._accepted_wall = -1e9
        self._images: dict[str, Any] = {}
        self._requests: list[dict] = []
        self._snapshots: dict[str, object] = {}
        self._answered: dict[str, dict] = {}
        self._epoch = 0  # restores so far: the state topic says which, as the clock turns back
        self.frames: list[tuple[float, float]] = []  # (stamp, time.monotonic()) of each RGB-D pair sent
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=m.domain_id)
        self.node = n = rclpy.create_node("llmhrc_sim_bridge", context=self.ctx)
        rel = ReliabilityPolicy.RELIABLE if m.reliable else ReliabilityPolicy.BEST_EFFORT
        qos = QoSProfile(depth=10, reliability=rel)
        self._pub = {
            "joints": n.create_publisher(JointState, m.name(m.joint_states), qos),
            "odom": n.create_publisher(Odometry, m.name(m.odom), qos),
            "rgb": n.create_publisher(Image, m.name(m.rgb), QoSProfile(depth=2, reliability=rel)),
            "depth": n.create_publisher(Image, m.name(m.depth), QoSProfile(depth=2, reliability=rel)),
            "info": n.create_publisher(CameraInfo, m.name(m.camera_info), qos),
            "state": n.create_publisher(String, STATE_TOPIC, QoSProfile(depth=1, reliability=rel)),
        }
        if m.has_stereo:
            for key, name in (("stereo_l", m.stereo_left), ("stereo_r", m.stereo_right)):
                self._pub[key] = n.create_publisher(Image, m.name(name), QoSProfile(depth=2, reliability=rel))
        self.stereo_sent = 0  # stereo pairs published
        ctl = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._pub["reply"] = n.create_publisher(String, REPLY_TOPIC, ctl)
        n.create_subscription(String, REQUEST_TOPIC, self._on_request, ctl)
        group = ReentrantCallbackGroup()
        self._servers = []
        for key, action, joints in (
            ("arm", m.arm_action, ARM),
            ("head", m.head_action, HEAD),
            ("base", m.base_action, BASE),
        ):
            self._servers.append(
                ActionServer(
                    n,
                    FollowJointTrajectory,
                    m.name(action),
                    execute_callback=lambda gh, k=key: self._execute(k, gh),
                    goal_callback=lambda req, j=joints: self._check_goal(req, j, GoalResponse),
                    handle_accepted_callback=lambda gh, k=key, j=joints: self._accept(k, j, gh),
                    cancel_callback=lambda gh, k=key: self._cancel(k, gh, CancelResponse),
                    callback_group=group,
                )
            )
        self._servers.append(
            ActionServer(
                n,
                GripperCommand,
                m.name(m.gripper_action),
                execute_callback=self._execute_grip,
                handle_accepted_callback=self._accept_grip,
                cancel_callback=lambda gh: self._cancel_grip(gh, CancelResponse),
                callback_group=group,
            )
        )
        # a thread per running goal (arm, base, head, gripper) waits in its execute callback: more for the rest
        self._executor = MultiThreadedExecutor(num_threads=8, context=self.ctx)
        self._executor.add_node(n)
        self._spin = threading.Thread(target=self._executor.spin, name="bridge-ros", daemon=True)
        self._spin.start()
        self._names = {ours: m.joint(ours) for ours in (*BASE, *ARM, *HEAD, "gripper")}

    # ------------------------------------------------------------------ goals (executor threads)

    def _check_goal(self, request: Any, joints: tuple[str, ...], response: Any) -> Any:
        names = list(request.trajectory.joint_names)
        want = {self._names[j] for j in joints}
        pts = request.trajectory.points
        if set(names) != want or not pts or any(len(p.positions) != len(names) for p in pts):
            return response.REJECT
        if any(not np.all(np.isfinite(p.positions)) for p in pts):
            return response.REJECT
        return response.ACCEPT

    def _accept(self, key: str, joints: tuple[str, ...], handle: Any) -> None:
        req = handle.request.trajectory
        order = [list(req.joint_names).index(self._names[j]) for j in joints]
        pts = [(stamp_seconds(p.time_from_start), np.asarray(p.positions, float)[order]) for p in req.points]
        start = stamp_seconds(req.header.stamp)  # 0: now; else when to start (goals sent together share it)
        with self._lock:
            self._accepted_wall = time.monotonic()
            old = self._goals.get(key)
            if old is not None:
                old.status, old.detail = "aborted", "replaced by a new goal"
                old.done.set()
            # a goal of a batch already running starts with it; else now (never part-way into its path)
            same = next((g.t0 for g in self._goals.values() if start > 0 and g.stamp == start), None)
            t0 = same if same is not None else (max(start, self.robot.time) if start > 0 else None)
            self._goals[key] = _Goal(handle, joints, pts, self._ctrl(joints), t0, stamp=start)
        handle.execute()

    def _execute(self, key: str, handle: Any) -> Any:
        fjt = self._msgs["FJT"]
        with self._lock:
            goal = next((g for g in self._goals.values() if g.handle is handle), None)
        result = fjt.Result()
        if goal is None:
            handle.abort()
            return result
        while not goal.done.wait(0.05):
            if self._stop.is_set():
                goal.status, goal.detail = "aborted", "the bridge is shutting down"
                break
        result.error_string = goal.detail
        if goal.status == "succeeded":
            handle.succeed()
        elif goal.status == "canceled":
            handle.canceled()
        else:
            result.error_code = fjt.Result.PATH_TOLERANCE_VIOLATED if "tolerance" in goal.detail else -1
            handle.abort()
        return result

    def _cancel(self, key: str, handle: Any, response: Any) -> Any:
        with self._lock:  # hold at once, so that the acknowledgement means the joints hold
            goal = self._goals.get(key)
            if goal is not None and goal.handle is handle:
                self._hold(goal.joints)
                del self._goals[key]
                goal.status = "canceled"
                goal.done.set()
        return response.ACCEPT

    def _accept_grip(self, handle: Any) -> None:
        cmd = handle.request.command
        width = float(np.clip(cmd.position / self.mapping.gripper_scale, 0.0, GRIPPER_MAX_WIDTH))
        with self._lock:
            if self._grip is not None:
                self._grip.status = "aborted"
                self._grip.done.set()
            self._grip = _GripGoal(handle, width, float(cmd.max_effort) or 25.0)
        handle.execute()

    def _execute_grip(self, handle: Any) -> Any:
        grip = self._msgs["Grip"]
        with self._lock:
            goal = self._grip if self._grip is not None and self._grip.handle is handle else None
        result = grip.Result()
        if goal is None:
            handle.abort()
            return result
        while not goal.done.wait(0.05):
            if self._stop.is_set():
                goal.status = "aborted"
                break
        result.position = goal.position * self.mapping.gripper_scale
        result.stalled, result.reached_goal = goal.stalled, goal.status == "succeeded" and not goal.stalled
        result.effort = goal.effort
        {"succeeded": handle.succeed, "canceled": handle.canceled}.get(goal.status, handle.abort)()
        return result

    def _cancel_grip(self, handle: Any, response: Any) -> Any:
        with self._lock:
            g = self._grip
            if g is not None and g.handle is handle:
                self._grip = None
                g.status = "canceled"
                g.done.set()
        return response.ACCEPT

    def _on_request(self, msg: Any) -> None:
        try:
            req = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(req, dict) and "id" in req:
            with self._lock:
                self._requests.append(req)

    def _serve_requests(self) -> None:
        """Snapshots and restores, between physics steps (under the lock)."""
        while self._requests:
            req = self._requests.pop(0)
            reply: dict[str, Any] = {"id": req["id"], "ok": True}
            rid = str(req["id"])
            if rid in self._answered:  # a request sent again before its reply arrived
                reply = self._answered[rid]
            elif req.get("op") == "snapshot":
                key = f"s{len(self._answered)}"
                self._snapshots[key] = self.robot.snapshot()
                while len(self._snapshots) > SNAPSHOTS_KEPT:
                    del self._snapshots[next(iter(self._snapshots))]
                reply.update(snapshot=key, time=self.robot.time)
            elif req.get("op") == "restore" and req.get("snapshot") in self._snapshots:
                for key, g in list(self._goals.items()):
                    g.status, g.detail = "aborted", "the simulator was put back to a snapshot"
                    g.done.set()
                    del self._goals[key]
                self.robot.restore(self._snapshots[req["snapshot"]])  # type: ignore[arg-type]
                self._epoch += 1
                reply.update(time=self.robot.time, epoch=self._epoch)
            else:
                reply = {"id": req["id"], "ok": False, "error": f"unknown request {req.get('op')!r} or snapshot"}
            self._answered[rid] = reply
            msg = self._msgs["String"]()
            msg.data = json.dumps(reply)
            self._pub["reply"].publish(msg)

    # ------------------------------------------------------------------ physics (the run thread)

    def _ctrl(self, joints: tuple[str, ...]) -> np.ndarray:
        w = self.robot.world
        return np.array([w.data.ctrl[w.act[j]] for j in joints])

    def _hold(self, joints: tuple[str, ...]) -> None:
        w = self.robot.world
        for j in joints:
            w.data.ctrl[w.act[j]] = w.joint(j)
        if "arm_lift" in joints:
            w.data.ctrl[w.act["torso_lift"]] = 0.5 * w.joint("arm_lift")

    def _apply(self, t: float) -> None:
        w = self.robot.world
        for key, g in list(self._goals.items()):
            if g.t0 is None:
                g.t0 = t
            s = max(0.0, t - g.t0)
            q = _setpoint(g.start_q, g.points, s)
            for j, v in zip(g.joints, q):
                w.data.ctrl[w.act[j]] = v
            if "arm_lift" in g.joints:
                w.data.ctrl[w.act["torso_lift"]] = 0.5 * q[g.joints.index("arm_lift")]
            if s >= g.points[-1][0]:
                g.status = "succeeded"
                del self._goals[key]
                g.done.set()
        g = self._grip
        if g is not None:
            if g.t0 is None:
                g.t0 = t
                act = w.act["gripper"]
                w.model.actuator_forcerange[act] = (-g.effort, g.effort)
                w.data.ctrl[act] = g.width / 2.0
            if t - g.t0 >= GRIPPER_S:
                width = self.robot.gripper_width()
                touched = w.finger_contacts()
                both = set.intersection(*touched.values()) if touched else set()
                g.position, g.stalled = width, bool(both) and abs(width - g.width) > 0.002
                g.status = "succeeded"
                self._grip = None
                g.done.set()

    def run(self) -> None:
        """Step the simulation and publish until ``shutdown`` (or Ctrl-C).

        Simulated time advances only while a goal runs (the simulator keeps step with its client, as
        a lock-stepped simulator does), at most ``max_speed`` times real time. A frame is rendered
        every ``CAMERA_PERIOD`` of both clocks while it runs and at once when it stops, with the joint
        states of its stamp; while the clock stands, the unchanged state and frame are sent again
        at lower rates (``IDLE_*``), which is all a client needs to know that the robot is there.
        """
        robot = self.robot
        last_cam = last_cam_wall = last_state = -1e9
        last_joints = last_joints_wall = last_state_wall = -1e9
        last_stereo = last_stereo_wall = checked_stereo = -1e9
        stereo_wanted = False
        wall0, sim0, was_busy = time.monotonic(), robot.time, False
        try:
            while not self._stop.is_set():
                with self._lock:
                    self._serve_requests()
                    busy = bool(self._goals) or self._grip is not None
                    if busy:
                        self._apply(robot.time)
                        robot.world.step(STEPS_PER_TICK)
                    t, now = robot.time, time.monotonic()
                    # a frame now: while running, on both clocks' period; the clock just stopped (a
                    # goal ended, a restore): at once, as the client waits for that view
                    if busy:
                        cam = now - last_cam_wall >= CAMERA_PERIOD and t - last_cam >= CAMERA_PERIOD - 1e-9
                    else:
                        cam = t != last_cam or now - last_cam_wall >= IDLE_CAMERA_PERIOD
                    period = JOINTS_WALL_PERIOD if busy or t != last_joints else IDLE_JOINTS_PERIOD
                    if cam or now - last_joints_wall >= period:
                        last_joints, last_joints_wall = t, now
                        self._publish_state(t)
                # outside the lock (only this thread steps the physics): a cancel is never kept waiting
                # behind a render
                # a restore turns the clock back; a goal just ended: its last state at once
                moved = t - last_state >= STATE_PERIOD or t < last_state or (not busy and t != last_state)
                if (moved or now - last_state_wall >= IDLE_PERIOD) and now - last_state_wall >= STATE_WALL_PERIOD:
                    last_state, last_state_wall = t, now
                    self._publish_world(t)
                if cam:
                    self._publish_camera(t, render=t != last_cam)
                    last_cam, last_cam_wall = t, now
                if "stereo_l" in self._pub and now - checked_stereo >= STEREO_CHECK_S:
                    stereo_wanted, checked_stereo = self._stereo_watched(), now
                    if not stereo_wanted:
                        last_stereo = -1e9  # a new watcher gets a pair at once, even while the clock stands
                if busy:
                    stereo = now - last_stereo_wall >= STEREO_PERIOD and t - last_stereo >= STEREO_PERIOD - 1e-9
                else:
                    stereo = t != last_stereo  # the clock stands: the pair does not change
                if stereo_wanted and stereo:
                    self._publish_stereo(t)
                    last_stereo, last_stereo_wall = t, now
                if not busy:
                    time.sleep(0.001)
                    was_busy = False
                    continue
                if not was_busy:
                    wall0, sim0, was_busy = time.monotonic(), t, True
                # real time just after a goal came in, so that the goals sent with it start with it
                if time.monotonic() - self._accepted_wall < SYNC_WALL_S:
                    wall0, sim0 = time.monotonic(), t
                    time.sleep(CONTROL_DT)
                    continue
                ahead = (t - sim0) / self.max_speed - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(min(ahead, 0.05))
        finally:
            self._close()

    def shutdown(self) -> None:
        self._stop.set()

    def _close(self) -> None:
        try:
            self._executor.shutdown(timeout_sec=1.0)
        finally:
            self.node.destroy_node()
            self.ctx.try_shutdown()

    # ------------------------------------------------------------------ publishing

    def _publish_state(self, t: float) -> None:
        w = self.robot.world
        msg = self._msgs["JointState"]()
        set_stamp(msg.header.stamp, t)
        names = [*ARM, *HEAD]
        msg.name = [self._names[n] for n in (*names, "gripper")]
        msg.position = [float(w.joint(n)) for n in names] + [self.robot.gripper_width() * self.mapping.gripper_scale]
        self._pub["joints"].publish(msg)
        x, y, yaw = w.base_pose()
        od = self._msgs["Odometry"]()
        set_stamp(od.header.stamp, t)
        od.header.frame_id, od.child_frame_id = "odom", "base_footprint"
        od.pose.pose.position.x, od.pose.pose.position.y = float(x), float(y)
        od.pose.pose.orientation.z, od.pose.pose.orientation.w = float(np.sin(yaw / 2)), float(np.cos(yaw / 2))
        self._pub["odom"].publish(od)

    def _publish_camera(self, t: float, render: bool = True) -> None:
        """Render and publish the head camera at ``t`` (or, with ``render`` False, the last frame again)."""
        if render or self._frame is None:
            self._frame = self.robot.camera_frame()
            self._images = {}
        frame = self._frame
        msgs = self._msgs
        for key, arr in (("rgb", frame.rgb), ("depth", frame.depth)):
            img = self._images.get(key)
            if img is None:
                img = self._images[key] = msgs["Image"]()
                img.header.frame_id = "head_rgbd_sensor_rgb_frame"
                fill_image(img, arr)
            set_stamp(img.header.stamp, t)
            self._pub[key].publish(img)
        info = msgs["CameraInfo"]()
        set_stamp(info.header.stamp, t)
        info.header.frame_id = "head_rgbd_sensor_rgb_frame"
        info.height, info.width = frame.rgb.shape[:2]
        info.k = [float(v) for v in frame.K.reshape(-1)]
        info.distortion_model = "plumb_bob"
        info.d = [0.0] * 5
        self._pub["info"].publish(info)
        self.frames.append((t, time.monotonic()))
        del self.frames[:-10000]

    def _stereo_watched(self) -> bool:
        return all(self._pub[k].get_subscription_count() > 0 for k in ("stereo_l", "stereo_r"))

    def _publish_stereo(self, t: float) -> None:
        """Render and publish the head's stereo pair at ``t``."""
        frames = ("head_l_stereo_camera_frame", "head_r_stereo_camera_frame")
        for key, arr, frame_id in zip(("stereo_l", "stereo_r"), self.robot.stereo_frames(), frames):
            img = self._msgs["Image"]()
            img.header.frame_id = frame_id
            fill_image(img, arr)
            set_stamp(img.header.stamp, t)
            self._pub[key].publish(img)
        self.stereo_sent += 1

    def _publish_world(self, t: float) -> None:
        w = self.robot.world
        msg = self._msgs["String"]()
        msg.data = json.dumps(
            {
                "task": self.task,
                "seed": self.seed,
                "time": t,
                "epoch": self._epoch,
                "qpos": [round(float(v), 7) for v in w.data.qpos],
                "latches": {k: [v.latched, v.popped] for k, v in w.latches.items()},
                "stereo_sent": self.stereo_sent,
            }
        )
        self._pub["state"].publish(msg)


def _setpoint(start: np.ndarray, points: list[tuple[float, np.ndarray]], s: float) -> np.ndarray:
    """The set-point ``s`` seconds into a trajectory from ``start``: linear between points, and smooth
    (the simulator's own single moves) where the trajectory is one point."""
    t_prev, q_prev = 0.0, start
    for t, q in points:
        if s < t:
            f = (s - t_prev) / max(t - t_prev, 1e-9)
            if len(points) == 1:
                f = f * f * (3 - 2 * f)
            return q_prev + (q - q_prev) * f
        t_prev, q_prev = t, q
    return points[-1][1]
