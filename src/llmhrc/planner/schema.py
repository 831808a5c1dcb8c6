"""The plan's JSON schema, generated from the skill registry and the scene, and its reader.

Sent as structured output, it restricts every function name to the library and every
argument to what exists (object names with their suffixes, gripper commands, number
ranges), so a schema-following model cannot name an unknown function or object.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from llmhrc.core import MotionCall, Plan, SubTask
from llmhrc.core.plan import GRIPPER_COMMANDS, GRIPPER_MAX_WIDTH
from llmhrc.planner.code import PlanParseError
from llmhrc.skills import BASIC_LIBRARY, DMP_PUBLISH, Param, SkillSpec
from llmhrc.skills.basic import appliances_among, valid_targets


def _param_schema(p: Param, names: list[str], skills: list[str]) -> dict[str, Any]:
    if p.kind == "skill":
        return {"enum": list(skills)}
    if p.kind == "target":
        return {"enum": valid_targets(names)}
    if p.kind == "appliance":
        return {"enum": appliances_among(names)}
    if p.kind == "object":
        return {"enum": list(names)}
    if p.kind == "gripper":
        return {
            "anyOf": [
                {"enum": list(GRIPPER_COMMANDS)},
                {"type": "number", "minimum": 0.0, "maximum": GRIPPER_MAX_WIDTH},
            ]
        }
    num: dict[str, Any] = {"type": "number"}
    if p.lower is not None:
        num["minimum"] = p.lower
    if p.upper is not None:
        num["maximum"] = p.upper
    return num


def call_schema(spec: SkillSpec, names: list[str], skills: Iterable[str] = ()) -> dict[str, Any]:
    props: dict[str, Any] = {"function": {"const": spec.name}}
    props.update({p.name: _param_schema(p, names, list(skills)) for p in spec.params})
    required = ["function", *(p.name for p in spec.params if p.default is None)]
    return {"type": "object", "properties": props, "required": required, "additionalProperties": False}


def plan_schema(
    names: Iterable[str],
    library: Mapping[str, SkillSpec] = BASIC_LIBRARY,
    skills: Iterable[str] = (),
    max_subtasks: int = 8,
    max_calls: int = 12,
) -> dict[str, Any]:
    """JSON schema of ``{"subtasks": [{"description": …, "calls": [{"function": …, …}]}]}``.

    ``skills`` are the learned skills' names, the only values ``dmp_publish`` may take.
    """
    names, skills = list(names), list(skills)
    call = {"anyOf": [call_schema(s, names, skills) for s in library.values()]}
    subtask = {
        "type": "object",
        "properties": {
            "description": {"type": "string", "minLength": 1, "maxLength": 120},
            "calls": {"type": "array", "items": call, "minItems": 1, "maxItems": max_calls},
        },
        "required": ["description", "calls"],
        "additionalProperties": False,
    }
    return {
        "type": "object",
        "properties": {"subtasks": {"type": "array", "items": subtask, "minItems": 1, "maxItems": max_subtasks}},
        "required": ["subtasks"],
        "additionalProperties": False,
    }


def plan_from_json(data: Any, library: Mapping[str, SkillSpec] = BASIC_LIBRARY) -> Plan:
    """The typed plan of a schema-shaped answer; a ``PlanParseError`` says what is off."""
    if not isinstance(data, dict) or not isinstance(data.get("subtasks"), list):
        raise PlanParseError('the answer must be an object {"subtasks": [...]}')
    subtasks = []
    for i, st in enumerate(data["subtasks"], start=1):
        if not isinstance(st, dict) or not isinstance(st.get("calls"), list):
            raise PlanParseError(f"sub-task {i} must be an object with a 'calls' list")
        calls = []
        for j, c in enumerate(st["calls"], start=1):
            fn = c.get("function") if isinstance(c, dict) else None
            spec = library.get(fn) if isinstance(fn, str) else None
            if spec is None:
                raise PlanParseError(f"sub-task {i}, call {j}: unknown function {fn!r}")
            where = f"sub-task {i}, call {j} ({fn})"
            extra = sorted(set(c) - {"function", *(p.name for p in spec.params)})
            if extra:
                raise PlanParseError(f"{where}: unknown argument(s) {', '.join(map(repr, extra))}; {spec.signature()}")
            args: list[str | float] = []
            for p in spec.params:
                v = c.get(p.name, p.default)
                if v is None:
                    raise PlanParseError(f"{where}: missing argument {p.name!r}; {spec.signature()}")
                if isinstance(v, bool) or not isinstance(v, str | int | float):
                    raise PlanParseError(f"{where}: {p.name} must be a name or a number, not {type(v).__name__}")
                args.append(v)
            while args and len(args) > len([p for p in spec.params if p.default is None]):
                if args[-1] != spec.params[len(args) - 1].default or spec.params[len(args) - 1].name in c:
                    break
                args.pop()  # drop trailing defaults the model did not write
            calls.append(MotionCall(spec.name, tuple(args)))
        subtasks.append(SubTask(str(st.get("description", "")), tuple(calls)))
    return Plan(tuple(subtasks))


def plan_to_json(plan: Plan, library: Mapping[str, SkillSpec] | None = None) -> dict[str, Any]:
    """The schema-shaped form of ``plan`` (what a model should answer), e.g. for the prompt's example.

    Calls of functions ``library`` lacks keep their arguments as a list under ``args``.
    """
    library = library if library is not None else {**BASIC_LIBRARY, DMP_PUBLISH.name: DMP_PUBLISH}
    out = []
    for st in plan.subtasks:
        calls = []
        for c in st.calls:
            spec = library.get(c.name)
            if spec is None:
                calls.append({"function": c.name, "args": list(c.args)})
                continue
            calls.append({"function": c.name, **{p.name: v for p, v in zip(spec.params, c.args)}})
        out.append({"description": st.description, "calls": calls})
    return {"subtasks": out}
