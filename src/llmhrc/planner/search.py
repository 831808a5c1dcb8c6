"""Plans found by search: the shortest sequence of sub-task templates that reaches an understood goal.

LLM+P's split: the language model only says *what* must hold (``planner.understanding``);
this module finds *how*, in the symbolic kitchen of ``planner.feasibility`` — each
template is expanded into its motion calls and run through the same preconditions and
effects the feasibility check uses, so a found plan is feasible by construction. Stages
("first … then …") are reached in order, each from where the previous one left the
kitchen.

An appliance is switched on only with its door shut, and off before its door opens.
The search is uniform-cost over template instances that are *relevant*: those whose
declared effect makes an unmet goal fact true, and the few that enable them (open a
closed door, clear what stands on an object, free the hand). A door template that the
basic library cannot run (the oven's bottom hinge, the cabinet's latch) may still be
used at a high cost, marked as needing teaching; the plan then says which step and why,
as Table II's tasks do.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

from llmhrc.core import Plan, Scene, SubTask
from llmhrc.core.catalog import Kind, kind_of_label
from llmhrc.core.errors import LlmhrcError
from llmhrc.core.goals import Goal, Predicate, Stages, final_goal, format_goal
from llmhrc.planner.feasibility import InfeasibleStepError, WorldState, apply_call
from llmhrc.skills.learned import LearnedSkill
from llmhrc.skills.templates import TEMPLATES, SkillCall, by_name_only

MAX_STEPS = 8  # sub-task templates per stage
TEACH_COST = 20  # a step that needs teaching costs as much as this many plain ones
DOOR_TEMPLATES = ("open", "close")  # what teaching by demonstration covers (runtime.teach's tasks)


class NoPlanError(LlmhrcError):
    """No sequence of templates and taught skills reaches the goal from this state."""


@dataclass(frozen=True)
class Found:
    """A plan the search found.

    Attributes:
        calls: the template instances, in order.
        plan: their expansion (the paper's sub-tasks of motion calls), carrying the final goal.
        teach: (sub-task index, why) of each step the basic library cannot do and a person must teach.
        expanded: search nodes expanded (all stages).
        seconds: wall time of the search.
    """

    calls: tuple[SkillCall, ...]
    plan: Plan
    teach: tuple[tuple[int, str], ...]
    expanded: int
    seconds: float


@dataclass(frozen=True)
class _Step:
    call: SkillCall
    subtasks: tuple[SubTask, ...]
    teach: str  # why it needs teaching; empty if the basic library (or a taught skill) does it


def _key(s: WorldState) -> tuple:
    return (
        s.holding,
        s.hand == "person",
        tuple(sorted(s.where.items())),
        tuple(sorted(s.doors.items())),
        frozenset(s.powered),
        frozenset(s.latched),
    )


def _achievers(p: Predicate, s: WorldState, skills: Iterable[LearnedSkill]) -> list[SkillCall]:
    a = p.args
    out = {
        "on": lambda: [SkillCall("put", a)],
        "inside": lambda: [SkillCall("put", a)],
        "stacked": lambda: [SkillCall("put", a), SkillCall("put", (a[1], a[0]))],
        "door_open": lambda: [SkillCall("open", a)],
        "door_closed": lambda: [SkillCall("close", a)],
        "powered": lambda: [SkillCall("power_on", a)],
        "off": lambda: [SkillCall("switch_off", a)],
        "holding": lambda: [SkillCall("pick", a)],
        "given": lambda: [SkillCall("hand_over", a)],
        "on_table": lambda: [SkillCall("put_down", a)],
        "beside": lambda: [SkillCall("put_beside", a)],
    }[p.name]()
    out += [SkillCall("skill", (k.name,)) for k in skills if p in k.effects]
    return out


def _enablers(goal: Goal, s: WorldState) -> list[SkillCall]:
    """Steps that no goal fact asks for but that others may need first."""
    out = [SkillCall("open", (a,)) for a, is_open in s.doors.items() if not is_open]
    out += [SkillCall("close", (a,)) for a, is_open in s.doors.items() if is_open]
    if s.holding and kind_of_label(s.holding) == Kind.GRASPABLE:
        out.append(SkillCall("put_down", (s.holding,)))
    named = {x for p in goal for x in p.args}
    out += [SkillCall("put_down", (o,)) for o, place in s.where.items() if place[0] == "on" and place[1] in named]
    return out


class _Domain:
    """Template instances and their effects in one scene."""

    def __init__(self, scene: Scene, learned: Iterable[LearnedSkill], by_name: Iterable[str] | None = None) -> None:
        self.scene = scene
        self.learned = list(learned)
        allowed = None if by_name is None else set(by_name)
        self.by_name = [k for k in by_name_only(self.learned) if allowed is None or k.name in allowed]
        self.skills: Mapping[str, LearnedSkill] = {k.name: k for k in self.learned}
        self.cls_of = {o.name: o.cls for o in scene.objects}

    def step(self, call: SkillCall, s: WorldState) -> tuple[_Step, WorldState] | None:
        """``call`` run from ``s``: the step and the state after it; None if it cannot run or changes nothing."""
        t = TEMPLATES[call.name]
        if any(a not in self.cls_of for a in call.args if call.name != "skill") or len(set(call.args)) < len(call.args):
            return None
        if call.name == "power_on" and s.doors.get(call.args[0], False):
            return None  # an appliance is switched on with its door shut …
        if call.name == "open" and call.args[0] in s.powered:
            return None  # … and off before its door opens
        held = s.holding if s.holding in self.cls_of else None
        source = s.where.get(call.args[0]) if call.args else None
        try:
            subtasks = tuple(t.expand(*call.args, learned=self.learned, held=held, source=source))
        except (KeyError, ValueError):
            return None
        after = s.copy()
        try:
            for st in subtasks:
                for c in st.calls:
                    apply_call(after, c, self.cls_of, self.skills)
        except InfeasibleStepError as e:
            if call.name not in DOOR_TEMPLATES or any(c.name == "dmp_publish" for st in subtasks for c in st.calls):
                return None
            after = s.copy()  # taught, the door moves as the template says
            for p in t.goal(*call.args):
                after.assume(p)
            after.hand, after.holding, after.gripper_open = "init", None, True
            return _Step(call, subtasks, str(e)), after
        if _key(after) == _key(s):
            return None
        return _Step(call, subtasks, ""), after


def _search_stage(
    domain: _Domain, start: WorldState, goal: Goal, max_steps: int
) -> tuple[list[_Step], WorldState, int] | None:
    """Cheapest steps from ``start`` to a state where all of ``goal`` holds (uniform cost)."""
    if all(start.holds(p) for p in goal):
        return [], start, 0
    tie = itertools.count()
    frontier: list[tuple[int, int, WorldState, list[_Step]]] = [(0, next(tie), start, [])]
    best: dict[tuple, int] = {_key(start): 0}
    expanded = 0
    while frontier:
        cost, _, s, path = heapq.heappop(frontier)
        if all(s.holds(p) for p in goal):
            return path, s, expanded
        if best.get(_key(s), cost) < cost or len(path) >= max_steps:
            continue
        expanded += 1
        for call in _candidates(domain, goal, s):
            got = domain.step(call, s)
            if got is None:
                continue
            step, after = got
            c = cost + (TEACH_COST if step.teach else 1)
            k = _key(after)
            if c < best.get(k, c + 1):
                best[k] = c
                heapq.heappush(frontier, (c, next(tie), after, [*path, step]))
    return None


def _candidates(domain: _Domain, goal: Goal, s: WorldState) -> Iterator[SkillCall]:
    seen: set[SkillCall] = set()
    for p in goal:
        if s.holds(p):
            continue
        for c in _achievers(p, s, domain.by_name):
            if c not in seen:
                seen.add(c)
                yield c
    for c in _enablers(goal, s):
        if c not in seen:
            seen.add(c)
            yield c


def search(
    stages: Stages,
    scene: Scene,
    *,
    learned: Iterable[LearnedSkill] = (),
    start: WorldState | None = None,
    open_doors: Iterable[str] = (),
    facts: Iterable[Predicate] = (),
    max_steps: int = MAX_STEPS,
    by_name: Iterable[str] | None = None,
) -> Found:
    """The cheapest plan that reaches each stage in turn, from ``start`` (or the kitchen ``scene`` shows).

    ``by_name``: the taught skills no template reaches that the plan may call by name (None: all of them);
    the planner allows those whose action the command says, as skill mode does.

    Raises:
        NoPlanError: some stage cannot be reached; the message names it and the state it was tried from.
    """
    t0 = time.perf_counter()
    absent = sorted({a for st in stages for p in st for a in p.args if a not in scene})
    if absent:
        raise NoPlanError(
            f"the goal names {', '.join(absent)}, which this scene does not hold ({', '.join(scene.names())})"
        )
    domain = _Domain(scene, learned, by_name)
    state = start.copy() if start is not None else WorldState.from_scene(scene, open_doors, facts)
    steps: list[_Step] = []
    expanded = 0
    for k, stage in enumerate(stages):
        # the last stage must also keep what earlier stages reached and no later one undoes
        goal = final_goal(stages) if k == len(stages) - 1 else stage
        got = _search_stage(domain, state, goal, max_steps)
        if got is None:
            which = f"stage {k + 1} ({format_goal(stage)})" if len(stages) > 1 else format_goal(goal)
            raise NoPlanError(
                f"no plan of up to {max_steps} sub-tasks reaches {which} with these templates and taught "
                f"skills, from: {state.describe()}"
            )
        path, state, n = got
        steps += path
        expanded += n
    subtasks: list[SubTask] = []
    teach: list[tuple[int, str]] = []
    for st in steps:
        if st.teach:
            teach.append((len(subtasks), st.teach))
        subtasks += st.subtasks
    plan = Plan(tuple(subtasks), final_goal(stages))
    return Found(tuple(st.call for st in steps), plan, tuple(teach), expanded, time.perf_counter() - t0)


__all__ = ["Found", "NoPlanError", "search"]
