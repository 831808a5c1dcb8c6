"""Pause, resume, stop and emergency stop of a running robot, from any thread.

The robot's control loop calls ``RunControl.on_tick`` once per control step (100 Hz in the
simulator). A pause blocks there, so the robot holds exactly where it was, mid-motion included;
a stop sets the robot's ``stop_event``, which its control loop sees at the next tick: it holds
its joints where they are and every motion in progress returns ``Failure.STOPPED``. The latency
from the request to that tick is measured (``stop_latency_ms``; ``bench/stop_bench.py``).

Stop is a controlled stop: the run ends, the robot holds, a new run may start. Emergency stop
latches: the robot refuses every motion until ``reset``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from llmhrc.robot.abilities import Stoppable

log = logging.getLogger(__name__)


class StoppedError(Exception):
    """The run was stopped (``emergency`` for an e-stop) while it waited."""

    def __init__(self, emergency: bool = False) -> None:
        super().__init__("emergency stop" if emergency else "stopped on request")
        self.emergency = emergency


class RunControl:
    """Thread-safe pause / resume / stop / e-stop of one robot.

    Args:
        realtime: pace simulated time to ``realtime`` × wall time (1.0: real time, for a person
            watching); 0 runs as fast as the machine can.
    """

    def __init__(self, realtime: float = 0.0) -> None:
        self.realtime = realtime
        self._running = threading.Event()
        self._running.set()
        self._stop = threading.Event()
        self.emergency = False
        self._requested_at: float | None = None
        self._robot: Stoppable | None = None
        self._pace: tuple[float, float] | None = None  # (wall, sim) at the last pacing anchor
        self._holding = threading.Event()  # set while the robot's loop or the run waits in a pause
        # called every poll on the thread that waits in a pause (e.g. a person in VR looks around)
        self.while_held: list[Callable[[], None]] = []

    # -- wiring ---------------------------------------------------------------------------------

    def attach(self, robot: Stoppable) -> None:
        """Hook into ``robot``'s control loop (once per robot)."""
        if self._robot is robot:
            return
        self._robot = robot
        robot.on_tick.append(self.on_tick)
        self._pace = None

    def on_tick(self) -> None:
        """Called by the robot every control step: wait while paused, keep to real time if asked."""
        if not self._running.is_set():
            self._wait_running(0.01)
            self._pace = None
        if self.realtime > 0 and self._robot is not None and not self._stop.is_set():
            now, sim = time.perf_counter(), self._robot.time
            if self._pace is None:
                self._pace = (now, sim)
            ahead = (sim - self._pace[1]) / self.realtime - (now - self._pace[0])
            if ahead > 0.001:
                time.sleep(min(ahead, 0.1))

    # -- requests (any thread) ------------------------------------------------------------------

    def _wait_running(self, poll: float) -> None:
        self._holding.set()
        try:
            while not self._running.wait(poll):
                for cb in list(self.while_held):
                    try:
                        cb()
                    except Exception:  # the pause must hold whatever a hook does
                        log.exception("a pause hook failed; the robot still holds")
        finally:
            self._holding.clear()

    @property
    def paused(self) -> bool:
        return not self._running.is_set() and not self._stop.is_set()

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def pause(self) -> None:
        if not self._stop.is_set():
            self._running.clear()

    def wait_held(self, timeout: float) -> bool:
        """After ``pause``: wait until the robot actually holds (its control step under way has
        finished, or the run waits between steps); False if it did not within ``timeout`` s."""
        return self._holding.wait(timeout) and self.paused

    def resume(self) -> None:
        self._running.set()

    def stop(self) -> None:
        """Controlled stop: the robot holds at its next control step and the run ends."""
        self._request(emergency=False)

    def emergency_stop(self) -> None:
        """Hold at once and refuse every motion until ``reset``."""
        self._request(emergency=True)

    def _request(self, emergency: bool) -> None:
        if self._requested_at is None:
            self._requested_at = time.perf_counter()
        self.emergency = self.emergency or emergency
        self._stop.set()
        if self._robot is not None:
            if emergency:
                self._robot.emergency_stop()
            else:
                self._robot.stop_event.set()
        self._running.set()  # a paused run wakes up to stop

    def checkpoint(self) -> None:
        """Between steps: wait while paused; raise ``StoppedError`` once stopped."""
        if not self._running.is_set():
            self._wait_running(0.02)
        if self._stop.is_set():
            raise StoppedError(self.emergency)

    def stop_latency_ms(self) -> float | None:
        """Milliseconds from the stop request to the robot's control step that held it."""
        if self._requested_at is None or self._robot is None:
            return None
        seen = self._robot.stop_observed_at()
        return None if seen is None else max(0.0, (seen - self._requested_at) * 1000.0)

    def reset(self) -> None:
        """Clear a stop (and an e-stop) so the robot may move again."""
        self._stop.clear()
        self._running.set()
        self.emergency = False
        self._requested_at = None
        if self._robot is not None:
            self._robot.reset_stop()
        self._pace = None
