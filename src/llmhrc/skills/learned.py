"""Learned skills: DMPs taught by a person, called with ``dmp_publish(NAME)``.

The DMP library (SQLite) stores them; the planner sees each one's name, description
and declared effects, so plans that use a learned skill can be validated and checked
for feasibility like any other.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from llmhrc.core.goals import Goal, parse_goal
from llmhrc.core.jsonsafe import loads
from llmhrc.skills.basic import BASIC_LIBRARY, Param, SkillSpec

DMP_PUBLISH = SkillSpec(
    "dmp_publish",
    (Param("name", "skill", "the name of a learned skill"),),
    "plays back a skill learned from a human demonstration (a DMP), from the robot's current pose to the "
    "goal in the target object's current frame.",
)


@dataclass(frozen=True)
class LearnedSkill:
    """What the planner knows about one taught skill.

    Attributes:
        name: action + target, e.g. ``open_oven_handle``.
        description: what it does, for the prompt.
        target: the object the demonstration was recorded relative to (``oven_handle``).
        effects: what holds after it: the goal of the sub-task it was taught for
            (empty for a segment that only gets somewhere, e.g. the approach).
        grasps: the hand ends closed on ``target`` (e.g. the approach segment).
    """

    name: str
    description: str
    target: str
    effects: Goal = ()
    grasps: bool = False


def library_with(learned: Iterable[LearnedSkill] = ()) -> dict[str, SkillSpec]:
    """The basic library, plus ``dmp_publish`` when any skill has been learned."""
    out = dict(BASIC_LIBRARY)
    if list(learned):
        out[DMP_PUBLISH.name] = DMP_PUBLISH
    return out


def skill_from_dict(d: Mapping[str, object]) -> LearnedSkill:
    """A declaration ``{"name", "description", "target", "effects": ["door_open(oven)"], "grasps"}``."""
    if not isinstance(d, Mapping):
        raise ValueError(f"a learned skill must be an object with name, target and effects; got {str(d)[:60]}")
    effects = d.get("effects", ())
    if not isinstance(effects, list | tuple) or not all(isinstance(e, str) for e in effects):
        raise ValueError(f"the effects of learned skill {str(d.get('name'))[:60]!r} must be a list of predicates")
    try:
        return LearnedSkill(
            name=str(d["name"]),
            description=str(d.get("description", "")),
            target=str(d["target"]),
            effects=parse_goal(list(effects)),
            grasps=bool(d.get("grasps", False)),
        )
    except KeyError as e:
        raise ValueError(f"a learned skill needs {e.args[0]!r} (it has: {', '.join(map(str, d))[:120]})") from None


def skill_to_dict(s: LearnedSkill) -> dict[str, object]:
    return {
        "name": s.name,
        "description": s.description,
        "target": s.target,
        "effects": [str(p) for p in s.effects],
        "grasps": s.grasps,
    }


def load_skill_declarations(path: str | Path) -> list[LearnedSkill]:
    """Learned skills declared in a JSON file (a list of ``skill_from_dict`` objects)."""
    try:
        data = loads(Path(path).read_bytes(), what=f"the skill declarations {path}", max_bytes=16 * 2**20)
    except OSError as e:
        raise ValueError(f"cannot read skill declarations from {path}: {e.strerror or e}") from None
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a JSON list of skills")
    return [skill_from_dict(d) for d in data]
