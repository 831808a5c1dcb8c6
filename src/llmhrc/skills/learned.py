"""Learned skills: DMPs taught by a person, called with ``dmp_publish(NAME)``.

The DMP library (SQLite) stores them; the planner sees each one's name, description
and declared effects, so plans that use a learned skill can be validated and checked
for feasibility like any other.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from llmhrc.core.goals import Goal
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


def skill_table(learned: Iterable[LearnedSkill]) -> Mapping[str, LearnedSkill]:
    return {s.name: s for s in learned}
