"""Sub-task templates: named sub-tasks ("skill calls") and the motion calls each expands into.

``put(apple, plate)``, ``open(microwave)``, ``warm_up(apple)`` … are what a person
would call the steps of a task; each expands, against a scene, into sub-tasks of
basic motion calls — the paper's section IV sequences — or, where the DMP library
has a skill taught for that step, into ``dmp_publish`` calls (the paper's Replace
edit). The paper's own plan for each of its tasks is a list of such skill calls.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from llmhrc.core import MotionCall, Plan, Scene, SubTask
from llmhrc.core.catalog import APPLIANCES, CLEAN_CLASSES, DOOR_OPEN, KNOB_ON, Kind, kind_of_label
from llmhrc.core.goals import Goal, Predicate
from llmhrc.skills.learned import LearnedSkill
from llmhrc.skills.naming import skill_key

OPEN_ANGLE_DEG = 88.0  # how far base_cycle_move swings a door open (past DOOR_OPEN, short of the stop)
KNOB_TURN_DEG = 90.0  # past KNOB_ON
GENTLE = {"apple"}  # picked with close_low, as in the paper's instructive example
assert math.radians(OPEN_ANGLE_DEG) > DOOR_OPEN and math.radians(KNOB_TURN_DEG) > KNOB_ON


def _c(name: str, *args: str | float) -> MotionCall:
    return MotionCall(name, tuple(args))


def _spoken(name: str) -> str:
    return name.replace("_", " ")


def door_radius(appliance: str) -> float:
    """The paper's ``radius_door2axis``: hinge to handle, along the door."""
    return APPLIANCES[appliance].handle_offset


def place_target(dest: str) -> str:
    """Where to release over ``dest``: into appliances, bowls and boxes, onto plates and cups."""
    inside = kind_of_label(dest) == Kind.APPLIANCE or dest.rstrip("0123456789") in ("bowl", "storage_box")
    return f"{dest}_inside" if inside else f"{dest}_above"


def pick_sequence(obj: str, grip: str | None = None) -> list[MotionCall]:
    """The first half of the paper's instructive example: init, object, close, init."""
    grip = grip or ("close_low" if obj.rstrip("0123456789") in GENTLE else "close")
    return [
        _c("move_to_position", "init"),
        _c("move_to_position", obj),
        _c("gripper_control", grip),
        _c("move_to_position", "init"),
    ]


def put_sequence(obj: str, dest_target: str, grip: str | None = None, held: bool = False) -> list[MotionCall]:
    """The paper's instructive example: init, object, close, init, destination, open, init
    (from the destination on when the object is already in the hand)."""
    place = [_c("move_to_position", dest_target), _c("gripper_control", "open"), _c("move_to_position", "init")]
    return place if held else [*pick_sequence(obj, grip), *place]


def switch_off_sequence(appliance: str) -> list[MotionCall]:
    return [
        _c("move_to_position", f"{appliance}_knob"),
        _c("gripper_control", "close"),
        _c("rotate_waist", -KNOB_TURN_DEG),
        _c("gripper_control", "open"),
        _c("move_to_position", "init"),
    ]


def open_sequence(appliance: str) -> list[MotionCall]:
    return [
        _c("move_to_position", f"{appliance}_handle"),
        _c("gripper_control", "close"),
        _c("base_cycle_move", door_radius(appliance), OPEN_ANGLE_DEG),
        _c("gripper_control", "open"),
        _c("move_to_position", "init"),
    ]


def close_sequence(appliance: str) -> list[MotionCall]:
    return [_c("close_move", appliance), _c("move_to_position", "init")]


def power_on_sequence(appliance: str) -> list[MotionCall]:
    return [
        _c("move_to_position", f"{appliance}_knob"),
        _c("gripper_control", "close"),
        _c("rotate_waist", KNOB_TURN_DEG),
        _c("gripper_control", "open"),
        _c("move_to_position", "init"),
    ]


def _learned_for(action: str, obj: str, learned: Iterable[LearnedSkill]) -> list[str]:
    """Names of the taught skills for ``action obj``, in segment order (approach, then ``_ex``)."""
    hits = [s.name for s in learned if skill_key(s.name)[:2] == (action, obj)]
    return sorted(hits, key=lambda n: skill_key(n)[2])


@dataclass(frozen=True)
class SkillCall:
    """One sub-task by name, e.g. ``SkillCall("put", ("apple", "plate"))``."""

    name: str
    args: tuple[str, ...] = ()

    def __str__(self) -> str:
        return f"{self.name}({', '.join(self.args)})"


@dataclass(frozen=True)
class Template:
    """A sub-task template: its arguments' kinds, what it leaves true, and its expansion."""

    name: str
    params: tuple[str, ...]  # argument kinds: "graspable", "destination", "appliance", "skill"
    description: str
    goal: Callable[..., Goal]
    expand: Callable[..., list[SubTask]]


def _put(
    obj: str, dest: str, learned: Iterable[LearnedSkill] = (), held: str | None = None, **_: object
) -> list[SubTask]:
    target = place_target(dest)
    if kind_of_label(dest) == Kind.APPLIANCE:
        text = f"put the {_spoken(obj)} into the {_spoken(dest)}"
    elif target.endswith("_inside"):
        text = f"put the {_spoken(obj)} in the {_spoken(dest)}"
    elif kind_of_label(dest) == Kind.GRASPABLE:
        text = f"stack {obj} on {dest}"
    else:
        text = f"put the {_spoken(obj)} on the {_spoken(dest)}"
    return [SubTask(text, tuple(put_sequence(obj, target, held=held == obj)))]


def _source_words(source: tuple[str, ...] | None) -> str:
    if source and source[0] in ("inside", "on"):
        prep = "out of" if source[0] == "inside" else "off"
        return f" {prep} the {_spoken(source[1])}"
    return ""


def _pick(
    obj: str, learned: Iterable[LearnedSkill] = (), source: tuple[str, ...] | None = None, **_: object
) -> list[SubTask]:
    return [SubTask(f"pick up the {_spoken(obj)}{_source_words(source)} and hold it", tuple(pick_sequence(obj)))]


def _hand_over(
    obj: str,
    learned: Iterable[LearnedSkill] = (),
    held: str | None = None,
    source: tuple[str, ...] | None = None,
    **_: object,
) -> list[SubTask]:
    calls = [] if held == obj else pick_sequence(obj)
    text = f"hand the {_spoken(obj)}{_source_words(source) if held != obj else ''} to the person"
    return [SubTask(text, (*calls, _c("move_to_position", "person")))]


def _put_down(
    obj: str,
    learned: Iterable[LearnedSkill] = (),
    held: str | None = None,
    source: tuple[str, ...] | None = None,
    **_: object,
) -> list[SubTask]:
    if source and source[0] == "inside" and held != obj:
        text = f"take the {_spoken(obj)} out of the {_spoken(source[1])}"
    else:
        text = f"put the {_spoken(obj)} down on the table"
    return [SubTask(text, tuple(put_sequence(obj, "table", held=held == obj)))]


def _put_beside(
    obj: str, other: str, learned: Iterable[LearnedSkill] = (), held: str | None = None, **_: object
) -> list[SubTask]:
    text = f"put the {_spoken(obj)} on the table beside the {_spoken(other)}"
    return [SubTask(text, tuple(put_sequence(obj, f"{other}_beside", held=held == obj)))]


def _switch_off(appliance: str, learned: Iterable[LearnedSkill] = (), **_: object) -> list[SubTask]:
    return [SubTask(f"switch off the {_spoken(appliance)}", tuple(switch_off_sequence(appliance)))]


def _put_goal(obj: str, dest: str) -> Goal:
    return (Predicate("inside" if place_target(dest).endswith("_inside") else "on", (obj, dest)),)


def _door(action: str, appliance: str, learned: Iterable[LearnedSkill] = (), **_: object) -> list[SubTask]:
    names = _learned_for(action, appliance, learned)
    if names:
        calls = [_c("dmp_publish", n) for n in names] + [_c("gripper_control", "open"), _c("move_to_position", "init")]
    else:
        calls = open_sequence(appliance) if action == "open" else close_sequence(appliance)
    return [SubTask(f"{action} the {_spoken(appliance)}", tuple(calls))]


def _power_on(appliance: str, learned: Iterable[LearnedSkill] = (), **_: object) -> list[SubTask]:
    return [SubTask(f"power on the {_spoken(appliance)}", tuple(power_on_sequence(appliance)))]


def _heat(appliance: str) -> Callable[..., list[SubTask]]:
    def expand(obj: str, learned: Iterable[LearnedSkill] = (), **_: object) -> list[SubTask]:
        learned = list(learned)
        return [
            *_door("open", appliance, learned),
            *_put(obj, appliance, learned),
            *_door("close", appliance, learned),
            *_power_on(appliance, learned),
        ]

    return expand


def _taught(name: str, learned: Iterable[LearnedSkill] = (), **_: object) -> list[SubTask]:
    skill = _learned_skill(name, learned)
    # like a taught door skill: let go and step back, unless the skill ends holding its target
    rest = () if skill.grasps else (_c("gripper_control", "open"), _c("move_to_position", "init"))
    return [SubTask(skill.description, (_c("dmp_publish", skill.name), *rest))]


def by_name_only(learned: Iterable[LearnedSkill]) -> list[LearnedSkill]:
    """Taught skills no template reaches by itself (``open(oven)`` already uses ``open_oven_handle``)."""
    out = []
    for s in learned:
        action, obj, _ = skill_key(s.name)
        if not (action in ("open", "close") and kind_of_label(obj) == Kind.APPLIANCE):
            out.append(s)
    return out


def _learned_skill(name: str, learned: Iterable[LearnedSkill]) -> LearnedSkill:
    by_name = {s.name: s for s in learned}
    if name not in by_name:
        known = ", ".join(by_name) or "none"
        raise KeyError(f"no taught skill named {name!r} in the library (taught: {known})")
    return by_name[name]


def _heat_goal(appliance: str) -> Callable[..., Goal]:
    return lambda obj: (
        Predicate("inside", (obj, appliance)),
        Predicate("door_closed", (appliance,)),
        Predicate("powered", (appliance,)),
    )


HOLDING = ("pick", "hand_over")  # templates that end with the object in the hand

TEMPLATES: dict[str, Template] = {
    t.name: t
    for t in (
        Template("put", ("graspable", "destination"), "put an object on or into another", _put_goal, _put),
        Template("open", ("appliance",), "open an appliance's door",
                 lambda a: (Predicate("door_open", (a,)),), lambda a, learned=(), **_: _door("open", a, learned)),
        Template("close", ("appliance",), "close an appliance's door",
                 lambda a: (Predicate("door_closed", (a,)),), lambda a, learned=(), **_: _door("close", a, learned)),
        Template("power_on", ("appliance",), "turn an appliance's knob on",
                 lambda a: (Predicate("powered", (a,)),), _power_on),
        Template("switch_off", ("appliance",), "turn an appliance's knob off",
                 lambda a: (Predicate("off", (a,)),), _switch_off),
        Template("pick", ("graspable",), "pick an object up and hold it",
                 lambda o: (Predicate("holding", (o,)),), _pick),
        Template("hand_over", ("graspable",), "hand an object to the person in front of the robot",
                 lambda o: (Predicate("given", (o,)),), _hand_over),
        Template("put_down", ("graspable",), "put an object down on a free spot of the table (or take it out)",
                 lambda o: (Predicate("on_table", (o,)),), _put_down),
        Template("put_beside", ("graspable", "graspable_or_container"), "put an object on the table beside another",
                 lambda o, b: (Predicate("beside", (o, b)),), _put_beside),
        Template("warm_up", ("graspable",), "heat an object in the microwave", _heat_goal("microwave"),
                 _heat("microwave")),
        Template("roast", ("graspable",), "roast an object in the oven", _heat_goal("oven"), _heat("oven")),
        # a macro: one put per cup and bottle on the table, so it needs the scene (see ``expand``)
        Template("clean_table", (), "put every cup and bottle into the storage box", lambda: (), lambda learned=(): []),
        # a taught skill by its library name; its goal is the skill's declared effects (see ``expand``)
        Template("skill", ("skill",), "run a taught skill by its name", lambda name: (), _taught),
    )
}  # fmt: skip


def expand(calls: Iterable[SkillCall], learned: Iterable[LearnedSkill] = (), scene: Scene | None = None) -> Plan:
    """The plan of skill calls: each template's sub-tasks in order, the goals joined.

    ``clean_table`` becomes one ``put(x, storage_box)`` per cup and bottle in ``scene``.
    """
    learned = list(learned)
    subtasks: list[SubTask] = []
    goal: list[Predicate] = []
    flat: list[SkillCall] = []
    held: str | None = None
    for sc in calls:
        if sc.name == "clean_table":
            if scene is None:
                raise ValueError("clean_table needs the scene to know what is on the table")
            flat += [SkillCall("put", (n, "storage_box")) for n in clean_targets(scene)]
        else:
            flat.append(sc)
    for sc in flat:
        t = TEMPLATES.get(sc.name)
        if t is None:
            raise KeyError(f"unknown sub-task template {sc.name!r}; templates: {', '.join(TEMPLATES)}")
        if len(sc.args) != len(t.params):
            raise ValueError(f"{sc}: {t.name} takes {len(t.params)} argument(s) ({', '.join(t.params)})")
        if len(set(sc.args)) != len(sc.args):
            raise ValueError(f"{sc}: the object and its destination must differ")
        subtasks += t.expand(*sc.args, learned=learned, held=held)
        held = sc.args[0] if sc.name in HOLDING else None
        effects = _learned_skill(sc.args[0], learned).effects if sc.name == "skill" else t.goal(*sc.args)
        goal += [p for p in effects if p not in goal]
    return Plan(tuple(subtasks), tuple(goal))


def clean_targets(scene: Scene) -> list[str]:
    """What "clean the table" puts away: the cups and bottles, by label."""
    return sorted(o.name for o in scene.objects if o.cls in CLEAN_CLASSES)


def paper_skill_calls(task_id: str, scene: Scene) -> list[SkillCall]:
    """The paper's plan for one of its tasks, as skill calls (section IV)."""
    cups = sorted(o.name for o in scene.of_class("cup"))
    plans: dict[str, Callable[[], list[SkillCall]]] = {
        "put_stack": lambda: [SkillCall("put", ("apple", "plate")), SkillCall("put", (cups[0], cups[1]))],
        "open_microwave": lambda: [SkillCall("open", ("microwave",))],
        "close_microwave": lambda: [SkillCall("close", ("microwave",))],
        "power_on_microwave": lambda: [SkillCall("power_on", ("microwave",))],
        "warm_up_apple": lambda: [SkillCall("warm_up", ("apple",))],
        "clean_table": lambda: [SkillCall("clean_table")],
        "open_oven": lambda: [SkillCall("open", ("oven",))],
        "open_cabinet": lambda: [SkillCall("open", ("cabinet",))],
        "roast_apple": lambda: [SkillCall("roast", ("apple",))],
    }
    if task_id not in plans:
        raise KeyError(f"no paper plan for task {task_id!r}")
    return plans[task_id]()


def paper_plan(task_id: str, scene: Scene, learned: Iterable[LearnedSkill] = ()) -> Plan:
    """The paper's motion sequence for a task in ``scene`` (with taught skills where it has them)."""
    return expand(paper_skill_calls(task_id, scene), learned, scene)


def arguments_for(kind: str, names: Iterable[str], skills: Iterable[str] = ()) -> list[str]:
    """The scene names (or, for a ``skill`` argument, the taught skills' names) an argument of ``kind`` may take."""
    if kind == "skill":
        return list(skills)
    kinds = {
        "graspable": (Kind.GRASPABLE,),
        "graspable_or_container": (Kind.GRASPABLE, Kind.CONTAINER),
        "destination": (Kind.GRASPABLE, Kind.CONTAINER, Kind.APPLIANCE),
        "appliance": (Kind.APPLIANCE,),
    }[kind]
    return [n for n in names if kind_of_label(n) in kinds]
