"""Running motion calls and sub-tasks on a robot."""

from llmhrc.runtime.sequence import CallRecord, SequenceResult, execute_call, run_subtasks

__all__ = ["CallRecord", "SequenceResult", "execute_call", "run_subtasks"]
