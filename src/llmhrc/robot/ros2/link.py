"""One rclpy node on its own context and executor thread: what a ROS 2 robot publishes, kept as it
arrives, and the action servers it offers, as blocking calls with bounded waits."""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from llmhrc.core import LlmhrcError
from llmhrc.robot.ros2.convert import MessageError, image_array, set_stamp, stamp_seconds
from llmhrc.robot.ros2.dds import SWITCH_INTERVAL_S, prepare_environment, ros_available
from llmhrc.robot.ros2.mapping import Ros2Mapping

log = logging.getLogger(__name__)

HISTORY = 400  # joint states kept (4 s at 100 Hz) to find the joints at an image's stamp
STEREO_SYNC_S = 0.01  # a left and a right image this close in stamp are one pair


class RobotLinkError(LlmhrcError):
    """The ROS 2 robot is not there, stopped answering, or refused a request (the message says which)."""


@dataclass(frozen=True)
class JointSample:
    stamp: float  # the message's header stamp (the robot's clock)
    wall: float  # time.monotonic() at arrival
    positions: dict[str, float]


@dataclass(frozen=True)
class Image:
    stamp: float
    wall: float
    array: np.ndarray


@dataclass
class GoalOutcome:
    """How an action goal ended: ``status`` is ``succeeded``, ``aborted``, ``canceled``, ``rejected``,
    ``timeout`` or ``lost``; ``result`` is the action's result message."""

    status: str
    result: Any = None
    detail: str = ""


def _status_name(code: int) -> str:
    from action_msgs.msg import GoalStatus

    return {
        GoalStatus.STATUS_SUCCEEDED: "succeeded",
        GoalStatus.STATUS_ABORTED: "aborted",
        GoalStatus.STATUS_CANCELED: "canceled",
    }.get(code, f"status {code}")


class Ros2Link:
    """The robot's topics and action servers (``mapping``), on a node of its own rclpy context."""

    def __init__(self, mapping: Ros2Mapping, node_name: str = "llmhrc_robot") -> None:
        missing = ros_available()
        if missing:
            raise RobotLinkError(missing)
        prepare_environment()
        # the executor's threads answer cancels and results; the default 5 ms GIL switch interval
        # lets a busy thread (the physics, a frame being copied) keep them waiting
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        import rclpy
        from control_msgs.action import FollowJointTrajectory, GripperCommand
        from nav_msgs.msg import Odometry
        from rclpy.action import ActionClient
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, JointState
        from sensor_msgs.msg import Image as ImageMsg

        self.mapping = m = mapping
        self._lock = threading.Lock()
        self._joints: deque[JointSample] = deque(maxlen=HISTORY)
        self._odom: tuple[float, float, float, float] | None = None  # stamp, x, y, yaw
        self._rgb: deque[Image] = deque(maxlen=4)
        self._depth: deque[Image] = deque(maxlen=4)
        self._K: np.ndarray | None = None
        self._image_error = ""
        self._img_qos = None
        self._stereo_subs: list[Any] = []
        self._stereo_last: list[Image | None] = [None, None]  # left, right: the newest not yet paired
        self._on_stereo: Callable[[np.ndarray, np.ndarray], None] | None = None
        self.on_joints: list[Callable[[JointSample], None]] = []
        self.on_image: list[Callable[[bool, float, float], None]] = []  # (is RGB, stamp, arrival)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=m.domain_id)
        try:
            self.node = rclpy.create_node(node_name, context=self.ctx)
            group = ReentrantCallbackGroup()
            reliability = ReliabilityPolicy.RELIABLE if m.reliable else ReliabilityPolicy.BEST_EFFORT
            qos = QoSProfile(depth=10, reliability=reliability, history=HistoryPolicy.KEEP_LAST)
            img_qos = self._img_qos = QoSProfile(depth=2, reliability=reliability, history=HistoryPolicy.KEEP_LAST)
            n = self.node
            n.create_subscription(JointState, m.name(m.joint_states), self._on_joints, qos, callback_group=group)
            n.create_subscription(Odometry, m.name(m.odom), self._on_odom, qos, callback_group=group)
            n.create_subscription(
                ImageMsg, m.name(m.rgb), lambda msg: self._on_image(msg, self._rgb), img_qos, callback_group=group
            )
            n.create_subscription(
                ImageMsg, m.name(m.depth), lambda msg: self._on_image(msg, self._depth), img_qos, callback_group=group
            )
            n.create_subscription(CameraInfo, m.name(m.camera_info), self._on_info, qos, callback_group=group)
            self.actions: dict[str, Any] = {
                "arm": ActionClient(n, FollowJointTrajectory, m.name(m.arm_action), callback_group=group),
                "head": ActionClient(n, FollowJointTrajectory, m.name(m.head_action), callback_group=group),
                "base": ActionClient(n, FollowJointTrajectory, m.name(m.base_action), callback_group=group),
                "gripper": ActionClient(n, GripperCommand, m.name(m.gripper_action), callback_group=group),
            }
            # one thread: a MultiThreadedExecutor took 70% of a core for 200 Hz of joint states, beside
            # YOLO and the LLM on the same cores. Every request goes through `_on_executor`.
            self._executor = SingleThreadedExecutor(context=self.ctx)
            self._executor.add_node(n)
            self._thread = threading.Thread(target=self._spin, name="ros2-link", daemon=True)
            self._thread.start()
        except Exception:
            self.ctx.try_shutdown()
            raise

    # ------------------------------------------------------------------ lifecycle

    def _spin(self) -> None:
        ex = self._executor
        while self.ctx.ok() and not ex._is_shutdown:
            try:
                ex.spin_once(timeout_sec=0.1)
            except Exception:  # one failed callback must not end the link: every later goal would time out
                if not self.ctx.ok() or ex._is_shutdown:
                    return  # shut down under it
                log.exception("a ROS 2 callback failed; the link goes on")

    def close(self) -> None:
        try:
            self._executor.shutdown(timeout_sec=1.0)
        finally:
            self.node.destroy_node()
            self.ctx.try_shutdown()
            self._thread.join(timeout=2.0)

    def wait_ready(self, timeout: float | None = None) -> None:
        """Wait for joint states, odometry, the camera's intrinsics and every action server.

        Raises:
            RobotLinkError: naming what did not come within ``timeout`` (default ``ready_timeout_s``).
        """
        m = self.mapping
        deadline = time.monotonic() + (m.ready_timeout_s if timeout is None else timeout)
        waiting = self._missing()
        while waiting and time.monotonic() < deadline:
            time.sleep(0.02)
            waiting = self._missing()
        if waiting:
            raise RobotLinkError(
                f"the ROS 2 robot did not come up within {m.ready_timeout_s:g} s: no {', '.join(waiting)} "
                f"(ROS_DOMAIN_ID={_domain()}). Is the robot (or `llmhrc sim ros2-bridge`) running on this "
                "domain, and does [robot.ros2] name its topics and actions?"
            )

    def _missing(self) -> list[str]:
        m = self.mapping
        out = []
        if not self._joints:
            out.append(f"joint states on {m.name(m.joint_states)}")
        if self._odom is None:
            out.append(f"odometry on {m.name(m.odom)}")
        if self._K is None:
            out.append(f"camera info on {m.name(m.camera_info)}")
        for key, client in self.actions.items():
            if not client.server_is_ready():
                out.append(f"{key} action server {client._action_name}")
        return out

    # ------------------------------------------------------------------ what the robot publishes

    def _on_joints(self, msg: Any) -> None:
        sample = JointSample(stamp_seconds(msg.header.stamp), time.monotonic(), dict(zip(msg.name, msg.position)))
        with self._lock:
            if self._joints:  # a message naming only some joints keeps the others
                sample = JointSample(sample.stamp, sample.wall, {**self._joints[-1].positions, **sample.positions})
            self._joints.append(sample)
        for cb in self.on_joints:
            cb(sample)

    def _on_odom(self, msg: Any) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))
        with self._lock:
            self._odom = (stamp_seconds(msg.header.stamp), float(p.x), float(p.y), yaw)

    def _on_info(self, msg: Any) -> None:
        k = np.asarray(msg.k, dtype=float).reshape(3, 3)
        if k[0, 0] > 0 and k[1, 1] > 0:
            self._K = k

    def _image(self, msg: Any, what: str) -> Image | None:
        """``msg`` read back, with its arrival; None (and ``image_error`` says why) if it cannot be."""
        now = time.monotonic()  # arrival, before the conversion
        try:
            return Image(stamp_seconds(msg.header.stamp), now, image_array(msg))
        except MessageError as e:
            self._image_error = f"{msg.header.frame_id or what}: {e}"
            return None

    def _on_image(self, msg: Any, into: deque[Image]) -> None:
        img = self._image(msg, "camera")
        if img is None:
            return
        with self._lock:
            into.append(img)
        for cb in self.on_image:
            cb(into is self._rgb, img.stamp, img.wall)

    def watch_stereo(self, on_pair: Callable[[np.ndarray, np.ndarray], None] | None) -> None:
        """Call ``on_pair`` (on the link's thread) with each stereo pair of one stamp; None stops.

        The pair is subscribed only while watched: two colour images at the camera's rate are more
        than the rest of the robot's topics together.
        """
        from sensor_msgs.msg import Image as ImageMsg

        m = self.mapping

        def change() -> None:
            self._on_stereo = on_pair
            if on_pair is None:
                for sub in self._stereo_subs:
                    self.node.destroy_subscription(sub)
                self._stereo_subs = []
                self._stereo_last = [None, None]
            elif not self._stereo_subs:
                self._stereo_subs = [
                    self.node.create_subscription(
                        ImageMsg, m.name(name), lambda msg, i=i: self._on_stereo_image(msg, i), self._img_qos
                    )
                    for i, name in enumerate((m.stereo_left, m.stereo_right))
                ]

        if not m.has_stereo:
            raise RobotLinkError("[robot.ros2] names no stereo pair (stereo_left and stereo_right)")
        self._on_executor(change)

    def _on_stereo_image(self, msg: Any, side: int) -> None:  # on the executor's thread
        img = self._image(msg, "stereo camera")
        if img is None:
            return
        other = self._stereo_last[1 - side]
        if other is not None and abs(other.stamp - img.stamp) <= STEREO_SYNC_S:
            self._stereo_last = [None, None]
            left, right = (img, other) if side == 0 else (other, img)
            cb = self._on_stereo
            if cb is not None:
                cb(left.array, right.array)
        else:
            self._stereo_last[side] = img

    def joints(self) -> JointSample:
        with self._lock:
            if not self._joints:
                raise RobotLinkError("no joint state has come from the robot yet")
            return self._joints[-1]

    def joints_at(self, stamp: float) -> JointSample:
        """The joint state nearest ``stamp``."""
        with self._lock:
            if not self._joints:
                raise RobotLinkError("no joint state has come from the robot yet")
            return min(self._joints, key=lambda s: abs(s.stamp - stamp))

    def odom(self) -> tuple[float, float, float, float]:
        with self._lock:
            if self._odom is None:
                raise RobotLinkError("no odometry has come from the robot yet")
            return self._odom

    def intrinsics(self) -> np.ndarray:
        if self._K is None:
            raise RobotLinkError("no camera info has come from the robot yet")
        return self._K.copy()

    def image_pair(self, since: float) -> tuple[Image, Image] | None:
        """The newest RGB and depth images of one stamp (within 50 ms), stamped at ``since`` or later."""
        with self._lock:
            for rgb in reversed(self._rgb):
                if rgb.stamp < since:
                    break
                for d in reversed(self._depth):
                    if abs(d.stamp - rgb.stamp) <= 0.05:
                        return rgb, d
        return None

    def forget_history(self, settle_s: float = 0.05) -> None:
        """After the robot's clock jumped back (a simulator restored): drop what came before, and wait
        for the next joint state."""
        time.sleep(settle_s)  # what was in flight arrives first
        with self._lock:
            self._joints.clear()
            self._rgb.clear()
            self._depth.clear()
        deadline = time.monotonic() + self.mapping.stale_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._joints:
                    return
            time.sleep(0.002)

    @property
    def image_error(self) -> str:
        return self._image_error

    def alive(self) -> str:
        """Empty while joint states keep coming; else why the robot counts as lost."""
        with self._lock:
            last = self._joints[-1].wall if self._joints else None
        age = time.monotonic() - last if last is not None else float("inf")
        if age > self.mapping.stale_s:
            m = self.mapping
            return (
                f"the robot stopped answering: no joint state on {m.name(m.joint_states)} for {age:.1f} s "
                "(is the robot, or `llmhrc sim ros2-bridge`, still running?)"
            )
        return ""

    # ------------------------------------------------------------------ actions

    def trajectory_goal(self, joint_names: Sequence[str], points: Sequence[tuple[float, np.ndarray]]) -> Any:
        from control_msgs.action import FollowJointTrajectory
        from trajectory_msgs.msg import JointTrajectoryPoint

        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = list(joint_names)
        for t, q in points:
            pt = JointTrajectoryPoint()
            pt.positions = [float(v) for v in q]
            set_stamp(pt.time_from_start, t)
            goal.trajectory.points.append(pt)
        return goal

    def gripper_goal(self, position: float, effort: float) -> Any:
        from control_msgs.action import GripperCommand

        goal = GripperCommand.Goal()
        goal.command.position = float(position)
        goal.command.max_effort = float(effort)
        return goal

    def _on_executor(self, request: Callable[[], Any]) -> Any:
        """Run ``request`` on the executor's thread and return what it returns.

        rclpy's ActionClient is not thread-safe: ``send_goal_async`` registers its future in two steps,
        and a response handled on the executor's thread between them fails inside rclpy
        ("list.remove(x): x not in list"). On the one executor thread nothing runs in between.

        Raises:
            RobotLinkError: the executor did not get to it within ``goal_timeout_s`` (the link closed).
        """
        box: dict[str, Any] = {}
        ran = threading.Event()

        def run() -> None:
            try:
                box["value"] = request()
            except Exception as e:  # handed to the caller's thread below
                box["error"] = e
            finally:
                ran.set()

        self._executor.create_task(run)
        if not ran.wait(self.mapping.goal_timeout_s):
            raise RobotLinkError(
                f"the ROS 2 link's executor did not take a request within {self.mapping.goal_timeout_s:g} s "
                "(was the link closed?)"
            )
        if "error" in box:
            raise box["error"]
        return box["value"]

    def _request(self, call: Callable[[], Any]) -> tuple[Any, threading.Event]:
        """``call()`` (an rclpy ``*_async``) on the executor's thread: its future, and an event set when it is done."""
        done = threading.Event()

        def request() -> Any:
            fut = call()
            fut.add_done_callback(lambda _f: done.set())
            return fut

        return self._on_executor(request), done

    def send(self, action: str, goal: Any) -> Any:
        """Send ``goal`` to the ``action`` server; the accepted goal handle.

        Raises:
            RobotLinkError: the server is gone, did not answer within ``goal_timeout_s``, or rejected it.
        """
        client = self.actions[action]
        name = client._action_name
        if not client.server_is_ready():
            raise RobotLinkError(f"the {action} controller's action server {name} is not there")
        fut, done = self._request(lambda: client.send_goal_async(goal))
        if not done.wait(self.mapping.goal_timeout_s):
            self._executor.create_task(fut.cancel)
            raise RobotLinkError(
                f"the {action} controller ({name}) did not answer a goal within {self.mapping.goal_timeout_s:g} s"
            )
        handle = fut.result()
        if handle is None or not handle.accepted:
            raise RobotLinkError(f"the {action} controller ({name}) rejected the goal")
        return handle

    def result_future(self, handle: Any) -> tuple[Any, threading.Event]:
        """The future of ``handle``'s result, and an event set when it comes."""
        return self._request(handle.get_result_async)

    @staticmethod
    def outcome(fut: Any) -> GoalOutcome:
        res = fut.result()
        if res is None:
            return GoalOutcome("lost", None, "no result")
        status = _status_name(res.status)
        detail = getattr(res.result, "error_string", "") or ""
        return GoalOutcome(status, res.result, detail)

    def cancel(self, handles: Sequence[Any], timeout: float | None = None) -> bool:
        """Cancel ``handles``; True once every server acknowledged within ``timeout``."""
        waits = [self._request(h.cancel_goal_async)[1] for h in handles]
        limit = time.monotonic() + (self.mapping.goal_timeout_s if timeout is None else timeout)
        return all(w.wait(max(0.0, limit - time.monotonic())) for w in waits)


def _domain() -> str:
    import os

    return os.environ.get("ROS_DOMAIN_ID", "0")
