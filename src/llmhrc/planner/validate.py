"""Validation: a plan may only call known functions, on objects the scene holds, with sane arguments.

The paper's "executability". Each problem is said precisely (which sub-task, which
call, what is wrong, what would be right), because the same text is shown to the
model in the repair round and to the user when the repair fails too.
"""

from __future__ import annotations

from collections.abc import Iterable

from llmhrc.core import LlmhrcError, Plan, Scene
from llmhrc.skills import LearnedSkill, bind, library_with


class PlanRejectedError(LlmhrcError):
    """The model's answer is not a plan the robot may run; nothing has moved."""

    def __init__(self, problems: list[str], answer: str = "") -> None:
        self.problems = problems
        self.answer = answer
        super().__init__("the planner's answer was rejected: " + "; ".join(problems))


def validate(plan: Plan, scene: Scene, learned: Iterable[LearnedSkill] = (), max_calls: int = 60) -> list[str]:
    """Every problem with ``plan``; an empty list means it may be run."""
    learned = list(learned)
    library = library_with(learned)
    skills = [s.name for s in learned]
    names = scene.names()
    problems: list[str] = []
    if not plan.subtasks:
        return ["the plan has no sub-tasks: give at least one motion call"]
    if len(plan.calls()) > max_calls:
        problems.append(f"the plan has {len(plan.calls())} motion calls, more than {max_calls}")
    for i, st in enumerate(plan.subtasks, start=1):
        label = f"sub-task {i} ({st.description!r})" if plan.long_horizon or st.description else f"sub-task {i}"
        if not st.calls:
            problems.append(f"{label} has no motion calls: list the motion functions that do it")
            continue
        for j, call in enumerate(st.calls, start=1):
            try:
                bind(call, names, library=library, skills=skills)
            except LlmhrcError as e:
                problems.append(f"{label}, call {j}: {e}")
    return problems
