"""A VR headset and hand controller (WebXR in the supervisor's page) as a teleoperator.

The page sends one JSON message per XR frame (``parse_vr_message`` checks it):

* ``head``: the headset's yaw and pitch in degrees (left and up positive) in the XR reference space,
  which turn the robot's head (pan and tilt, within its limits);
* ``tracked``: the headset is tracked (else everything holds);
* ``hand``: the right controller's grip position in metres, XR axes (x right, y up, -z forward), or
  null while the controller is not tracked (the hand holds);
* ``hand_q``: its orientation, a unit quaternion (x, y, z, w) in the same axes, or null;
* ``grip``: the squeeze button, the clutch: while it is held, the hand follows the controller's
  displacement since the squeeze, times ``scale``, and its rotation since the squeeze, in the
  robot's base frame (forward is forward);
* ``trigger`` (0 to 1): the gripper, open to closed; ``mark`` and ``done``: the A and B buttons.

Dead-man rules: the hand holds when the grip is released, when the page leaves VR (``active`` false)
or loses tracking (``tracked`` false), and when no message has come for ``timeout_s`` (a slow or
lost websocket: when messages come again with the grip still held, the hand goes on from the same
squeeze). The head holds where it was.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from llmhrc.core.geometry import quat_to_mat, rot_z
from llmhrc.core.plan import GRIPPER_MAX_WIDTH
from llmhrc.teleop.devices import STILL, GripperCommand, TeleopCommand, Teleoperator, TeleopState
from llmhrc.teleop.messages import TeleopMessageError, flag, json_object, number

VR_KEYS = ("active", "tracked", "head", "hand", "hand_q", "grip", "trigger", "mark", "done", "scale", "seq")
HAND_RANGE_M = 5.0  # a controller further than this from the reference space's origin is an error
SCALE_RANGE = (0.1, 3.0)
GRIP_CLOSED, GRIP_OPEN = 0.9, 0.1  # trigger at or above: a grasp ("close"); at or below: "open"
WIDTH_STEP = 0.003  # metres: a trigger in between sends a new width when it moves this much
# XR (x right, y up, z back) to the robot's base frame (x forward, y left, z up)
XR_TO_BASE = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class VRMessage:
    """One checked message from the headset page."""

    active: bool = False
    tracked: bool = False
    head: tuple[float, float] | None = None  # yaw, pitch in degrees
    hand: tuple[float, float, float] | None = None  # XR metres
    hand_q: tuple[float, float, float, float] | None = None  # XR orientation (x, y, z, w)
    grip: bool = False
    trigger: float = 0.0
    mark: bool = False
    done: bool = False
    scale: float | None = None
    seq: int | None = None

    @property
    def look(self) -> tuple[float, float] | None:
        """Where the headset looks, as the robot's head pan and tilt in radians (None: not known)."""
        return None if self.head is None else (math.radians(self.head[0]), math.radians(self.head[1]))


def parse_vr_message(message: str | bytes | Mapping[str, object]) -> VRMessage:
    """Check one message from the headset page, e.g. ``{"active": true, "tracked": true, "head": [30, -20],
    "hand": [0.1, 1.2, -0.3], "grip": true, "trigger": 0.0}``; missing keys take their defaults.

    Raises:
        TeleopMessageError: not a JSON object, an unknown key, or a value of the wrong type or out of
            range; the message says which.
    """
    data = json_object(message, "VR message", VR_KEYS)

    def vector(key: str, n: int, limits: list[tuple[float, float]], unit: str) -> tuple[float, ...] | None:
        v = data.get(key)
        if v is None:
            return None
        if not isinstance(v, list) or len(v) != n:
            raise TeleopMessageError(f"{key} must be a list of {n} numbers ({unit}) or null; got {v!r}")
        return tuple(number(x, f"{key}[{i}] ({unit})", *limits[i]) for i, x in enumerate(v))

    head = vector("head", 2, [(-180.0, 180.0), (-90.0, 90.0)], "yaw and pitch, degrees")
    hand = vector("hand", 3, [(-HAND_RANGE_M, HAND_RANGE_M)] * 3, "metres")
    hand_q = vector("hand_q", 4, [(-1.0, 1.0)] * 4, "a unit quaternion x, y, z, w")
    if hand_q is not None and abs(math.hypot(*hand_q) - 1.0) > 0.05:
        raise TeleopMessageError(f"hand_q must be a unit quaternion; its norm is {math.hypot(*hand_q):.3f}")
    scale = data.get("scale")
    seq = data.get("seq")
    if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int) or seq < 0):
        raise TeleopMessageError(f"seq must be a non-negative integer; got {seq!r}")
    return VRMessage(
        active=flag(data, "active"),
        tracked=flag(data, "tracked"),
        head=head,  # type: ignore[arg-type]
        hand=hand,  # type: ignore[arg-type]
        hand_q=hand_q,  # type: ignore[arg-type]
        grip=flag(data, "grip"),
        trigger=number(data.get("trigger", 0.0), "trigger", 0.0, 1.0),
        mark=flag(data, "mark"),
        done=flag(data, "done"),
        scale=None if scale is None else number(scale, "scale", *SCALE_RANGE),
        seq=seq,
    )


@dataclass(frozen=True)
class _Anchor:
    """Where the controller and the hand's command were at the squeeze."""

    hand: np.ndarray  # XR position
    turn: np.ndarray | None  # XR rotation
    cmd_p: np.ndarray
    cmd_r: np.ndarray
    yaw: np.ndarray  # the base's heading then, as a rotation about z


def _xr_rotation(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return quat_to_mat((w, x, y, z))


@dataclass
class VRTeleoperator:
    """The headset and right controller: ``feed`` it each message, the driver asks ``command``.

    Args:
        scale: the hand moves ``scale`` times the controller's displacement (a message may change it).
        timeout_s: with no message for this long the hand holds (a lost connection).
    """

    scale: float = 1.0
    timeout_s: float = 0.5
    clock: Callable[[], float] = time.monotonic
    name: str = "vr"
    last_fed: float = field(default=-math.inf, init=False)  # clock() of the last message
    last_seq: int | None = field(default=None, init=False)
    _last: VRMessage = field(default_factory=VRMessage, init=False)
    _anchor: _Anchor | None = field(default=None, init=False)
    _pending_mark: bool = field(default=False, init=False)
    _pending_done: bool = field(default=False, init=False)
    _grip_sent: GripperCommand = field(default=None, init=False)

    def feed(self, message: str | bytes | Mapping[str, object]) -> VRMessage:
        """Check and take one message (raises ``TeleopMessageError``; the previous one stays)."""
        msg = parse_vr_message(message)
        self._last, self.last_fed, self.last_seq = msg, self.clock(), msg.seq
        if msg.scale is not None:
            self.scale = msg.scale
        self._pending_mark |= msg.mark
        self._pending_done |= msg.done
        return msg

    @property
    def active(self) -> bool:
        """A person is in VR and their messages are coming."""
        return self._last.active and self.clock() - self.last_fed <= self.timeout_s

    def command(self, state: TeleopState) -> TeleopCommand:
        mark, done = self._pending_mark, self._pending_done
        self._pending_mark = self._pending_done = False
        m = self._last
        if not m.active:
            self._grip_sent = None  # out of VR: entering again takes the trigger as it is then
        if not (m.active and m.tracked):
            self._anchor = None  # the clutch lets go: a new squeeze anchors again
            return replace(STILL, mark=mark, done=done)
        if not self.active:  # silence: hold; the squeeze still held goes on from its anchor
            return replace(STILL, mark=mark, done=done)
        if self._grip_sent is None:  # entering VR changes nothing: the trigger acts once it moves
            self._grip_sent = self._trigger_command(m.trigger)
        position = rotation = None
        if m.grip and m.hand is not None:
            hand = np.asarray(m.hand, float)
            turn = None if m.hand_q is None else _xr_rotation(m.hand_q)
            a = self._anchor
            if a is None or (a.turn is None) != (turn is None):
                cmd = state.command_pose
                a = self._anchor = _Anchor(hand, turn, cmd.p.copy(), cmd.rotation.copy(), rot_z(state.base[2]))
            to_world = a.yaw @ XR_TO_BASE  # XR axes -> the base frame at the squeeze -> the world
            position = tuple(float(v) for v in a.cmd_p + to_world @ (hand - a.hand) * self.scale)
            if turn is not None and a.turn is not None:
                relative = to_world @ (turn @ a.turn.T) @ to_world.T
                rotation = tuple(float(v) for v in (relative @ a.cmd_r).reshape(-1))
        else:
            self._anchor = None
        return TeleopCommand(
            gripper=self._gripper(m.trigger),
            mark=mark,
            done=done,
            position=position,  # type: ignore[arg-type]
            rotation=rotation,
            head=m.look,
        )

    @staticmethod
    def _trigger_command(trigger: float) -> GripperCommand:
        if trigger >= GRIP_CLOSED:
            return "close"
        if trigger <= GRIP_OPEN:
            return "open"
        return round((1.0 - trigger) * GRIPPER_MAX_WIDTH, 4)

    def _gripper(self, trigger: float) -> GripperCommand:
        """The trigger as a gripper command, only when it changed: a grasp, open, or a width between."""
        want = self._trigger_command(trigger)
        last = self._grip_sent
        if isinstance(want, float) and isinstance(last, float) and abs(want - last) < WIDTH_STEP:
            return None
        if want == last:
            return None
        self._grip_sent = want
        return want


@dataclass
class WithVR:
    """A person's devices while teaching from the page: the headset while they are in VR, else the other
    (the browser joystick); the marks and the end of either count."""

    vr: VRTeleoperator
    other: Teleoperator
    name: str = "browser"

    def command(self, state: TeleopState) -> TeleopCommand:
        a, b = self.vr.command(state), self.other.command(state)
        main = a if self.vr.active else b
        grip = main.gripper if main.gripper is not None else (b.gripper if self.vr.active else a.gripper)
        return replace(main, gripper=grip, mark=a.mark or b.mark, done=a.done or b.done)
