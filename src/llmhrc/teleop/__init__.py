"""Teleoperation: input devices (keyboard, browser joystick, a scripted demonstrator), the driver, the recorder."""

from llmhrc.teleop.devices import (
    MAX_ANGULAR,
    MAX_LINEAR,
    BrowserTeleoperator,
    KeyboardTeleoperator,
    TeleopCommand,
    Teleoperator,
    TeleopMessageError,
    TeleopState,
    parse_message,
)
from llmhrc.teleop.driver import DriveResult, drive
from llmhrc.teleop.recorder import Demonstration, DemonstrationError, Recorder, segments
from llmhrc.teleop.scripted import DEMOS, ScriptedDemonstrator

__all__ = [
    "DEMOS",
    "MAX_ANGULAR",
    "MAX_LINEAR",
    "BrowserTeleoperator",
    "Demonstration",
    "DemonstrationError",
    "DriveResult",
    "KeyboardTeleoperator",
    "Recorder",
    "ScriptedDemonstrator",
    "TeleopCommand",
    "TeleopMessageError",
    "TeleopState",
    "Teleoperator",
    "drive",
    "parse_message",
    "segments",
]
