"""Goals: what a task or sub-task should leave true, as named predicates on objects.

The same names are read by the symbolic feasibility checker (``planner.feasibility``)
and by the simulator's success checks (``robot.sim.tasks``), so "feasible" and
"succeeded" talk about one goal.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# predicate name → its arity and what it means
PREDICATES: dict[str, tuple[int, str]] = {
    "on": (2, "object a rests on b (a plate, a bowl, another cup)"),
    "stacked": (2, "one of a and b rests on the other (stack two cups, either way up)"),
    "inside": (2, "object a is inside b (a container or an appliance's cavity)"),
    "door_open": (1, "the appliance's door is open"),
    "door_closed": (1, "the appliance's door is closed"),
    "powered": (1, "the appliance's knob is turned on"),
}

_TEXT = re.compile(r"^\s*([a-z_]+)\s*\(\s*([^()]*)\)\s*$")


class GoalSyntaxError(ValueError):
    """A goal written as text could not be read."""


@dataclass(frozen=True)
class Predicate:
    """One fact, e.g. ``inside(apple, microwave)``."""

    name: str
    args: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.name not in PREDICATES:
            raise GoalSyntaxError(f"unknown goal predicate {self.name!r}; use one of {', '.join(PREDICATES)}")
        arity = PREDICATES[self.name][0]
        if len(self.args) != arity:
            raise GoalSyntaxError(f"{self.name} takes {arity} argument(s), got {len(self.args)}: {self.args}")

    def __str__(self) -> str:
        return f"{self.name}({', '.join(self.args)})"

    @staticmethod
    def parse(text: str) -> Predicate:
        """``"on(apple, plate)"`` → ``Predicate("on", ("apple", "plate"))``."""
        m = _TEXT.match(text)
        if not m:
            raise GoalSyntaxError(f"cannot read goal {text!r}: write it like on(apple, plate)")
        args = tuple(a.strip() for a in m.group(2).split(",") if a.strip())
        return Predicate(m.group(1), args)


Goal = tuple[Predicate, ...]


def parse_goal(items: str | list[str] | tuple[str, ...]) -> Goal:
    """A goal from ``"on(apple, plate) & powered(microwave)"`` or a list of such strings."""
    if isinstance(items, str):
        items = [p for p in re.split(r"\s*(?:&|;|\band\b)\s*", items) if p.strip()]
    return tuple(Predicate.parse(p) for p in items)


def format_goal(goal: Goal) -> str:
    return " & ".join(str(p) for p in goal) if goal else "(none)"
