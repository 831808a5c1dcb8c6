"""Motion calls and sub-tasks: the typed form of what a plan asks the robot to do."""

from __future__ import annotations

import ast
from dataclasses import dataclass, field

from llmhrc.core.errors import LlmhrcError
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


class CallSyntaxError(LlmhrcError, ValueError):
    """Text that is not one motion call of names and literals."""


MAX_CALL_LENGTH = 200  # characters of one call's text


def literal_arg(node: ast.expr) -> ArgValue | None:
    """A call argument the whitelist allows (a name, a string or a number, negated or not), else None."""
    if isinstance(node, ast.Name):
        return node.id
    negate = isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub)
    value = node.operand if negate else node  # type: ignore[attr-defined]
    if not isinstance(value, ast.Constant) or isinstance(value.value, bool):
        return None
    v = value.value
    if isinstance(v, int | float):
        return -v if negate else v
    return v if isinstance(v, str) and not negate else None


def parse_call(text: str) -> MotionCall:
    """One call such as ``dmp_publish(open_oven_handle)`` read by an AST whitelist (never evaluated).

    Only ``name(arg, ...)`` with names, strings and numbers as arguments is accepted; anything else is a
    :class:`CallSyntaxError` that says why.
    """
    if not isinstance(text, str):
        raise CallSyntaxError(f"a motion call must be text like move_to_position(oven_handle); got {text!r}")
    if len(text) > MAX_CALL_LENGTH:
        raise CallSyntaxError(f"a motion call may be at most {MAX_CALL_LENGTH} characters; got {len(text)}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise CallSyntaxError(f"{text!r} is not a call like move_to_position(oven_handle)") from None
    node = tree.body
    if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Name) or node.keywords:
        raise CallSyntaxError(f"{text!r} is not a plain call like move_to_position(oven_handle)")
    args = [literal_arg(a) for a in node.args]
    if any(a is None for a in args):
        raise CallSyntaxError(f"{text!r}: the arguments of a motion call must be names, strings or numbers")
    return MotionCall(node.func.id, tuple(args))  # type: ignore[arg-type]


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
