"""The states a Session is in (a ``str`` enum: each compares equal to, and serialises as, its name)."""

from __future__ import annotations

from enum import StrEnum


class State(StrEnum):
    """Where a Session stands; the supervisor and ``llmhrc run`` show it, the run log records it."""

    IDLE = "idle"  # no command yet, or the last one is over
    PLANNING = "planning"  # perceiving and planning a command
    QUESTION = "question"  # asking the person (an ambiguous object, or "Did you mean …?")
    REVIEW = "review"  # a plan waits for approval (or edits)
    RUNNING = "running"
    PAUSED = "paused"
    NEEDS_HELP = "needs_help"  # a step failed or cannot work: teach, retry, skip or abort
    TEACHING = "teaching"  # a demonstration is being recorded
    TEACH_REVIEW = "teach_review"  # a fitted demonstration waits to be saved or discarded
    DONE = "done"  # the plan ran and its goal holds
    FAILED = "failed"
    REFUSED = "refused"  # the command was refused, with the reason; nothing moved
    STOPPED = "stopped"
    ESTOPPED = "estopped"


class StepState(StrEnum):
    """Where one motion call of the plan stands, in the plan view."""

    PENDING = "pending"
    RUNNING = "running"
    OK = "ok"
    FAILED = "failed"
