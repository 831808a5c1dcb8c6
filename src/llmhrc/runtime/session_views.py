"""What a Session shows: the plan with each step's status, the head camera with the scan's detections."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from llmhrc.core import Plan
from llmhrc.planner.feasibility import Verdict
from llmhrc.runtime.events import Event, EventKind
from llmhrc.runtime.perceive import ScanResult
from llmhrc.runtime.teach import teach_task_for

StepStatus = dict[tuple[int, int], str]  # (sub-task, call) → running / ok / failed


def track_step(status: StepStatus, ev: Event) -> None:
    """Note in ``status`` what ``ev`` says of a plan step (obstacle removals are not plan steps)."""
    d = ev.data
    if d.get("removal") or d.get("call") is None:
        return
    key = (int(d["subtask"]), int(d["call"]))
    if ev.kind is EventKind.STEP_STARTED:
        status[key] = "running"
    elif ev.kind is EventKind.STEP_SUCCEEDED:
        status[key] = "ok"
    elif ev.kind is EventKind.STEP_FAILED:
        status[key] = "failed"


def plan_view(plan: Plan, verdict: Verdict | None, status: StepStatus) -> dict[str, Any]:
    """The plan as the supervisor and ``llmhrc run`` show it: sub-tasks, calls, statuses, the goal."""
    failed_at = verdict.failed_at if verdict else None
    subtasks = []
    for i, st in enumerate(plan.subtasks):
        calls = [{"text": str(c), "status": status.get((i, j), "pending")} for j, c in enumerate(st.calls)]
        states = {c["status"] for c in calls}
        overall = (
            "failed"
            if "failed" in states
            else "running"
            if "running" in states
            else "ok"
            if states == {"ok"}
            else "pending"
        )
        subtasks.append(
            {
                "description": st.description,
                "status": overall,
                "calls": calls,
                "infeasible": bool(failed_at and failed_at[0] == i),
                "teachable": teach_task_for(st.description) is not None,
            }
        )
    return {"subtasks": subtasks, "goal": [str(p) for p in plan.goal]}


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
