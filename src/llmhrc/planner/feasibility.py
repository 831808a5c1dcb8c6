"""Feasibility: does a plan reach its goal if every motion and every percept were perfect?

A symbolic world model of the kitchen (where the hand is, what it holds, where each
object lies, which doors are open or latched, which devices are powered) and, for each
motion function, its preconditions and effects. ``check`` runs a plan through it: the
paper's "feasibility". Preconditions are always checked; the goal when it is known.

The rules say what the basic library can and cannot do, e.g. ``base_cycle_move``
swings about a vertical axis, so it cannot open the oven's bottom-hinged door, and a
push-to-open cabinet does not open by pulling its handle — the paper's HRC tasks.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from llmhrc.core import MotionCall, Plan, Scene, SceneObject
from llmhrc.core.catalog import APPLIANCES, CONTAINERS, DOOR_OPEN, GRASPABLES, KNOB_ON, Kind, kind_of_label
from llmhrc.core.geometry import rot_z
from llmhrc.core.goals import Goal, Predicate, format_goal
from llmhrc.core.plan import GRIPPER_COMMANDS
from llmhrc.core.scene import PLACES, TargetName, class_of_label
from llmhrc.skills import LearnedSkill

EMPTY_CLOSED_WIDTH = 0.06  # with nothing between the fingers, a narrower width counts as closed
RADIUS_TOLERANCE = 0.3  # base_cycle_move's radius may be off the hinge-to-handle distance by this fraction
OPEN_SWING_DEG = math.degrees(DOOR_OPEN)
KNOB_ON_DEG = math.degrees(KNOB_ON)


@dataclass
class WorldState:
    """The symbolic kitchen.

    Attributes:
        hand: where the hand is, as a target name (``init``, ``apple``, ``plate_above``, …).
        gripper_open: the fingers are open.
        holding: the object or part (``microwave_handle``) between the fingers, if any.
        where: each movable object's place: ``("table",)``, ``("on", support)``,
            ``("inside", container)``, ``("beside", other)`` (on the table next to it) or ``("hand",)``.
        doors: appliance → open?
        latched: appliances whose push-to-open latch holds the door shut.
        powered: appliances switched on.
    """

    hand: str = "init"
    gripper_open: bool = True
    holding: str | None = None
    where: dict[str, tuple[str, ...]] = field(default_factory=dict)
    doors: dict[str, bool] = field(default_factory=dict)
    latched: set[str] = field(default_factory=set)
    powered: set[str] = field(default_factory=set)

    @staticmethod
    def from_scene(scene: Scene, open_doors: Iterable[str] = (), facts: Iterable[Predicate] = ()) -> WorldState:
        """The kitchen as ``scene`` shows it: each object where its position puts it (on the table, in an
        appliance's cavity, in or on a container, on another object), doors closed except ``open_doors``,
        nothing on; ``facts`` (``powered(oven)``, ``inside(apple, microwave)``) are known besides."""
        open_doors = set(open_doors)
        s = WorldState()
        for o in scene.objects:
            kind = kind_of_label(o.cls)
            if kind in (Kind.GRASPABLE, Kind.CONTAINER):
                s.where[o.name] = ("table",)
            elif kind == Kind.APPLIANCE:
                s.doors[o.name] = o.name in open_doors
                if APPLIANCES[o.cls].push_latch and o.name not in open_doors:
                    s.latched.add(o.name)
        for o in scene.objects:
            if kind_of_label(o.cls) == Kind.GRASPABLE:
                s.where[o.name] = place_in(scene, o)
        for p in facts:
            s.assume(p)
        return s

    def assume(self, p: Predicate) -> None:
        """Make ``p`` hold (a known fact about the start)."""
        a = p.args[0]
        if p.name in ("door_open", "door_closed"):
            self.doors[a] = p.name == "door_open"
            if p.name == "door_open":
                self.latched.discard(a)
        elif p.name == "powered":
            self.powered.add(a)
        elif p.name == "off":
            self.powered.discard(a)
        elif p.name in ("on", "inside", "beside"):
            self.where[a] = (p.name, p.args[1])
        elif p.name == "stacked":
            self.where[a] = ("on", p.args[1])
        elif p.name == "on_table":
            self.where[a] = ("table",)
        else:  # holding, given
            self.where[a] = ("hand",)
            self.holding, self.gripper_open, self.hand = a, False, "person" if p.name == "given" else a

    def copy(self) -> WorldState:
        return replace(
            self, where=dict(self.where), doors=dict(self.doors), latched=set(self.latched), powered=set(self.powered)
        )

    def holds(self, p: Predicate) -> bool:
        if p.name == "holding":
            return self.holding == p.args[0]
        if p.name == "given":
            return self.holding == p.args[0] and self.hand == "person"
        if p.name == "on_table":
            return self.where.get(p.args[0], ("",))[0] in ("table", "beside")
        if p.name == "beside":
            return self.where.get(p.args[0]) == ("beside", p.args[1])
        if p.name == "off":
            return p.args[0] not in self.powered
        if p.name == "on":
            return self.where.get(p.args[0]) == ("on", p.args[1])
        if p.name == "stacked":
            a, b = p.args
            return self.where.get(a) == ("on", b) or self.where.get(b) == ("on", a)
        if p.name == "inside":
            return self.where.get(p.args[0]) == ("inside", p.args[1])
        if p.name == "door_open":
            return self.doors.get(p.args[0], False)
        if p.name == "door_closed":
            return not self.doors.get(p.args[0], False)
        return p.args[0] in self.powered

    def describe(self) -> str:
        held = self.holding or "nothing"
        doors = ", ".join(f"{a} {'open' if o else 'closed'}" for a, o in sorted(self.doors.items())) or "no doors"
        return f"hand at {self.hand} holding {held}; {doors}; powered: {', '.join(sorted(self.powered)) or 'nothing'}"


def place_in(scene: Scene, obj: SceneObject) -> tuple[str, ...]:
    """Where ``obj``'s position puts it: in an appliance's cavity, in or on a container, on another
    object, else on the table."""
    p = obj.p
    bottom = p[2] - obj.size[2] / 2
    for o in scene.objects:
        if o.name == obj.name:
            continue
        kind = kind_of_label(o.cls)
        if kind == Kind.APPLIANCE:
            (x0, x1), (y0, y1), (z0, z1) = APPLIANCES[o.cls].cavity
            q = rot_z(-o.yaw) @ (p - o.p)
            if x0 <= q[0] <= x1 and y0 <= q[1] <= y1 and z0 - 0.03 <= q[2] <= z1:
                return ("inside", o.name)
        elif kind == Kind.CONTAINER:
            k = CONTAINERS[o.cls]
            q = rot_z(-o.yaw) @ (p - o.p)
            over = abs(q[0]) <= k.radius_x and abs(q[1]) <= k.radius_y
            if over and bottom - (o.position[2] - o.size[2] / 2) < k.height + 0.03:
                return ("on" if class_of_label(o.cls) == "plate" else "inside", o.name)
        elif kind == Kind.GRASPABLE and o.size[2] > 0:
            g = GRASPABLES[class_of_label(o.cls)]
            top = o.position[2] + o.size[2] / 2
            if float(np.hypot(*(p[:2] - o.p[:2]))) <= g.radius and abs(bottom - top) < 0.03:
                return ("on", o.name)
    return ("table",)


@dataclass(frozen=True)
class Verdict:
    """What ``check`` found.

    Attributes:
        feasible: every precondition held and (when known) the goal holds at the end.
        reason: why not, in words; empty when feasible.
        failed_at: (sub-task index, call index), 0-based, of the first call whose
            precondition failed; None if none did.
        unmet: goal predicates that do not hold at the end.
        goal_checked: a goal was known and checked.
        state: the symbolic state at the end (or where it stopped).
    """

    feasible: bool
    reason: str
    failed_at: tuple[int, int] | None
    unmet: Goal
    goal_checked: bool
    state: WorldState


def _appliance_of(part: str) -> str:
    return part.rsplit("_", 1)[0]


def check(
    plan: Plan,
    scene: Scene,
    goal: Goal | None = None,
    *,
    open_doors: Iterable[str] = (),
    learned: Iterable[LearnedSkill] = (),
    facts: Iterable[Predicate] = (),
    start: WorldState | None = None,
) -> Verdict:
    """Run ``plan`` through the symbolic kitchen; ``goal`` defaults to the plan's own.

    The kitchen starts as ``start``, or as :meth:`WorldState.from_scene` makes it from ``scene``,
    ``open_doors`` and ``facts``.
    """
    goal = plan.goal if goal is None else goal
    skills = {s.name: s for s in learned}
    state = start.copy() if start is not None else WorldState.from_scene(scene, open_doors, facts)
    cls_of = {o.name: o.cls for o in scene.objects}
    for i, st in enumerate(plan.subtasks):
        for j, call in enumerate(st.calls):
            try:
                apply_call(state, call, cls_of, skills)
            except InfeasibleStepError as e:
                where = f"sub-task {i + 1} ({st.description!r}), step {j + 1} `{call}`"
                unmet = tuple(p for p in goal if not state.holds(p))
                return Verdict(False, f"{where}: {e}", (i, j), unmet, bool(goal), state)
    unmet = tuple(p for p in goal if not state.holds(p))
    if unmet:
        why = f"the plan ends with {format_goal(unmet)} not reached ({state.describe()})"
        return Verdict(False, why, None, unmet, True, state)
    return Verdict(True, "", None, (), bool(goal), state)


class InfeasibleStepError(Exception):
    """A motion call whose precondition does not hold in the symbolic kitchen."""


def apply_call(s: WorldState, call: MotionCall, cls_of: Mapping[str, str], skills: Mapping[str, LearnedSkill]) -> None:
    """``call``'s effect on ``s``; raises :class:`InfeasibleStepError` (``s`` then half-changed) if it cannot run."""
    fn, args = call.name, call.args
    if fn == "move_to_position":
        _move(s, str(args[0]), cls_of)
    elif fn == "gripper_control":
        _gripper(s, args[0], cls_of)
    elif fn == "base_cycle_move":
        _swing(s, float(args[0]), float(args[1]) if len(args) > 1 else 90.0)
    elif fn == "close_move":
        _close(s, str(args[0]), cls_of)
    elif fn == "rotate_waist":
        _turn(s, float(args[0]))
    elif fn == "dmp_publish":
        _publish(s, str(args[0]), skills)
    elif fn == "look_at":
        pass  # moves only the head
    else:
        raise InfeasibleStepError(f"no model of {fn!r}")


def _contents_blocked(s: WorldState, obj: str) -> None:
    place = s.where.get(obj, ("table",))
    if place[0] == "inside" and place[1] in s.doors and not s.doors[place[1]]:
        raise InfeasibleStepError(f"{obj} is inside the closed {place[1]}: open it first")


def _move(s: WorldState, target: str, cls_of: Mapping[str, str]) -> None:
    if s.holding and kind_of_label(cls_of.get(s.holding, s.holding)) in (Kind.HANDLE, Kind.KNOB):
        raise InfeasibleStepError(f"the hand still grips {s.holding}: open the gripper before moving away")
    if target in PLACES:
        if target == "person" and not s.holding:
            raise InfeasibleStepError("the hand holds nothing to hand over: pick something up first")
        s.hand = target
        return
    t = TargetName.parse(target)
    if t.base not in cls_of:
        raise InfeasibleStepError(f"there is no {t.base!r} in the scene")
    kind = kind_of_label(cls_of[t.base])
    # which suffix fits which object is the validator's (skills.valid_targets); here: the state
    if t.suffix == "_inside" and kind == Kind.APPLIANCE and not s.doors.get(t.base, False):
        raise InfeasibleStepError(f"the {t.base}'s door is closed: open it before reaching inside")
    if not t.suffix and kind == Kind.GRASPABLE:
        if s.holding:
            raise InfeasibleStepError(f"the hand holds {s.holding}: to put it on {t.base}, move to {t.base}_above")
        _contents_blocked(s, t.base)
        on_top = [o for o, p in s.where.items() if p == ("on", t.base)]
        if on_top:
            raise InfeasibleStepError(f"{', '.join(on_top)} is on {t.base}: move it first")
    elif not t.suffix and kind in (Kind.HANDLE, Kind.KNOB, Kind.APPLIANCE) and s.holding:
        raise InfeasibleStepError(f"the hand holds {s.holding}: put it down before reaching for {t.base}")
    s.hand = target


def _width_of(obj: str, cls_of: Mapping[str, str]) -> float:
    g = GRASPABLES.get(class_of_label(cls_of.get(obj, obj)))
    return 2 * g.radius if g else 0.0


def _gripper(s: WorldState, command: object, cls_of: Mapping[str, str]) -> None:
    if isinstance(command, str) and command in GRIPPER_COMMANDS:
        closing = command != "open"
    else:  # a width: closes on what is between the fingers if narrower than it
        width = float(command)  # type: ignore[arg-type]
        held = s.holding or (s.hand if s.hand in cls_of else None)
        graspable = held is not None and kind_of_label(cls_of[held]) == Kind.GRASPABLE
        closing = width < _width_of(held, cls_of) if graspable else width < EMPTY_CLOSED_WIDTH
    if closing:
        _grasp(s, cls_of)
    else:
        _release(s, cls_of)


def _grasp(s: WorldState, cls_of: Mapping[str, str]) -> None:
    if s.holding or not s.gripper_open:
        s.gripper_open = False
        return
    s.gripper_open = False
    t = TargetName.parse(s.hand)
    if t.suffix or t.base not in cls_of:
        return  # closes on nothing
    kind = kind_of_label(cls_of[t.base])
    if kind == Kind.GRASPABLE:
        s.holding = t.base
        s.where[t.base] = ("hand",)
    elif kind in (Kind.HANDLE, Kind.KNOB):
        s.holding = t.base
    elif kind == Kind.APPLIANCE:
        s.holding = f"{t.base}_handle"  # an appliance's name alone reaches its handle


def _release(s: WorldState, cls_of: Mapping[str, str]) -> None:
    s.gripper_open = True
    held, s.holding = s.holding, None
    if held is None or kind_of_label(cls_of.get(held, held)) != Kind.GRASPABLE:
        return
    t = TargetName.parse(s.hand)
    kind = kind_of_label(cls_of[t.base]) if t.base in cls_of else None
    if s.hand == "table":
        s.where[held] = ("table",)
    elif t.suffix == "_beside":
        s.where[held] = ("beside", t.base)
    elif t.suffix == "_inside":
        s.where[held] = ("inside", t.base)
    elif t.suffix == "_above" or kind == Kind.CONTAINER:
        s.where[held] = ("on", t.base)
    else:
        s.holding, s.gripper_open = held, False
        raise InfeasibleStepError(f"opening the gripper at {s.hand} would drop {held}: move over its destination first")


def _held_part(s: WorldState, part_kind: str, what: str) -> str:
    if not s.holding or not s.holding.endswith(part_kind):
        raise InfeasibleStepError(f"{what} needs a grasped {part_kind[1:]}: move to one and close the gripper first")
    return _appliance_of(s.holding)


def _swing(s: WorldState, radius: float, angle: float) -> None:
    a = _held_part(s, "_handle", "base_cycle_move")
    g = APPLIANCES[a]
    if g.hinge != "left":
        raise InfeasibleStepError(
            f"base_cycle_move circles about a vertical axis, but the {a}'s door hinges at the {g.hinge}: "
            "the basic library cannot open it (teach it by demonstration)"
        )
    if a in s.latched:
        raise InfeasibleStepError(
            f"the {a}'s door is held by a push-to-open latch: pulling the handle does not open it "
            "(teach it by demonstration)"
        )
    if abs(radius - g.handle_offset) > RADIUS_TOLERANCE * g.handle_offset:
        raise InfeasibleStepError(
            f"radius {radius:g} m is not the {a}'s hinge-to-handle distance (~{g.handle_offset:g} m)"
        )
    if angle < 0:
        raise InfeasibleStepError(f"the {a}'s hinge is on the left: the angle must be positive to open it")
    if angle < OPEN_SWING_DEG:
        raise InfeasibleStepError(f"a {angle:g}° swing leaves the {a}'s door short of open (≥ {OPEN_SWING_DEG:.0f}°)")
    s.doors[a] = True


def _close(s: WorldState, appliance: str, cls_of: Mapping[str, str]) -> None:
    if kind_of_label(cls_of.get(appliance, appliance)) != Kind.APPLIANCE:
        raise InfeasibleStepError(f"{appliance} has no door")
    g = APPLIANCES[cls_of[appliance]]
    if g.hinge != "left":
        raise InfeasibleStepError(
            f"close_move pushes vertical doors shut; the {appliance}'s door hinges at the {g.hinge}"
        )
    if s.holding:
        raise InfeasibleStepError(f"the hand holds {s.holding}: free it before pushing the door shut")
    s.doors[appliance] = False
    if g.push_latch:
        s.latched.add(appliance)
    s.hand = appliance


def _turn(s: WorldState, degrees: float) -> None:
    a = _held_part(s, "_knob", "rotate_waist")
    if degrees < 0:
        if a not in s.powered:
            raise InfeasibleStepError(f"the {a}'s knob is already off: a {degrees:g}° turn pushes it against its stop")
        if degrees > -KNOB_ON_DEG:
            raise InfeasibleStepError(f"a {degrees:g}° turn leaves the {a}'s knob short of off (≤ -{KNOB_ON_DEG:.0f}°)")
        s.powered.discard(a)
    elif degrees >= KNOB_ON_DEG:
        s.powered.add(a)
    else:
        raise InfeasibleStepError(f"a {degrees:g}° turn leaves the {a}'s knob short of on (≥ {KNOB_ON_DEG:.0f}°)")


def _publish(s: WorldState, name: str, skills: Mapping[str, LearnedSkill]) -> None:
    skill = skills.get(name)
    if skill is None:
        raise InfeasibleStepError(f"no learned skill {name!r}")
    if s.holding and not s.holding.endswith(("_handle", "_knob")):
        raise InfeasibleStepError(f"the hand holds {s.holding}: put it down before playing {name}")
    for p in skill.effects:
        if p.name in ("door_open", "door_closed"):
            s.doors[p.args[0]] = p.name == "door_open"
            if p.name == "door_open":
                s.latched.discard(p.args[0])
            elif APPLIANCES.get(p.args[0]) and APPLIANCES[p.args[0]].push_latch:
                s.latched.add(p.args[0])
        elif p.name == "powered":
            s.powered.add(p.args[0])
        else:
            s.where[p.args[0]] = (p.name, p.args[1])
    s.hand = skill.target
    s.holding = skill.target if skill.grasps else None
    s.gripper_open = not skill.grasps
