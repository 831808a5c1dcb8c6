"""The Session's one worker thread: requests queue work on it, one job at a time, for the session's life.

One thread because the simulator's renderer is bound to the thread that made it; one job at a time
because a robot does one thing at a time. A job that raises ends with ``on_error`` (the Session holds
the robot and fails the run), never with a dead thread.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any


class Worker:
    """Runs queued jobs in order on its own thread; ``busy`` while one runs, ``idle`` set when none does."""

    def __init__(self, name: str, on_error: Callable[[Exception], None]) -> None:
        self._jobs: queue.Queue[tuple[Callable[..., None], tuple[Any, ...]] | None] = queue.Queue()
        self._on_error = on_error
        self.busy = False
        self.idle = threading.Event()
        self.idle.set()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def start(self, fn: Callable[..., None], *args: Any) -> None:
        """Queue ``fn(*args)``; the caller has checked that no job runs (``busy``)."""
        self.busy = True
        self.idle.clear()
        self._jobs.put((fn, args))

    def close(self, last: Callable[[], None], timeout: float = 30.0) -> None:
        """Run ``last`` on the thread (freeing what it owns), then end it."""
        self._jobs.put((last, ()))
        self._jobs.put(None)
        self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            fn, args = job
            try:
                fn(*args)
            except Exception as e:  # anything unforeseen ends the job, never the thread
                self._on_error(e)
            finally:
                self.busy = False
                self.idle.set()
