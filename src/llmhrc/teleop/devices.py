"""Teleoperation input devices behind one interface.

Every tick a ``Teleoperator`` is shown the robot's state and answers a ``TeleopCommand``: a
Cartesian velocity of the grasp site (linear m/s, angular rad/s about the hand, in the robot's
base frame or the world frame) or a position for it to go to, an optional gripper command and head
pan/tilt, and the flags ``mark`` (cut the demonstration into segments here) and ``done``. Devices:
the terminal keyboard, a browser joystick/gamepad fed by JSON messages (the adapter; the websocket
comes with the web UI), a VR headset and controller (``teleop.vr``), and
``teleop.scripted.ScriptedDemonstrator``, which stands in for a person.
"""

from __future__ import annotations

import math
import os
import select
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Literal, Protocol

from llmhrc.core import Pose
from llmhrc.core.plan import GRIPPER_COMMANDS, GRIPPER_MAX_WIDTH
from llmhrc.teleop.messages import TeleopMessageError, flag, json_object, number

MAX_LINEAR = 0.25  # m/s: the fastest the hand may be commanded to move
MAX_ANGULAR = 1.0  # rad/s

Vec3 = tuple[float, float, float]
GripperCommand = str | float | None


@dataclass(frozen=True)
class TeleopState:
    """What a teleoperator sees each tick.

    Attributes:
        time: simulated (or robot) seconds.
        pose: the measured grasp-site pose.
        command_pose: the pose being commanded (where the hand is being driven).
        gripper_width: metres between the fingers.
        base: the base's (x, y, yaw).
    """

    time: float
    pose: Pose
    command_pose: Pose
    gripper_width: float
    base: tuple[float, float, float]


@dataclass(frozen=True)
class TeleopCommand:
    """One tick's command; all zero means hold still."""

    linear: Vec3 = (0.0, 0.0, 0.0)
    angular: Vec3 = (0.0, 0.0, 0.0)
    frame: Literal["base", "world"] = "base"
    gripper: GripperCommand = None  # "open", "close", "close_low", a width in metres, or None: no change
    mark: bool = False  # a segment boundary of the demonstration
    done: bool = False  # the demonstration is finished
    position: Vec3 | None = None  # a world-frame hand position to go to (VR's clutch), instead of ``linear``
    rotation: tuple[float, ...] | None = None  # and a world-frame hand rotation (3x3, row-major), not ``angular``
    head: tuple[float, float] | None = None  # the head's pan and tilt (radians) to turn to, or None


STILL = TeleopCommand()


class Teleoperator(Protocol):
    """An input device: answers a command for every tick."""

    name: str

    def command(self, state: TeleopState) -> TeleopCommand: ...


# ---------------------------------------------------------------------------- keyboard

KEY_HELP = (
    "W/S forward/back, A/D left/right, R/F up/down, arrows: yaw (left/right) and pitch (up/down), "
    "Q/E roll, space: close/open the gripper, M or Enter: mark a segment boundary, X or Esc: done"
)


@dataclass(frozen=True)
class KeyAction:
    """What one key does: a unit velocity direction, or a gripper toggle, mark or done."""

    linear: Vec3 = (0.0, 0.0, 0.0)
    angular: Vec3 = (0.0, 0.0, 0.0)
    toggle_gripper: bool = False
    mark: bool = False
    done: bool = False

    @property
    def moves(self) -> bool:
        return any(self.linear) or any(self.angular)


# base frame: x forward, y left, z up; angular about the same axes through the hand
KEYMAP: dict[str, KeyAction] = {
    "w": KeyAction(linear=(1.0, 0.0, 0.0)),
    "s": KeyAction(linear=(-1.0, 0.0, 0.0)),
    "a": KeyAction(linear=(0.0, 1.0, 0.0)),
    "d": KeyAction(linear=(0.0, -1.0, 0.0)),
    "r": KeyAction(linear=(0.0, 0.0, 1.0)),
    "f": KeyAction(linear=(0.0, 0.0, -1.0)),
    "left": KeyAction(angular=(0.0, 0.0, 1.0)),
    "right": KeyAction(angular=(0.0, 0.0, -1.0)),
    "up": KeyAction(angular=(0.0, -1.0, 0.0)),  # pitch the hand up
    "down": KeyAction(angular=(0.0, 1.0, 0.0)),
    "q": KeyAction(angular=(1.0, 0.0, 0.0)),
    "e": KeyAction(angular=(-1.0, 0.0, 0.0)),
    "space": KeyAction(toggle_gripper=True),
    "m": KeyAction(mark=True),
    "enter": KeyAction(mark=True),
    "x": KeyAction(done=True),
    "esc": KeyAction(done=True),
}

_ESCAPES = {"\x1b[A": "up", "\x1b[B": "down", "\x1b[C": "right", "\x1b[D": "left"}


def parse_keys(data: str) -> list[str]:
    """Key names in a chunk of terminal input: letters (lower case), arrows, space, enter, esc."""
    keys: list[str] = []
    i = 0
    while i < len(data):
        seq = data[i : i + 3]
        if seq in _ESCAPES:
            keys.append(_ESCAPES[seq])
            i += 3
            continue
        ch = data[i]
        i += 1
        if ch == "\x1b":
            keys.append("esc")
        elif ch == " ":
            keys.append("space")
        elif ch in "\r\n":
            keys.append("enter")
        elif ch.isprintable():
            keys.append(ch.lower())
    return keys


def key_action(key: str) -> KeyAction | None:
    """What ``key`` does (None: nothing)."""
    return KEYMAP.get(key)


class KeyboardTeleoperator:
    """Drive the hand from the terminal (see ``KEY_HELP``); keys are read without blocking.

    A terminal reports presses, not releases: a press moves the hand for ``hold_s`` (long enough
    to bridge the terminal's auto-repeat delay), each repeat of a held key for ``repeat_s`` more,
    so holding a key moves continuously and letting go stops within ``repeat_s``.

    Args:
        read: returns the characters typed since the last call, without waiting; default: stdin
            in cbreak mode while the teleoperator is used as a context manager.
        clock: monotonic seconds (injectable for tests).
        linear_speed, angular_speed: speed of one key, m/s and rad/s.
        hold_s, repeat_s: how long a first press and a repeat keep moving.
    """

    name = "keyboard"

    def __init__(
        self,
        read: Callable[[], str] | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        linear_speed: float = 0.08,
        angular_speed: float = 0.4,
        hold_s: float = 0.5,
        repeat_s: float = 0.12,
    ) -> None:
        self._read = read or self._read_stdin
        self._clock = clock
        self.linear_speed = linear_speed
        self.angular_speed = angular_speed
        self.hold_s = hold_s
        self.repeat_s = repeat_s
        self._until: dict[str, float] = {}
        self._closed: bool | None = None
        self._saved_tty: list | None = None

    def __enter__(self) -> KeyboardTeleoperator:
        if sys.stdin.isatty():
            import termios
            import tty

            fd = sys.stdin.fileno()
            self._saved_tty = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._saved_tty is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved_tty)
            self._saved_tty = None

    @staticmethod
    def _read_stdin() -> str:
        try:
            fd = sys.stdin.fileno()
        except (AttributeError, OSError, ValueError):  # no terminal (a test runner's stdin): no keys
            return ""
        out = b""
        while select.select([fd], [], [], 0.0)[0]:
            chunk = os.read(fd, 64)
            if not chunk:
                break
            out += chunk
        return out.decode(errors="ignore")

    def command(self, state: TeleopState) -> TeleopCommand:
        now = self._clock()
        if self._closed is None:
            self._closed = state.gripper_width < 0.5 * GRIPPER_MAX_WIDTH
        gripper: GripperCommand = None
        mark = done = False
        for key in parse_keys(self._read()):
            act = key_action(key)
            if act is None:
                continue
            if act.moves:
                held = self._until.get(key, -math.inf) >= now
                self._until[key] = max(self._until.get(key, -math.inf), now + (self.repeat_s if held else self.hold_s))
            if act.toggle_gripper:
                self._closed = not self._closed
                gripper = "close" if self._closed else "open"
            mark |= act.mark
            done |= act.done
        lin = [0.0, 0.0, 0.0]
        ang = [0.0, 0.0, 0.0]
        for key, until in list(self._until.items()):
            if until < now:
                del self._until[key]
                continue
            act = KEYMAP[key]
            for i in range(3):
                lin[i] += act.linear[i] * self.linear_speed
                ang[i] += act.angular[i] * self.angular_speed
        return TeleopCommand(tuple(lin), tuple(ang), "base", gripper, mark, done)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- browser

MESSAGE_KEYS = ("vx", "vy", "vz", "wx", "wy", "wz", "gripper", "mark", "done", "frame")


def parse_message(message: str | bytes | Mapping[str, object]) -> TeleopCommand:
    """Validate one browser message, e.g. ``{"vx": 0.05, "vy": 0, "vz": 0, "wz": 0.2, "gripper": "close"}``.

    ``vx``, ``vy``, ``vz`` (m/s) and ``wx``, ``wy``, ``wz`` (rad/s) are in the robot's base frame unless
    ``"frame": "world"``; missing ones are 0. ``gripper``: ``open``, ``close``, ``close_low``, a width
    in metres or null. ``mark`` and ``done`` are booleans.

    Raises:
        TeleopMessageError: not JSON, not an object, an unknown key, a value of the wrong type or
            out of range; the message says which.
    """
    data = json_object(message, "teleoperation message", MESSAGE_KEYS)
    lin = tuple(number(data.get(k, 0.0), f"{k} (m/s)", -MAX_LINEAR, MAX_LINEAR) for k in ("vx", "vy", "vz"))
    ang = tuple(number(data.get(k, 0.0), f"{k} (rad/s)", -MAX_ANGULAR, MAX_ANGULAR) for k in ("wx", "wy", "wz"))
    grip = data.get("gripper")
    if isinstance(grip, str):
        if grip not in GRIPPER_COMMANDS:
            raise TeleopMessageError(f"gripper {grip!r}: use one of {', '.join(GRIPPER_COMMANDS)}, a width or null")
    elif grip is not None:
        grip = number(grip, "gripper width (m)", 0.0, GRIPPER_MAX_WIDTH)
    frame = data.get("frame", "base")
    if frame not in ("base", "world"):
        raise TeleopMessageError(f"frame must be 'base' or 'world'; got {frame!r}")
    return TeleopCommand(lin, ang, frame, grip, flag(data, "mark"), flag(data, "done"))  # type: ignore[arg-type]


@dataclass
class BrowserTeleoperator:
    """A browser joystick or gamepad: ``feed`` it each websocket message, the driver asks ``command``.

    Velocities hold until the next message; when none has arrived for ``timeout_s`` the hand
    stops (a dead-man switch for a dropped connection). Gripper, mark and done act once.
    """

    timeout_s: float = 0.5
    clock: Callable[[], float] = time.monotonic
    name: str = "browser"
    _last: TeleopCommand = field(default=STILL, init=False)
    _at: float = field(default=-math.inf, init=False)
    _pending: list[TeleopCommand] = field(default_factory=list, init=False)

    def feed(self, message: str | bytes | Mapping[str, object]) -> TeleopCommand:
        """Validate and take one message (raises ``TeleopMessageError``; the previous command stays)."""
        cmd = parse_message(message)
        self._last, self._at = cmd, self.clock()
        if cmd.gripper is not None or cmd.mark or cmd.done:
            self._pending.append(cmd)
        return cmd

    def command(self, state: TeleopState) -> TeleopCommand:
        fresh = self.clock() - self._at <= self.timeout_s
        base = self._last if fresh else STILL
        grip: GripperCommand = None
        mark = done = False
        for p in self._pending:
            grip = p.gripper if p.gripper is not None else grip
            mark |= p.mark
            done |= p.done
        self._pending.clear()
        return TeleopCommand(base.linear, base.angular, base.frame, grip, mark, done)
