"""Motion calls and sub-tasks: the typed form of what a plan asks the robot to do."""

from __future__ import annotations

from dataclasses import dataclass, field

ArgValue = str | float | int

# the named commands of gripper_control (besides a width in metres)
GRIPPER_COMMANDS = ("open", "close", "close_low")


@dataclass(frozen=True)
class MotionCall:
    """One call of a motion function, e.g. ``move_to_position("apple")``."""

    name: str
    args: tuple[ArgValue, ...] = ()

    def __str__(self) -> str:
        def fmt(v: ArgValue) -> str:
            return f"{v:g}" if isinstance(v, float) else str(v)

        return f"{self.name}({', '.join(fmt(a) for a in self.args)})"


@dataclass(frozen=True)
class SubTask:
    """A named short-horizon task: an ordered list of motion calls."""

    description: str
    calls: tuple[MotionCall, ...] = field(default_factory=tuple)
