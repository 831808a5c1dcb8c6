"""Planner evaluation on a command set: executability, feasibility and latency per command.

A command set is JSON lines ``{"command", "seed", "goal"}``: ``goal`` is a task id
(its scene and goal are used), a list of goal predicates (with ``"task"`` naming the
scene's task), or ``"ask"`` when the right answer is the clarifying question. The
paper's metrics: executable = the plan parses and validates; feasible = it reaches
the goal in the symbolic kitchen. For an ``"ask"`` command both mean "it asked".
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from llmhrc.core import LlmhrcError
from llmhrc.core.goals import Goal, GoalSyntaxError, format_goal, parse_goal
from llmhrc.core.jsonsafe import read_jsonl
from llmhrc.core.scene import SEED_MAX
from llmhrc.planner.ambiguity import Clarification
from llmhrc.planner.code import to_code
from llmhrc.planner.planner import Planner
from llmhrc.planner.validate import PlanRejectedError
from llmhrc.robot.sim.tasks import TASKS, instance
from llmhrc.skills.learned import LearnedSkill, load_skill_declarations

ASK = "ask"


def default_commands() -> Path:
    """The shipped command set: the paper's seven tasks in several phrasings, and ambiguous ones."""
    return Path(str(resources.files("llmhrc.planner") / "data" / "paper_commands.jsonl"))


def default_skills() -> Path:
    """Declarations of the paper's taught skills (what each one does), for planning with HRC."""
    return Path(str(resources.files("llmhrc.planner") / "data" / "paper_skills.json"))


@cache
def paper_skills() -> tuple[LearnedSkill, ...]:
    """The paper's taught skills, read once from ``default_skills()``."""
    return tuple(load_skill_declarations(default_skills()))


@dataclass(frozen=True)
class CommandCase:
    command: str
    seed: int
    task: str
    goal: Goal | None  # None: the right answer is a question
    learned: bool = False  # plan with the paper's taught skills (``default_skills``)

    @staticmethod
    def from_dict(d: dict[str, Any], line: int = 0) -> CommandCase:
        where = f"line {line}: " if line else ""
        if not isinstance(d, dict):
            raise ValueError(f"{where}each line must be a JSON object")
        if not isinstance(d.get("command"), str):
            raise ValueError(f'{where}each line needs "command" (text)')
        goal = d.get("goal")
        task = d.get("task") or (goal if isinstance(goal, str) and goal != ASK else None)
        if task not in TASKS:
            raise ValueError(f'{where}"task" (or a task-id "goal") must be one of {", ".join(TASKS)}; got {task!r}')
        try:
            if goal == ASK:
                parsed = None
            elif isinstance(goal, str) and goal in TASKS:
                parsed = ()  # the task's own goal, built on the drawn scene
            else:
                parsed = parse_goal(goal)  # type: ignore[arg-type]
        except GoalSyntaxError as e:
            raise ValueError(f"{where}{e}") from None
        seed = d.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
            raise ValueError(f'{where}"seed" must be an integer from 0 to {SEED_MAX}; got {str(seed)[:40]}')
        return CommandCase(d["command"], seed, task, parsed, bool(d.get("learned", False)))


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


def evaluate_case(planner: Planner, case: CommandCase) -> CaseResult:
    inst = instance(case.task, case.seed)
    goal = inst.goal if case.goal == () else case.goal
    shown = "ask" if goal is None else format_goal(goal)
    if case.learned and not planner.learned:
        planner = replace(planner, learned=list(paper_skills()))
    t0 = time.perf_counter()
    try:
        out = planner.plan(case.command, inst.scene, goal or (), inst.open_doors)
    except (PlanRejectedError, LlmhrcError) as e:
        return CaseResult(
            case.command, case.seed, case.task, shown, False, False, time.perf_counter() - t0, 2, reason=str(e)
        )
    latency = time.perf_counter() - t0
    if isinstance(out, Clarification):
        ok = goal is None
        why = "" if ok else f"asked {out.question!r} where a plan was expected"
        return CaseResult(case.command, case.seed, case.task, shown, ok, ok, latency, 0, True, why)
    if goal is None:
        return CaseResult(
            case.command, case.seed, case.task, shown, False, False, latency, out.attempts,
            reason="planned where the command is ambiguous and a question was expected", code=to_code(out.plan),
        )  # fmt: skip
    v = out.verdict
    return CaseResult(
        case.command, case.seed, case.task, shown, True, v.feasible, latency, out.attempts,
        reason=v.reason, code=to_code(out.plan), calls=[str(c) for c in out.plan.calls()],
    )  # fmt: skip


def summarise(results: list[CaseResult], **meta: Any) -> dict[str, Any]:
    n = max(len(results), 1)
    lat = sorted(r.latency_s for r in results) or [0.0]
    p90 = lat[min(len(lat) - 1, round(0.9 * (len(lat) - 1)))]
    per_task: dict[str, dict[str, float]] = {}
    for t in dict.fromkeys(r.task if r.goal != "ask" else "ask" for r in results):
        rs = [r for r in results if (r.task if r.goal != "ask" else "ask") == t]
        per_task[t] = {
            "n": len(rs),
            "executability": sum(r.executable for r in rs) / len(rs),
            "feasibility": sum(r.feasible for r in rs) / len(rs),
        }
    return {
        **meta,
        "n": len(results),
        "executability": sum(r.executable for r in results) / n,
        "feasibility": sum(r.feasible for r in results) / n,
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
