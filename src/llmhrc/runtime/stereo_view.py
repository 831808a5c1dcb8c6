"""What a person in VR sees: the robot's stereo pair, rendered only while they look.

The page's VR messages keep the view ``touch``-ed; the first attaches to the robot's ``on_stereo``
(``robot.abilities.StreamsStereo``) and the view lets go once none has come for ``idle_s``, so the
pair is rendered only while someone is in VR. A robot without a stereo pair shows its head camera
to both eyes (``mono``).

At a pause the robot's control loop waits (``RunControl``); ``step_while_held`` is the pause's hook:
while a person is in VR the held robot goes on (``StepsWhileHeld``), so their head still turns the
robot's and the pair is still rendered, and nothing else moves.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from llmhrc.robot.abilities import StepsWhileHeld, StreamsStereo
from llmhrc.runtime.session_views import jpeg

IDLE_S = 2.0
HEAD_FRESH_S = 0.5  # a head pose older than this (a lost headset or websocket) turns nothing
MAX_HELD_STEPS = 5  # held steps per call at most, when the pause's thread was slow to call
QUALITY = 70  # JPEG: a 1280 x 480 pair encodes and decodes in a few ms


class StereoView:
    """The latest stereo pair of ``robot`` while VR looks; ``jpeg`` gives both eyes side by side."""

    def __init__(self, robot: object, mono: Callable[[], np.ndarray | None], idle_s: float = IDLE_S) -> None:
        self._robot = robot if isinstance(robot, StreamsStereo) else None
        self._mono = mono
        self.idle_s = idle_s
        self._lock = threading.Lock()
        self._pair: tuple[np.ndarray, np.ndarray] | None = None
        self._count = 0  # pairs rendered since attached
        self._jpeg: tuple[int, bytes] | None = None
        self._seen = -float("inf")
        self._watch: threading.Timer | None = None
        self._held = robot if isinstance(robot, StepsWhileHeld) else None
        self._head: tuple[float, float] | None = None  # radians, from the latest VR message
        self._held_at: float | None = None  # time.monotonic() of the last held step

    @property
    def stereo(self) -> bool:
        """The robot has a stereo pair (else both eyes see the head camera)."""
        return self._robot is not None

    @property
    def attached(self) -> bool:
        robot = self._robot
        return robot is not None and self._on_pair in robot.on_stereo

    @property
    def count(self) -> int:
        return self._count

    def touch(self, head: tuple[float, float] | None = None) -> None:
        """A person is in VR now: render the pair (from the robot's next control step on); ``head``
        (pan, tilt in radians, None: not tracked) is where they look, for ``step_while_held``."""
        self._seen = time.monotonic()
        self._head = head
        robot = self._robot
        if robot is None or self.attached:
            return
        with self._lock:
            self._pair, self._count, self._jpeg = None, 0, None
        robot.on_stereo.append(self._on_pair)
        self._arm_watch()

    def step_while_held(self) -> None:
        """The pause's hook (``RunControl.while_held``, on the thread that waits): while someone is in
        VR, step the held robot by the wall time since the last call, the head towards where they look."""
        now = time.monotonic()
        robot, last = self._held, self._held_at
        if robot is None or now - self._seen > HEAD_FRESH_S:
            self._held_at = None  # nobody in VR: the paused robot stays exactly as it is
            return
        self._held_at = now
        steps = 1 if last is None else min(MAX_HELD_STEPS, max(1, round((now - last) / robot.control_dt)))
        for _ in range(steps):
            robot.step_held(self._head)

    def detach(self) -> None:
        robot = self._robot
        if robot is not None and self._on_pair in robot.on_stereo:
            robot.on_stereo.remove(self._on_pair)
        if self._watch is not None:
            self._watch.cancel()
            self._watch = None

    def _arm_watch(self) -> None:
        self._watch = threading.Timer(self.idle_s / 2, self._check_idle)
        self._watch.daemon = True
        self._watch.start()

    def _check_idle(self) -> None:
        if time.monotonic() - self._seen > self.idle_s:
            self.detach()
        elif self.attached:
            self._arm_watch()

    def _on_pair(self, left: np.ndarray, right: np.ndarray) -> None:  # on the robot's thread
        with self._lock:
            self._pair = (left, right)
            self._count += 1

    def jpeg(self) -> tuple[int, bytes] | None:
        """(the pair's number, JPEG of left | right); before the first pair, the head camera twice (0)."""
        with self._lock:
            pair, count, cached = self._pair, self._count, self._jpeg
        if cached is not None and cached[0] == count:
            return cached
        if pair is None:
            mono = self._mono()
            if mono is None:
                return None
            return 0, jpeg(np.concatenate([mono, mono], axis=1), QUALITY)
        out = (count, jpeg(np.concatenate(pair, axis=1), QUALITY))
        with self._lock:
            self._jpeg = out
        return out
