"""The bridge's simulator rebuilt on the client's side from its state topic (``bridge.STATE_TOPIC``).

With it a client of ``llmhrc sim ros2-bridge`` checks the task's goal in the simulator's own state
and lets the scripted demonstrator (a simulated person) see the kitchen, as in process. A real
robot has no such topic: its task world is what perception sees.
"""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import mujoco
import numpy as np

from llmhrc.robot.ros2.link import RobotLinkError, Ros2Link
from llmhrc.robot.sim.world import World

WAIT_S = 10.0


class SimMirror:
    """A ``World`` kept in step with the bridge's simulator (``world``; ``sync`` before reading it)."""

    def __init__(self, link: Ros2Link, timeout: float = WAIT_S) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        from llmhrc.robot.ros2.bridge import STATE_TOPIC

        self._lock = threading.Lock()
        self._latest: dict[str, Any] | None = None
        self._applied: tuple[int, float] = (-1, -1.0)
        self._min_epoch = 0
        self._got = threading.Event()
        link.node.create_subscription(
            String, STATE_TOPIC, self._on_state, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        )
        if not self._got.wait(timeout):
            raise RobotLinkError(
                f"no simulator state on {STATE_TOPIC} in {timeout:g} s: the robot is not `llmhrc sim ros2-bridge`"
            )
        first = self._latest
        assert first is not None
        from llmhrc.robot.sim import kitchen
        from llmhrc.robot.sim.tasks import TASKS

        self.task: str | None = first.get("task")
        self.seed = int(first.get("seed", 0))
        spec = TASKS[self.task].scene_spec(self.seed) if self.task in TASKS else kitchen.generate(self.seed)
        self.world = World(spec)
        if len(first["qpos"]) != self.world.model.nq:
            raise RobotLinkError(
                f"the bridge's simulator has {len(first['qpos'])} joint values, this kitchen {self.world.model.nq}: "
                "run the bridge and this client from the same llmhrc version"
            )
        self.sync()

    def _on_state(self, msg: Any) -> None:
        try:
            state = json.loads(msg.data)
        except ValueError:
            return
        with self._lock:
            self._latest = state
        self._got.set()

    @property
    def time(self) -> float:
        with self._lock:
            return float(self._latest["time"]) if self._latest else -1.0

    def _epoch(self) -> int:
        with self._lock:
            return int(self._latest.get("epoch", 0)) if self._latest else -1

    def restored(self, epoch: int) -> None:
        """The bridge was put back to a snapshot (its ``epoch``-th): from now on only its later states count."""
        self._min_epoch = max(self._min_epoch, epoch)
        self.sync()

    def sync(self, after: float | None = None, timeout: float = WAIT_S) -> None:
        """Put the bridge's latest state into ``world`` (one from after robot time ``after`` if given)."""
        deadline = time.monotonic() + timeout

        def behind() -> bool:
            if self._epoch() < self._min_epoch:
                return True
            # (stamps carry nanoseconds: the same instant may read up to 1 ns apart)
            return after is not None and self.time < after - 1e-6

        while behind() and time.monotonic() < deadline:
            time.sleep(0.002)
        with self._lock:
            state = self._latest
        if state is None or int(state.get("epoch", 0)) < self._min_epoch:
            return
        key = (int(state.get("epoch", 0)), float(state["time"]))
        if key == self._applied:
            return
        w = self.world
        w.data.qpos[:] = np.asarray(state["qpos"], dtype=float)
        w.data.qvel[:] = 0.0
        w.data.time = float(state["time"])
        for name, (latched, popped) in state.get("latches", {}).items():
            if name in w.latches:
                w.latches[name].latched, w.latches[name].popped = bool(latched), bool(popped)
        mujoco.mj_forward(w.model, w.data)
        self._applied = key
