"""``Ros2SimRobot``: ``Ros2Robot`` on `llmhrc sim ros2-bridge`, with what only a simulator can do:
save its whole state and go back to it (``Snapshots``: teaching outside a session restarts the
sub-task from the scene as it was)."""

from __future__ import annotations

import itertools
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from llmhrc.robot.ros2.bridge import REPLY_TOPIC, REQUEST_TOPIC
from llmhrc.robot.ros2.link import RobotLinkError
from llmhrc.robot.ros2.robot import Ros2Robot

REPLY_S = 10.0  # wall seconds the bridge may take to answer


@dataclass(frozen=True)
class BridgeSnapshot:
    """A snapshot kept by the bridge (``key``) and what this side knew then."""

    key: str
    held: Any
    grasp_candidate: Any
    q_cmd: np.ndarray
    grip_cmd: float


class Ros2SimRobot(Ros2Robot):
    """``Ros2Robot`` plus snapshots through the bridge's request topic (see ``bridge``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        self._String = String
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        node = self.link.node
        self._req = node.create_publisher(String, REQUEST_TOPIC, qos)
        self._replies: dict[str, dict] = {}
        self._reply_cv = threading.Condition()
        node.create_subscription(String, REPLY_TOPIC, self._on_reply, qos)
        self._ids = itertools.count()
        self.on_restore: list[Callable[[int], None]] = []  # the bridge's restore count, once it is back

    def _on_reply(self, msg: Any) -> None:
        try:
            reply = json.loads(msg.data)
        except ValueError:
            return
        with self._reply_cv:
            self._replies[str(reply.get("id"))] = reply
            self._reply_cv.notify_all()

    def _ask(self, op: str, **fields: Any) -> dict:
        rid = f"{id(self)}-{next(self._ids)}"
        msg = self._String()
        msg.data = json.dumps({"id": rid, "op": op, **fields})
        with self._reply_cv:
            # the request topic may not be matched yet right after connecting: send until answered
            for _ in range(int(REPLY_S / 0.5)):
                self._req.publish(msg)
                if self._reply_cv.wait_for(lambda: rid in self._replies, timeout=0.5):
                    break
            reply = self._replies.pop(rid, None)
        if reply is None:
            raise RobotLinkError(f"the bridge did not answer {op} in {REPLY_S:g} s")
        if not reply.get("ok"):
            raise RobotLinkError(f"the bridge refused {op}: {reply.get('error', '?')}")
        return reply

    def snapshot(self) -> BridgeSnapshot:
        """The simulator's whole state, kept by the bridge, and this side's."""
        self._hold_still()
        key = self._ask("snapshot")["snapshot"]
        return BridgeSnapshot(key, self.held, self._grasp_candidate, self._q_cmd.copy(), self._grip_cmd)

    def restore(self, snap: object) -> None:
        """Put the simulator back to ``snap`` (goals in flight are cancelled first)."""
        if not isinstance(snap, BridgeSnapshot):
            raise TypeError(f"restore takes a snapshot of this robot, not {type(snap).__name__}")
        self._hold_still()
        reply = self._ask("restore", snapshot=snap.key)
        self.link.forget_history()
        for cb in self.on_restore:
            cb(int(reply.get("epoch", 0)))
        self.held, self._grasp_candidate, self._q_cmd, self._grip_cmd = (
            snap.held, snap.grasp_candidate, snap.q_cmd.copy(), snap.grip_cmd)  # fmt: skip
