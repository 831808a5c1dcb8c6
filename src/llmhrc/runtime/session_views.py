"""What a Session shows: its status, the plan with each step's status, the head camera with its detections."""

from __future__ import annotations

import io
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from llmhrc.core import Plan
from llmhrc.planner.feasibility import Verdict
from llmhrc.planner.understanding import Refusal, Understood
from llmhrc.runtime.events import Event, EventKind
from llmhrc.runtime.perceive import ScanResult
from llmhrc.runtime.states import State, StepState
from llmhrc.runtime.teach import TeachProposal, teach_task_for

StepStatus = dict[tuple[int, int], StepState]  # (sub-task, call) → its state; pending when absent


def track_step(status: StepStatus, ev: Event) -> None:
    """Note in ``status`` what ``ev`` says of a plan step (obstacle removals are not plan steps)."""
    d = ev.data
    if d.get("removal") or d.get("call") is None:
        return
    key = (int(d["subtask"]), int(d["call"]))
    if ev.kind is EventKind.STEP_STARTED:
        status[key] = StepState.RUNNING
    elif ev.kind is EventKind.STEP_SUCCEEDED:
        status[key] = StepState.OK
    elif ev.kind is EventKind.STEP_FAILED:
        status[key] = StepState.FAILED


@dataclass(frozen=True)
class CallView:
    """One motion call of the plan: its code and its state."""

    text: str
    status: StepState


@dataclass(frozen=True)
class SubTaskView:
    """One sub-task: its calls, its status (as its calls'), whether the feasibility check fails it
    there, and whether a demonstration can teach it."""

    description: str
    status: StepState  # failed or running where a call is, ok where all are, else pending
    calls: tuple[CallView, ...]
    infeasible: bool
    teachable: bool


@dataclass(frozen=True)
class PlanView:
    """The plan as the supervisor and ``llmhrc run`` show it."""

    subtasks: tuple[SubTaskView, ...]
    goal: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def plan_view(plan: Plan, verdict: Verdict | None, status: StepStatus) -> PlanView:
    """The plan with each call's status and the feasibility verdict's step."""
    failed_at = verdict.failed_at if verdict else None
    subtasks = []
    for i, st in enumerate(plan.subtasks):
        calls = tuple(CallView(str(c), status.get((i, j), StepState.PENDING)) for j, c in enumerate(st.calls))
        states = {c.status for c in calls}
        some = (s for s in (StepState.FAILED, StepState.RUNNING) if s in states)
        overall = next(some, StepState.OK if states == {StepState.OK} else StepState.PENDING)
        subtasks.append(
            SubTaskView(
                st.description,
                overall,
                calls,
                bool(failed_at and failed_at[0] == i),
                teach_task_for(st.description) is not None,
            )
        )
    return PlanView(tuple(subtasks), tuple(str(p) for p in plan.goal))


@dataclass(frozen=True)
class QuestionView:
    """A question to the person and the answers it takes."""

    question: str
    choices: tuple[str, ...]


@dataclass(frozen=True)
class SessionStatus:
    """Where a Session stands: its state, the command's understood goal or refusal, the plan and its
    verdict, what it asks, the teaching under way, the outcome; ``to_json`` for the supervisor's API.

    Attributes:
        blocked: why the plan must not run as it is (``review`` only), else None.
        help: the failed step and the options offered (``needs_help``), else None.
        teaching: the sub-task being taught, else None.
        success: whether the goal held at the end; None before the end.
    """

    state: State
    command: str | None
    plan: PlanView | None
    feasible: bool | None
    blocked: str | None
    reason: str
    question: QuestionView | None
    understood: Understood | None
    refusal: Refusal | None
    help: dict[str, Any] | None
    teach: TeachProposal | None
    teaching: int | None
    success: bool | None
    run: str | None
    log: str
    sim_time: float
    library: str

    def to_json(self) -> dict[str, Any]:
        u = self.understood
        return {
            "state": str(self.state),
            "command": self.command,
            "plan": None if self.plan is None else self.plan.to_json(),
            "feasible": self.feasible,
            "blocked": self.blocked,
            "reason": self.reason,
            "question": None if self.question is None else asdict(self.question),
            "understood": None if u is None else {"words": u.words(), "goal": u.to_json()["goal"]},
            "refusal": None if self.refusal is None else self.refusal.to_json(),
            "help": self.help,
            "teach": None if self.teach is None else self.teach.to_dict(),
            "teaching": self.teaching,
            "success": self.success,
            "run": self.run,
            "log": self.log,
            "sim_time": self.sim_time,
            "library": self.library,
        }


def annotated_scan(last: ScanResult) -> np.ndarray | None:
    """The scan's middle frame with its detections boxed and labelled; None before any scan."""
    if not last.frames:
        return None
    from PIL import Image, ImageDraw

    label_of = {id(p): n for n, p in last.labelled.items()}
    k = len(last.frames) // 2
    im = Image.fromarray(last.frames[k].rgb)
    d = ImageDraw.Draw(im)
    for p in last.detections_per_frame[k]:
        d.rectangle(p.box, outline=(255, 40, 40), width=2)
        d.text((p.box[0] + 2, max(0, p.box[1] - 11)), f"{label_of.get(id(p), p.cls)} {p.score:.2f}", fill=(255, 255, 0))
    return np.asarray(im)


def jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    """An RGB frame as JPEG bytes."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()
