"""Motion calls and sub-tasks: the typed form of what a plan asks the robot to do."""

from __future__ import annotations

from dataclasses import dataclass, field

from llmhrc.core.goals import Goal

ArgValue = str | float | int

# the named commands of gripper_control (besides a width in metres)
GRIPPER_COMMANDS = ("open", "close", "close_low")
GRIPPER_MAX_WIDTH = 0.13  # metres between the fingers, fully open (the HSR's)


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


@dataclass(frozen=True)
class Plan:
    """What the planner answers: sub-tasks, each a list of motion calls.

    A short-horizon plan has one sub-task (the command itself); a long-horizon plan
    has several, run in order. ``goal`` is what the task it was planned for should
    leave true, when known (the feasibility checker and the simulator read it).
    """

    subtasks: tuple[SubTask, ...]
    goal: Goal = ()

    @property
    def long_horizon(self) -> bool:
        return len(self.subtasks) > 1

    def calls(self) -> list[MotionCall]:
        return [c for st in self.subtasks for c in st.calls]
