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
    "off": (1, "the appliance's knob is turned off"),
    "holding": (1, "the robot holds object a in its hand"),
    "given": (1, "the robot holds object a out to the person in front of it"),
    "on_table": (1, "object a stands on the table, not on or in anything"),
    "beside": (2, "object a stands on the table next to b"),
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


Stages = tuple[Goal, ...]  # "first … then …": reach stage 1, then stage 2 from there, …

PLACE = ("on", "stacked", "inside", "holding", "given", "on_table", "beside")  # where an object is


def subjects(p: Predicate) -> tuple[tuple[str, str], ...]:
    """What ``p`` is a fact about: an object's place, a door, a knob (a later stage's fact replaces it)."""
    if p.name in PLACE:
        return tuple(("place", a) for a in (p.args if p.name == "stacked" else p.args[:1]))
    if p.name in ("door_open", "door_closed"):
        return (("door", p.args[0]),)
    return (("power", p.args[0]),)


def conflicts(goal: Goal) -> list[tuple[Predicate, Predicate]]:
    """Pairs of predicates of one stage that cannot both hold (a door open and closed, an object in two places)."""
    out = []
    for i, a in enumerate(goal):
        for b in goal[i + 1 :]:
            shared = set(subjects(a)) & set(subjects(b))
            if shared and a != b and not (a.name == b.name == "stacked"):
                out.append((a, b))
    return out


def final_goal(stages: Stages) -> Goal:
    """What must hold at the end: the last stage, and every earlier fact no later stage replaces."""
    out: list[Predicate] = []
    for k, stage in enumerate(stages):
        later = {s for st in stages[k + 1 :] for p in st for s in subjects(p)}
        out += [p for p in stage if p not in out and not set(subjects(p)) & later]
    return tuple(out)


def parse_stages(items: list) -> Stages:
    """Stages from ``[["inside(apple, microwave)"], ["powered(microwave)"]]`` (a flat list is one stage)."""
    if items and all(isinstance(x, str) for x in items):
        return (parse_goal(items),)
    return tuple(parse_goal(list(st)) for st in items)


def _spoken(name: str) -> str:
    return name.replace("_", " ")


def _words(p: Predicate, prev: Predicate | None) -> str:
    a = _spoken(p.args[0])
    same = prev is not None and p.args[0] in prev.args
    its = "its" if same else f"the {a}'s"
    return {
        "on": lambda: f"the {a} on the {_spoken(p.args[1])}",
        "stacked": lambda: f"{p.args[0]} and {p.args[1]} stacked",
        "inside": lambda: f"the {a} in the {_spoken(p.args[1])}",
        "door_open": lambda: f"{its} door open",
        "door_closed": lambda: f"{its} door closed",
        "powered": lambda: f"{'it' if same else 'the ' + a} switched on",
        "off": lambda: f"{'it' if same else 'the ' + a} switched off",
        "holding": lambda: f"the {a} in the robot's hand",
        "given": lambda: f"the {a} handed to you",
        "on_table": lambda: f"the {a} on the table",
        "beside": lambda: f"the {a} on the table beside the {_spoken(p.args[1])}",
    }[p.name]()


def goal_words(goal: Goal) -> str:
    """A goal in words: ``the apple in the microwave, its door closed, it switched on``."""
    parts: list[str] = []
    prev: Predicate | None = None
    for p in goal:
        link = prev if prev is not None and p.args[0] in prev.args else None
        parts.append(_words(p, link))
        prev = p
    return ", ".join(parts) if parts else "nothing"


def stages_words(stages: Stages) -> str:
    """Stages in words, ``first …, then …``."""
    said = [goal_words(st) for st in stages]
    if len(said) == 1:
        return said[0]
    return "first " + ", then ".join(said)
