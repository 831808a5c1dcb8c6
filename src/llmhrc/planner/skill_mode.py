"""Planning by sub-task templates: the model picks skill calls, code expands them into motion calls.

A small model writes ``{"skills": [{"template": "warm_up", "object": "apple"}]}`` —
a few tokens, arguments restricted by the schema to what the scene holds — and
``skills.templates.expand`` turns that into the paper's sub-tasks of motion calls
(with taught skills where the library has them). The result is validated and checked
like any plan.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from llmhrc.core import Scene
from llmhrc.planner.code import PlanParseError
from llmhrc.skills.learned import LearnedSkill
from llmhrc.skills.templates import TEMPLATES, SkillCall, arguments_for, by_name_only

ARG_NAMES = {
    "graspable": "object",
    "destination": "destination",
    "appliance": "appliance",
    "skill": "name",
    "graspable_or_container": "other",
}


def skill_schema(names: Iterable[str], max_skills: int = 6, skills: Iterable[str] = ()) -> dict[str, Any]:
    """JSON schema of ``{"skills": [{"template": …, <argument>: …}]}`` for a scene (and the taught skills)."""
    names, skills = list(names), list(skills)
    options = []
    for t in TEMPLATES.values():
        props: dict[str, Any] = {"template": {"const": t.name}}
        for kind in t.params:
            props[ARG_NAMES[kind]] = {"enum": arguments_for(kind, names, skills)}
        possible = all(props[ARG_NAMES[k]]["enum"] for k in t.params)
        if t.name == "clean_table":
            possible = "storage_box" in names  # it puts everything there
        if possible:
            options.append(
                {"type": "object", "properties": props, "required": list(props), "additionalProperties": False}
            )
    item = {"anyOf": options}
    return {
        "type": "object",
        "properties": {"skills": {"type": "array", "items": item, "minItems": 1, "maxItems": max_skills}},
        "required": ["skills"],
        "additionalProperties": False,
    }


def skills_from_json(data: Any) -> list[SkillCall]:
    """Skill calls of a schema-shaped answer; a ``PlanParseError`` says what is off."""
    if not isinstance(data, dict) or not isinstance(data.get("skills"), list) or not data["skills"]:
        raise PlanParseError('the answer must be an object {"skills": [...]} with at least one skill')
    out = []
    for i, item in enumerate(data["skills"], start=1):
        name = item.get("template") if isinstance(item, dict) else None
        t = TEMPLATES.get(name) if isinstance(name, str) else None
        if t is None:
            raise PlanParseError(f"skill {i}: unknown template {name!r}; templates: {', '.join(TEMPLATES)}")
        args = []
        for kind in t.params:
            v = item.get(ARG_NAMES[kind])
            if not isinstance(v, str):
                raise PlanParseError(f"skill {i} ({t.name}): {ARG_NAMES[kind]!r} must be an object name")
            args.append(v)
        out.append(SkillCall(t.name, tuple(args)))
    return out


def skills_to_json(calls: list[SkillCall]) -> dict[str, Any]:
    """The schema-shaped answer for ``calls`` (for few-shot examples)."""
    out = []
    for c in calls:
        t = TEMPLATES[c.name]
        out.append({"template": c.name, **{ARG_NAMES[k]: v for k, v in zip(t.params, c.args)}})
    return {"skills": out}


def describe_templates(learned: Iterable[LearnedSkill] = ()) -> str:
    learned = by_name_only(learned)
    lines = []
    for t in TEMPLATES.values():
        if t.name == "skill" and not learned:
            continue
        args = ", ".join(ARG_NAMES[k] for k in t.params)
        lines.append(f"- {t.name}({args}): {t.description}")
    lines += [f"  - {s.name}: {s.description}" for s in learned]
    return "\n".join(lines)


def skill_prompt(scene: Scene, learned: Iterable[LearnedSkill] = ()) -> str:
    """The system prompt of skill mode: the templates (and taught skills), the scene, the answer format."""
    from llmhrc.planner.prompt import MISSION, describe_scene

    return "\n\n".join(
        [
            MISSION.replace("motion functions from the basic library", "sub-task templates below"),
            "Sub-task templates:\n" + describe_templates(learned),
            describe_scene(scene),
            'Answer with JSON only, e.g. for "put the apple on the plate": '
            '{"skills":[{"template":"put","object":"apple","destination":"plate"}]}. '
            "Several sub-tasks in order for a longer task.",
        ]
    )
