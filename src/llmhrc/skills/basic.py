"""The basic library: one place for each motion function's name, arguments and description.

The planner's prompt, its output schema, the validator and the docs are generated
from ``BASIC_LIBRARY``; ``bind`` checks a ``MotionCall`` against it.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass

from llmhrc.core import InvalidArgumentError, MotionCall, UnknownObjectError
from llmhrc.core.catalog import Kind, kind_of_label
from llmhrc.core.plan import GRIPPER_COMMANDS, GRIPPER_MAX_WIDTH
from llmhrc.core.scene import PLACES, SUFFIXES


@dataclass(frozen=True)
class Param:
    """One argument.

    ``kind``: ``target`` (an object name, optionally with ``_above``/``_inside``, or
    ``init``), ``object`` (an object name), ``appliance`` (the name of an appliance),
    ``gripper`` (a command or a width in metres),
    ``number`` or ``skill`` (a learned skill's name).
    """

    name: str
    kind: str
    doc: str
    default: float | str | None = None
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class SkillSpec:
    name: str
    params: tuple[Param, ...]
    description: str

    def signature(self) -> str:
        return f"{self.name}({', '.join(p.name for p in self.params)})"


BASIC_LIBRARY: dict[str, SkillSpec] = {
    s.name: s
    for s in (
        SkillSpec(
            "move_to_position",
            (
                Param(
                    "target",
                    "target",
                    "an object name, NAME_above (10 mm over it), NAME_inside, NAME_beside (on the table next "
                    "to it), table (a free spot on it), person (held out to the person in front) or init",
                ),
            ),
            "controls the robot end effector to reach the desired pose by updating joint angles through "
            "the calculation of inverse kinematics. 'init' is the initial (home) position.",
        ),
        SkillSpec(
            "base_cycle_move",
            (
                Param("radius", "number", "distance from the door's axis to its handle, metres", lower=0.05, upper=1.0),
                Param(
                    "angle", "number", "degrees to swing; positive: hinge on the left", 90.0, lower=-120.0, upper=120.0
                ),
            ),
            "controls the base of the robot to make a circle movement according to the given angle and radius. "
            "Additionally, the function includes the motion to fully open the door.",
        ),
        SkillSpec(
            "close_move",
            (Param("object", "appliance", "the appliance whose door to close"),),
            "is used to close doors with vertical door axes. The scope of motion is decided by the size of the object.",
        ),
        SkillSpec(
            "gripper_control",
            (Param("command", "gripper", "open, close, close_low (gentle), or a width in metres"),),
            "controls the opening and closing of the gripper and can be used to control the degree of "
            "opening and closing depending on the size of the object.",
        ),
        SkillSpec(
            "rotate_waist",
            (
                Param(
                    "degree",
                    "number",
                    "degrees to turn the grasped knob, positive clockwise",
                    lower=-270.0,
                    upper=270.0,
                ),
            ),
            "rotates the wrist about the gripper's axis to turn a grasped knob, e.g. to power a device on.",
        ),
        SkillSpec(
            "look_at",
            (Param("target", "object", "the object to look at"),),
            "points the head camera at an object so perception can see it.",
        ),
    )
}


# which kinds of object each target suffix applies to
SUFFIX_KINDS = {
    "_above": (Kind.GRASPABLE, Kind.CONTAINER),  # put something on it
    "_inside": (Kind.CONTAINER, Kind.APPLIANCE),  # put something in it
    "_beside": (Kind.GRASPABLE, Kind.CONTAINER),  # set something down on the table next to it
}


def appliances_among(names: Iterable[str]) -> list[str]:
    """The names that are appliances (what ``appliance`` arguments may take)."""
    return [n for n in names if kind_of_label(n) == Kind.APPLIANCE]


def valid_targets(names: Iterable[str]) -> list[str]:
    """Every ``target`` a scene allows: ``init``, each name, and the suffixes that make sense for it."""
    names = list(names)
    out = [*PLACES, *names]
    for suffix, kinds in SUFFIX_KINDS.items():
        out += [n + suffix for n in names if kind_of_label(n) in kinds]
    return out


def bind(
    call: MotionCall,
    known_objects: Collection[str] | None = None,
    *,
    library: Mapping[str, SkillSpec] = BASIC_LIBRARY,
    skills: Collection[str] = (),
) -> dict[str, float | str]:
    """Check ``call`` against ``library`` and return its arguments by name.

    ``known_objects`` (when given) are the scene's names; ``skills`` the learned skills'
    names that ``dmp_publish`` may play.

    Raises:
        InvalidArgumentError: unknown function, wrong number or kind of argument.
        UnknownObjectError: an object the scene does not hold.
    """
    spec = library.get(call.name)
    if spec is None:
        raise InvalidArgumentError(f"unknown motion function {call.name!r}; the library has {', '.join(library)}")
    required = [p for p in spec.params if p.default is None]
    if not len(required) <= len(call.args) <= len(spec.params):
        raise InvalidArgumentError(f"{call}: {spec.signature()} takes {len(required)} to {len(spec.params)} arguments")
    out: dict[str, float | str] = {}
    for i, p in enumerate(spec.params):
        v = call.args[i] if i < len(call.args) else p.default
        assert v is not None
        if p.kind == "number":
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise InvalidArgumentError(f"{call}: {p.name} must be a number ({p.doc})") from None
            if (p.lower is not None and v < p.lower) or (p.upper is not None and v > p.upper):
                raise InvalidArgumentError(f"{call}: {p.name} = {v:g} is outside {p.lower:g} … {p.upper:g}")
        elif p.kind == "gripper":
            if isinstance(v, str) and v not in GRIPPER_COMMANDS:
                try:
                    v = float(v)
                except ValueError:
                    raise InvalidArgumentError(
                        f"{call}: use one of {', '.join(GRIPPER_COMMANDS)} or a width in metres"
                    ) from None
            if not isinstance(v, str) and not 0.0 <= float(v) <= GRIPPER_MAX_WIDTH:
                raise InvalidArgumentError(f"{call}: gripper width must be 0 to {GRIPPER_MAX_WIDTH:g} m")
        elif p.kind == "appliance":
            if known_objects is not None and v not in appliances_among(known_objects):
                choices = ", ".join(appliances_among(known_objects)) or "none in this scene"
                raise InvalidArgumentError(f"{call}: {p.name} must be an appliance ({choices})")
        elif p.kind == "skill":
            if not isinstance(v, str) or v not in skills:
                known = ", ".join(sorted(skills)) or "none yet"
                raise InvalidArgumentError(f"{call}: no learned skill {v!r}; learned skills: {known}")
        else:
            if not isinstance(v, str):
                raise InvalidArgumentError(f"{call}: {p.name} must be an object name ({p.doc})")
            if known_objects is not None:
                base = v
                for s in SUFFIXES:
                    if p.kind == "target" and v.endswith(s):
                        base = v[: -len(s)]
                if not (p.kind == "target" and v in PLACES) and base not in known_objects:
                    raise UnknownObjectError(base, known_objects)
                if p.kind == "target" and base != v and kind_of_label(base) not in SUFFIX_KINDS[v[len(base) :]]:
                    suffix = v[len(base) :]
                    what = {"_inside": "inside", "_above": "top to put things on"}.get(suffix, "side on the table")
                    raise InvalidArgumentError(f"{call}: {base} has no {what}; move_to_position({base}) reaches it")
        out[p.name] = v
    return out
