"""The understood goal: what a command asks for, as predicates over the scene — or a typed refusal.

The model translates; it does not plan. Its answer is JSON of one of two shapes::

    {"goal": [["inside(apple, microwave)", "door_closed(microwave)"], ["powered(microwave)"]]}
    {"refuse": "no_skill", "about": "cut"}

``goal`` is a list of stages ("first … then …"), each a list of facts that must hold
together. The JSON schema enumerates every fact the scene allows, so a schema-following
model cannot name an object that is not there. ``read_understanding`` checks the rest
(one object in two places at once, too many stages) and says what is wrong.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from llmhrc.core import Scene
from llmhrc.core.catalog import Kind, kind_of_label
from llmhrc.core.goals import (
    PREDICATES,
    Goal,
    GoalSyntaxError,
    Stages,
    conflicts,
    final_goal,
    format_goal,
    parse_goal,
    stages_words,
)
from llmhrc.planner.code import PlanParseError
from llmhrc.skills.learned import LearnedSkill
from llmhrc.skills.templates import TEMPLATES, by_name_only, place_target

MAX_STAGES = 4
MAX_FACTS = 8  # per stage
MAX_ABOUT = 60  # characters of a refusal's "about"

# refusal kind → what it means, said to the person; the model answers one of these
REFUSALS: dict[str, str] = {
    "not_a_request": "that is not a request for something to do in this kitchen",
    "no_skill": "no skill of this robot does that",
    "no_object": "this kitchen has no such thing",
}
# … and the planner itself these: no plan reaches the goal, the goal holds already, the person said no
PLANNER_REFUSALS: dict[str, str] = {
    "unreachable": "no plan of my skills reaches that goal here",
    "already_done": "that holds already",
    "not_meant": "you said that is not what you meant: say it again in other words",
    "too_few": "I see fewer of them than the command needs",
}


@dataclass(frozen=True)
class Understood:
    """A command's goal: stages of facts, reached in order."""

    stages: Stages

    @property
    def goal(self) -> Goal:
        """What must hold at the end (``core.goals.final_goal``)."""
        return final_goal(self.stages)

    def words(self) -> str:
        """``the apple in the microwave, its door closed``."""
        return stages_words(self.stages)

    def predicates(self) -> str:
        return " ; then ".join(format_goal(st) for st in self.stages)

    def to_json(self) -> dict[str, Any]:
        return {"goal": [[str(p) for p in st] for st in self.stages]}


@dataclass(frozen=True)
class Refusal:
    """Why the robot will not act on a command, and what it can do instead.

    Attributes:
        kind: ``not_a_request``, ``no_skill`` or ``no_object`` (``REFUSALS``).
        about: the action or the thing the refusal is about ("cut", "dishwasher"); may be empty.
        command: the command refused.
        alternatives: what the robot can do, in words.
    """

    kind: str
    about: str
    command: str = ""
    alternatives: tuple[str, ...] = ()

    @property
    def reason(self) -> str:
        what = {**REFUSALS, **PLANNER_REFUSALS}.get(self.kind, self.kind)
        if self.kind == "no_object" and self.about:
            what = f"there is no {self.about} here"
        elif self.kind == "no_skill" and self.about:
            what = f"no skill of this robot does {self.about!r}"
        elif self.kind in ("unreachable", "already_done") and self.about:
            what = f"{what}: {self.about}"
        elif self.kind == "too_few" and self.about:
            what = self.about  # the shortfall in words: "I see one cup; the command needs two (...)"
        return what

    def message(self) -> str:
        """The sentence shown to the person."""
        if self.kind == "already_done":
            return f"Nothing to do: {self.reason}."
        instead = f" I can: {'; '.join(self.alternatives)}." if self.alternatives else ""
        return f"I won't do that: {self.reason}.{instead}"

    def to_json(self) -> dict[str, Any]:
        return {
            "refuse": self.kind,
            "about": self.about,
            "reason": self.reason,
            "alternatives": list(self.alternatives),
        }


def capabilities(scene: Scene, learned: Iterable[LearnedSkill] = ()) -> tuple[str, ...]:
    """What the robot can do here, one phrase per template (and per taught skill by name)."""
    out = []
    for t in TEMPLATES.values():
        if t.name in ("skill", "clean_table", "warm_up", "roast"):
            continue
        out.append(t.description)
    out.append("warm up or roast something; clean the table")
    out += [s.description for s in by_name_only(learned)]
    names = ", ".join(n for n in scene.names() if kind_of_label(n) in (Kind.GRASPABLE, Kind.CONTAINER, Kind.APPLIANCE))
    return (*out, f"with what is here: {names}")


def facts(scene: Scene) -> list[str]:
    """Every fact a goal may state in ``scene`` (the schema's enumeration)."""
    names = scene.names()
    kind = {n: kind_of_label(n) for n in names}
    grasp = [n for n in names if kind[n] == Kind.GRASPABLE]
    cont = [n for n in names if kind[n] == Kind.CONTAINER]
    appl = [n for n in names if kind[n] == Kind.APPLIANCE]
    out: list[str] = []
    for o in grasp:
        for d in [*grasp, *cont, *appl]:
            if d == o:
                continue
            out.append(f"{'inside' if place_target(d).endswith('_inside') else 'on'}({o}, {d})")
            if d in grasp:
                out.append(f"stacked({o}, {d})")
            if d not in appl:
                out.append(f"beside({o}, {d})")
        out += [f"holding({o})", f"given({o})", f"on_table({o})"]
    for a in appl:
        out += [f"door_open({a})", f"door_closed({a})", f"powered({a})", f"off({a})"]
    return out


def understanding_schema(scene: Scene, max_stages: int = MAX_STAGES) -> dict[str, Any]:
    """JSON schema of an answer: stages of the scene's facts, or a refusal."""
    fact = {"enum": facts(scene)}
    stage = {"type": "array", "items": fact, "minItems": 1, "maxItems": MAX_FACTS}
    goal = {
        "type": "object",
        "properties": {"goal": {"type": "array", "items": stage, "minItems": 1, "maxItems": max_stages}},
        "required": ["goal"],
        "additionalProperties": False,
    }
    refuse = {
        "type": "object",
        "properties": {
            "refuse": {"enum": list(REFUSALS)},
            "about": {"type": "string", "maxLength": MAX_ABOUT},
        },
        "required": ["refuse", "about"],
        "additionalProperties": False,
    }
    return {"anyOf": [goal, refuse]}


def understanding_prompt(scene: Scene, learned: Iterable[LearnedSkill] = ()) -> str:
    """The system prompt: what to answer and the facts a goal is made of, then the taught skills and the scene.

    What varies per command comes last, so a server's prompt cache keeps the rest between commands.
    """
    preds = "\n".join(f"- {n}({', '.join('ab'[:k])}): {d}" for n, (k, d) in PREDICATES.items())
    taught = [f"- {s.name}: {s.description}" for s in by_name_only(learned)]
    things = [n for n in scene.names() if kind_of_label(n) not in (Kind.HANDLE, Kind.KNOB)]
    parts = [
        "You translate a command for a kitchen robot into the goal it asks for. Do not plan how.",
        "A goal is a list of stages in order; each stage is a list of facts that must then hold:\n" + preds,
        'Answer with JSON only. "warm up the apple": {"goal":[["inside(apple, microwave)","door_closed(microwave)",'
        '"powered(microwave)"]]}. "open the microwave, then put the apple in it": {"goal":[["door_open(microwave)"],'
        '["inside(apple, microwave)"]]}. If the command is not a request for this robot, asks for an action it has no '
        'skill for, or names something not in the scene: {"refuse":"not_a_request"|"no_skill"|"no_object",'
        '"about":"<the action or the missing thing>"}.',
        *(["Taught skills:\n" + "\n".join(taught)] if taught else []),
        f"Objects here: {', '.join(things) or 'nothing'}.",
    ]
    return "\n\n".join(parts)


def read_understanding(data: Any, scene: Scene, command: str = "") -> Understood | Refusal:
    """The typed understanding of a schema-shaped answer; a ``PlanParseError`` says what is off."""
    if not isinstance(data, dict):
        raise PlanParseError('the answer must be an object {"goal": [[...]]} or {"refuse": ..., "about": ...}')
    if "refuse" in data:
        kind = data.get("refuse")
        if kind not in REFUSALS:
            raise PlanParseError(f"refuse must be one of {', '.join(REFUSALS)}, not {kind!r}")
        about = data.get("about", "")
        if not isinstance(about, str):
            raise PlanParseError('"about" must be text')
        return Refusal(kind, about.strip()[:MAX_ABOUT], command)
    stages = data.get("goal")
    if not isinstance(stages, list) or not stages or not all(isinstance(st, list) and st for st in stages):
        raise PlanParseError('"goal" must be a non-empty list of stages, each a non-empty list of facts')
    if len(stages) > MAX_STAGES or any(len(st) > MAX_FACTS for st in stages):
        raise PlanParseError(f"a goal has at most {MAX_STAGES} stages of at most {MAX_FACTS} facts")
    allowed = set(facts(scene))
    out: list[Goal] = []
    for k, st in enumerate(stages, start=1):
        if not all(isinstance(f, str) for f in st):
            raise PlanParseError(f"stage {k}: each fact must be text like on(apple, plate)")
        try:
            goal = parse_goal(list(st))
        except GoalSyntaxError as e:
            raise PlanParseError(f"stage {k}: {e}") from None
        bad = [str(p) for p in goal if str(p) not in allowed]
        if bad:
            raise PlanParseError(
                f"stage {k}: {', '.join(bad)} cannot be a goal in this scene (its objects: {', '.join(scene.names())})"
            )
        clash = conflicts(goal)
        if clash:
            a, b = clash[0]
            raise PlanParseError(f"stage {k}: {a} and {b} cannot both hold")
        out.append(tuple(dict.fromkeys(goal)))
    return Understood(tuple(out))
