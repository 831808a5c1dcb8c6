"""The planner's prompt: the paper's instructions, generated from the skill library and the scene."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from llmhrc.core import MotionCall, Scene
from llmhrc.skills import BASIC_LIBRARY, SkillSpec

MISSION = (
    "Your mission is to control the robot to complete the task assigned by the user, "
    "utilizing the motion functions from the basic library."
)
HIERARCHY_RULE = (
    "As you receive a task, first consider if the task can be divided into sub-tasks, if so divide them "
    "into sub-tasks with motion functions, if not, directly output the motion functions."
)
AMBIGUITY_QUESTION = "There are multiple objects share the same name, which one do you prefer?"
AMBIGUITY_RULE = (
    f"If multiple objects share the same name as the target, you could cue the user by asking, '{AMBIGUITY_QUESTION}'"
)
# the paper's instructive example: "put the apple on the plate"
EXAMPLE_COMMAND = "put the apple on the plate"
EXAMPLE_CALLS = (
    MotionCall("move_to_position", ("init",)),
    MotionCall("move_to_position", ("apple",)),
    MotionCall("gripper_control", ("close_low",)),
    MotionCall("move_to_position", ("init",)),
    MotionCall("move_to_position", ("plate",)),
    MotionCall("gripper_control", ("open",)),
    MotionCall("move_to_position", ("init",)),
)
_ROMAN = ("i", "ii", "iii", "iv", "v", "vi", "vii", "viii", "ix", "x")


def describe_library(library: Mapping[str, SkillSpec] = BASIC_LIBRARY) -> str:
    """The paper's "(i) 'move_to_position()' controls …" list, from the registry."""
    return "\n".join(
        f"({_ROMAN[i] if i < len(_ROMAN) else i + 1}) '{s.name}()' {s.description}"
        + (f" Arguments: {'; '.join(f'{p.name}: {p.doc}' for p in s.params)}." if s.params else "")
        for i, s in enumerate(library.values())
    )


def describe_scene(scene: Scene) -> str:
    """The objects perception sees, by name, with the count of each class (paper §III-B)."""
    counts = scene.counts()
    names = ", ".join(scene.names()) or "nothing"
    tally = ", ".join(f"{c} ×{n}" for c, n in counts.items())
    return f"Objects in the scene: {names}. Counts: {tally or 'none'}."


def system_prompt(
    scene: Scene, learned: Iterable[tuple[str, str]] = (), library: Mapping[str, SkillSpec] = BASIC_LIBRARY
) -> str:
    """The whole system prompt for one command; ``learned`` are (DMP skill name, description)."""
    example = ", ".join(f"'{c}'" for c in EXAMPLE_CALLS)
    parts = [
        MISSION,
        "The basic library:\n" + describe_library(library),
        HIERARCHY_RULE,
        f"For example, when I ask you to {EXAMPLE_COMMAND}, you can arrange motion functions like this {example}.",
        AMBIGUITY_RULE,
        describe_scene(scene),
    ]
    skills = list(learned)
    if skills:
        parts.append(
            "Learned skills from human demonstrations (call them with dmp_publish(NAME)):\n"
            + "\n".join(f"- {n}: {d}" for n, d in skills)
        )
    return "\n\n".join(parts)
