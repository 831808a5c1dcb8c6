"""Outcomes of motion functions: ok, or failed with a categorised reason."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Failure(StrEnum):
    """Why a motion function failed."""

    UNREACHABLE = "unreachable"
    COLLISION = "collision"
    GRASP_LOST = "grasp lost"
    GRASP_MISSED = "grasp missed"
    TIMEOUT = "timeout"
    STOPPED = "stopped"
    PERCEPTION_MISS = "perception miss"  # the target is not (or no longer) seen
    DMP_FAILED = "dmp failed"  # a taught skill could not be played (refused rollout, unknown skill)


@dataclass(frozen=True)
class MotionResult:
    """The result of one motion function call.

    Attributes:
        ok: True when the motion reached its goal.
        failure: the category of failure, None when ok.
        detail: a human-readable explanation.
        duration: simulated (or real) seconds the motion took.
    """

    ok: bool
    failure: Failure | None = None
    detail: str = ""
    duration: float = 0.0

    @staticmethod
    def success(detail: str = "", duration: float = 0.0) -> MotionResult:
        return MotionResult(True, None, detail, duration)

    @staticmethod
    def failed(failure: Failure, detail: str, duration: float = 0.0) -> MotionResult:
        return MotionResult(False, failure, detail, duration)

    def __str__(self) -> str:
        if self.ok:
            return f"ok ({self.detail})" if self.detail else "ok"
        return f"failed: {self.failure.value if self.failure else '?'}: {self.detail}"
