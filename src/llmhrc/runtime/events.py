"""What a run reports as it goes: typed events, a thread-safe bus, and the JSON-lines run log.

Every consumer (the terminal, the web supervisor, the run log, the evaluation) subscribes to the
same ``EventBus``; the executor and the session are the only producers.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any


class EventKind(StrEnum):
    """The kinds of event a run emits, in the order a run usually emits them."""

    RUN_STARTED = "run_started"  # data: command
    PERCEIVED = "perceived"  # data: objects (name, class, position), seconds
    LOOKED_AGAIN = "looked_again"  # data: reasons, views (how, base, lift, looked_at, found), seconds, why_none
    QUESTION = "question"  # data: question, choices
    UNDERSTOOD = "understood"  # data: text, words, goal (stages of predicates)
    REFUSED = "refused"  # data: refuse (kind), about, reason, alternatives, text
    PLAN_READY = "plan_ready"  # data: plan (sub-tasks and calls), feasible, reason
    PLAN_EDITED = "plan_edited"  # data: edit, plan
    SUBTASK_STARTED = "subtask_started"  # data: subtask (index), description
    OBSTACLE = "obstacle"  # data: target, obstacles, depth
    STEP_STARTED = "step_started"  # data: subtask, call (index), text
    STEP_SUCCEEDED = "step_succeeded"  # data: subtask, call, text, detail, seconds
    STEP_FAILED = "step_failed"  # data: subtask, call, text, failure, detail
    HELP_NEEDED = "help_needed"  # data: subtask, call, reason, options
    PAUSED = "paused"
    RESUMED = "resumed"
    STOPPED = "stopped"  # data: latency_ms (request to the robot holding)
    ESTOPPED = "estopped"  # data: latency_ms
    TEACH_STARTED = "teach_started"  # data: subtask, demonstrator
    TAUGHT = "taught"  # data: skills, sequence, edits
    TEACH_DISCARDED = "teach_discarded"  # data: reason
    TASK_DONE = "task_done"  # data: success, reason
    TASK_FAILED = "task_failed"  # data: reason, failure
    MESSAGE = "message"  # data: text (anything else worth showing a person)


@dataclass(frozen=True)
class Event:
    """One thing that happened in a run, with its wall-clock time (seconds since the epoch)."""

    kind: EventKind
    data: dict[str, Any] = field(default_factory=dict)
    time: float = field(default_factory=time.time)
    run: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "time": round(self.time, 4), "run": self.run, **self.data}

    def text(self) -> str:
        """A one-line description for a person."""
        d = self.data
        k = self.kind
        if k is EventKind.STEP_FAILED:
            return f"{d.get('text', '')} failed: {d.get('failure', '')}: {d.get('detail', '')}"
        if k in (EventKind.STEP_STARTED, EventKind.STEP_SUCCEEDED):
            return str(d.get("text", ""))
        if k is EventKind.TASK_DONE:
            return "the goal holds" if d.get("success") else f"every step ran, but {d.get('reason', '')}"
        if k is EventKind.TAUGHT:
            return f"saved {', '.join(d.get('skills', ()))}; now: {', '.join(d.get('sequence', ()))}"
        if k is EventKind.LOOKED_AGAIN:
            views = "; ".join(
                f"{v['how']}: failed, {v['failed']}"
                if "failed" in v
                else f"{v['how']}: found {', '.join(v['found']) or 'nothing new'}"
                for v in d.get("views", ())
            )
            return f"looked again ({'; '.join(d.get('reasons', ()))}): {views or d.get('why_none', 'no view')}"
        if k is EventKind.QUESTION:
            return f"{d.get('question', '')} ({', '.join(d.get('choices', ()))})"
        for key in ("reason", "text", "description", "command"):
            if d.get(key):
                return str(d[key])
        return k.value.replace("_", " ")


Subscriber = Callable[[Event], None]


class EventBus:
    """Fan-out of events to subscribers, safe to use from several threads.

    Keeps the last ``history`` events so a consumer that connects late (a browser tab opened
    mid-run) can catch up. A subscriber that raises is dropped, never the run.
    """

    def __init__(self, history: int = 2000) -> None:
        self._subs: list[Subscriber] = []
        self._history: deque[Event] = deque(maxlen=history)
        self._lock = threading.Lock()
        self.run = ""

    def subscribe(self, fn: Subscriber) -> Callable[[], None]:
        """Call ``fn`` for every event from now on; returns the function that unsubscribes it."""
        with self._lock:
            self._subs.append(fn)

        def unsubscribe() -> None:
            with self._lock:
                if fn in self._subs:
                    self._subs.remove(fn)

        return unsubscribe

    def emit(self, kind: EventKind, **data: Any) -> Event:
        ev = Event(kind, data, run=self.run)
        with self._lock:
            self._history.append(ev)
            subs = list(self._subs)
        for fn in subs:
            try:
                fn(ev)
            except Exception:  # a broken consumer (a closed websocket) must not stop the robot
                with self._lock:
                    if fn in self._subs:
                        self._subs.remove(fn)
        return ev

    def history(self) -> list[Event]:
        with self._lock:
            return list(self._history)

    def __iter__(self) -> Iterator[Event]:
        return iter(self.history())


class RunLog:
    """Writes every event of one run to ``folder/<run>.jsonl`` as it happens (one JSON object a line).

    The first line is the run's header (``run_started``); the plan and each edit are in their
    events; the last is the outcome. The file is flushed after each line, so a crash loses nothing
    already reported.
    """

    def __init__(self, folder: Path, run: str) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.path = folder / f"{run}.jsonl"
        self._file = self.path.open("a", encoding="utf-8")
        self._lock = threading.Lock()

    def __call__(self, ev: Event) -> None:
        line = json.dumps(ev.to_dict(), default=str)
        with self._lock:
            if self._file.closed:
                return
            self._file.write(line + "\n")
            self._file.flush()

    def close(self) -> None:
        with self._lock:
            self._file.close()


def read_run_log(path: Path) -> list[dict[str, Any]]:
    """The events of a run log, in order (a last line cut off by a crash is skipped)."""
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def new_run_id() -> str:
    """A run id that sorts by start time: ``20261214-101502-3f2a``."""
    import secrets

    return time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(2)
