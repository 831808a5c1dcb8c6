"""Planner evaluation on a command set: goal accuracy, refusals, executability, feasibility, latency.

A command set is JSON lines ``{"command", "seed", "goal"}``: ``goal`` is a task id
(its scene and goal are used), a list of goal predicates or of stages (lists of predicates)
(with ``"task"`` naming the scene's task), or ``"ask"`` when the right answer is the
clarifying question. ``"start"`` lists facts that hold before the command besides the
scene (``inside(apple, microwave)``); ``"refuse": true`` (or a corpus row's ``"refusal"``)
marks a command that must be refused or asked about. The paper's metrics: executable =
the plan parses and validates; feasible = it reaches the goal in the symbolic kitchen. For
an ``"ask"`` command both mean "it asked"; for one to refuse, "it refused or asked". Goal
accuracy: the understood goal's end state is the reference's (goal mode), over every command
that has a reference: a refusal or a question there counts as a wrong goal.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from llmhrc.core import LlmhrcError
from llmhrc.core.catalog import Kind, kind_of_label
from llmhrc.core.goals import (
    Goal,
    GoalSyntaxError,
    Predicate,
    Stages,
    final_goal,
    format_goal,
    parse_goal,
    parse_stages,
)
from llmhrc.core.jsonsafe import read_jsonl
from llmhrc.core.scene import SEED_MAX
from llmhrc.planner.ambiguity import Clarification
from llmhrc.planner.code import to_code
from llmhrc.planner.feasibility import check
from llmhrc.planner.planner import Planner
from llmhrc.planner.understanding import Refusal
from llmhrc.planner.validate import PlanRejectedError
from llmhrc.robot.sim.tasks import TASKS, instance
from llmhrc.skills.paper import paper_skills

ASK = "ask"


def default_commands() -> Path:
    """The shipped command set: the paper's seven tasks in several phrasings, and ambiguous ones."""
    return Path(str(resources.files("llmhrc.planner") / "data" / "paper_commands.jsonl"))


@dataclass(frozen=True)
class CommandCase:
    command: str
    seed: int
    task: str
    goal: Goal | None  # None: the right answer is a question (or, with ``refuse``, a refusal)
    learned: bool = False  # plan with the paper's taught skills (``skills.paper``)
    stages: Stages = ()  # the reference's stages, when given ("first … then …")
    start: Goal = ()  # facts that hold before the command, besides the scene
    refuse: bool = False  # the right answer is a refusal (or a question)
    name: str = ""  # a label for reports (the corpus family); default: the task

    @property
    def label(self) -> str:
        return self.name or ("refuse" if self.refuse else self.task)

    @staticmethod
    def from_dict(d: dict[str, Any], line: int = 0) -> CommandCase:
        where = f"line {line}: " if line else ""
        if not isinstance(d, dict):
            raise ValueError(f"{where}each line must be a JSON object")
        if not isinstance(d.get("command"), str):
            raise ValueError(f'{where}each line needs "command" (text)')
        goal = d.get("goal")
        refuse = bool(d.get("refuse") or d.get("refusal"))
        task = d.get("task") or (goal if isinstance(goal, str) and goal != ASK else None)
        if task not in TASKS:
            raise ValueError(f'{where}"task" (or a task-id "goal") must be one of {", ".join(TASKS)}; got {task!r}')
        stages: Stages = ()
        try:
            if goal == ASK or refuse:
                parsed = None
            elif isinstance(goal, str) and goal in TASKS:
                parsed = ()  # the task's own goal, built on the drawn scene
            elif isinstance(goal, list) and goal and all(isinstance(x, list) for x in goal):
                stages = parse_stages(goal)
                parsed = final_goal(stages)
            else:
                parsed = parse_goal(goal)  # type: ignore[arg-type]
            if d.get("stages") and not refuse:
                stages = parse_stages(d["stages"])
            start = parse_goal(d.get("start") or [])
        except (GoalSyntaxError, TypeError) as e:
            raise ValueError(f"{where}{e}") from None
        seed = d.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
            raise ValueError(f'{where}"seed" must be an integer from 0 to {SEED_MAX}; got {str(seed)[:40]}')
        name = d.get("name") or d.get("family") or ""
        return CommandCase(
            d["command"], seed, task, parsed, bool(d.get("learned", False)), stages, start, refuse, str(name)
        )


def load_commands(path: str | Path) -> list[CommandCase]:
    """The cases of a JSON-lines command set, or a ValueError naming the file and line."""
    return [CommandCase.from_dict(d, i) for i, d in read_jsonl(path, what="the command set")]


@dataclass
class CaseResult:
    command: str
    seed: int
    task: str
    goal: str
    executable: bool
    feasible: bool
    latency_s: float
    attempts: int = 0
    asked: bool = False
    reason: str = ""
    code: str = ""
    calls: list[str] = field(default_factory=list)
    label: str = ""  # the case's (corpus family, "refuse", or the task)
    understood: str = ""  # the understood goal's predicates (goal mode)
    goal_correct: bool | None = None  # its end state is the reference's; None: no reference or no goal mode
    refused: bool = False  # the planner refused (its reason in ``reason``)
    should_refuse: bool = False
    search_s: float = 0.0


def _normal(goal: Goal) -> frozenset[Predicate]:
    """A goal as a set, ``stacked`` either way up; one object ``on`` another is them stacked."""

    def one(p: Predicate) -> Predicate:
        if p.name == "on" and kind_of_label(p.args[1]) == Kind.GRASPABLE:
            p = Predicate("stacked", p.args)
        return Predicate(p.name, tuple(sorted(p.args))) if p.name == "stacked" else p

    return frozenset(one(p) for p in goal)


def evaluate_case(planner: Planner, case: CommandCase) -> CaseResult:
    inst = instance(case.task, case.seed)
    goal = inst.goal if case.goal == () else case.goal
    shown = "refuse" if case.refuse else "ask" if goal is None else format_goal(goal)
    if case.learned and not planner.learned:
        planner = replace(planner, learned=list(paper_skills()))
    base = {"label": case.label, "should_refuse": case.refuse}
    t0 = time.perf_counter()
    try:
        out = planner.plan(case.command, inst.scene, goal or (), inst.open_doors, case.start)
    except (PlanRejectedError, LlmhrcError) as e:
        return CaseResult(
            case.command, case.seed, case.task, shown, False, False, time.perf_counter() - t0, 2, reason=str(e), **base
        )
    latency = time.perf_counter() - t0
    if isinstance(out, Refusal):
        ok = case.refuse
        why = out.message() if ok else f"refused where a plan was expected: {out.message()}"
        return CaseResult(case.command, case.seed, case.task, shown, ok, ok, latency, 1, reason=why, refused=True,
                          **base)  # fmt: skip
    if isinstance(out, Clarification):
        ok = goal is None
        why = "" if ok else f"asked {out.question!r} where a plan was expected"
        return CaseResult(case.command, case.seed, case.task, shown, ok, ok, latency, 0, True, why, **base)
    understood = out.understood.predicates() if out.understood else ""
    if goal is None:
        what = "refused" if case.refuse else "asked"
        return CaseResult(
            case.command, case.seed, case.task, shown, False, False, latency, out.attempts,
            reason=f"planned where the command should be {what}", code=to_code(out.plan), understood=understood,
            **base,
        )  # fmt: skip
    v = check(out.plan, inst.scene, goal, open_doors=inst.open_doors, learned=planner.learned, facts=case.start)
    correct = None if out.understood is None else _normal(out.understood.goal) == _normal(goal)
    return CaseResult(
        case.command, case.seed, case.task, shown, True, v.feasible, latency, out.attempts,
        reason=v.reason, code=to_code(out.plan), calls=[str(c) for c in out.plan.calls()], understood=understood,
        goal_correct=correct, search_s=out.search_s, **base,
    )  # fmt: skip


def summarise(results: list[CaseResult], **meta: Any) -> dict[str, Any]:
    n = max(len(results), 1)
    lat = sorted(r.latency_s for r in results) or [0.0]
    p90 = lat[min(len(lat) - 1, round(0.9 * (len(lat) - 1)))]
    per_task: dict[str, dict[str, float]] = {}

    def group(r: CaseResult) -> str:
        return "ask" if r.goal == "ask" else r.label or r.task

    for t in dict.fromkeys(group(r) for r in results):
        rs = [r for r in results if group(r) == t]
        per_task[t] = {
            "n": len(rs),
            "executability": sum(r.executable for r in rs) / len(rs),
            "feasibility": sum(r.feasible for r in rs) / len(rs),
        }
    in_domain = [r for r in results if not r.should_refuse and r.goal != "ask"]
    to_refuse = [r for r in results if r.should_refuse]
    # goal mode: every in-domain command is judged, a refusal or a question counting as a wrong goal
    judged = in_domain if any(r.goal_correct is not None for r in in_domain) else []
    return {
        **meta,
        "n": len(results),
        "executability": sum(r.executable for r in results) / n,
        "feasibility": sum(r.feasible for r in results) / n,
        "goal_accuracy": sum(bool(r.goal_correct) for r in judged) / len(judged) if judged else None,
        "wrongly_refused": sum(r.refused for r in in_domain) / len(in_domain) if in_domain else None,
        "asked_where_planned": sum(r.asked for r in in_domain) / len(in_domain) if in_domain else None,
        "refused_or_asked": sum(r.refused or r.asked for r in to_refuse) / len(to_refuse) if to_refuse else None,
        "planned_where_refusal_expected": sum(bool(r.code) for r in to_refuse if not (r.refused or r.asked)),
        "rejected_where_refusal_expected": sum(not r.code for r in to_refuse if not (r.refused or r.asked)),
        "latency_median_s": statistics.median(lat),
        "latency_p90_s": p90,
        "per_task": per_task,
        "results": [asdict(r) for r in results],
    }


def evaluate(
    planner: Planner, cases: Iterable[CommandCase], on_result: Callable[[CaseResult], None] | None = None
) -> list[CaseResult]:
    out = []
    for case in cases:
        r = evaluate_case(planner, case)
        out.append(r)
        if on_result is not None:
            on_result(r)
    return out
