"""Recording a teleoperated demonstration: samples, trimming, checks, and the cut into segments.

The recorder samples the grasp-site pose (position + quaternion w-x-y-z), the gripper width (and
the width the operator commanded: 0 for a grasp, the maximum for open) and the time at the
driver's fixed rate. ``Recorder.demonstration()`` trims the still ends and rejects
a demonstration that is too short or leaves the workspace (``DemonstrationError`` says what and
what to do). ``segments`` cuts it where the paper cuts its demonstrations: at the operator's marks,
or else where the gripper closes on the handle (approach-and-grasp, then the opening motion).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import LlmhrcError, Pose
from llmhrc.robot.sim.motions import WORKSPACE

Bounds = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]

IDLE_POSITION = 0.003  # metres: less motion than this counts as still
IDLE_ROTATION = 0.02  # radians
IDLE_GRIPPER = 0.002  # metres of finger gap
MIN_TRAVEL = 0.02  # metres a demonstration must move the hand (or the gripper) at least
MIN_TURN = 0.1  # radians it must turn the hand, if it does not move it
CLOSED_COMMAND = 0.001  # a commanded width at most this is a grasp (close)
WORKSPACE_TOLERANCE = 0.01  # metres a measured pose may stray past the workspace (servo overshoot)


class DemonstrationError(LlmhrcError, ValueError):
    """A demonstration that cannot be learned from; the message says why and what to do."""


@dataclass(frozen=True)
class Demonstration:
    """A recorded demonstration in the world frame.

    Attributes:
        times: (n,) seconds (robot time).
        positions: (n, 3) grasp-site positions, metres.
        quaternions: (n, 4) grasp-site orientations (w, x, y, z).
        gripper: (n,) measured finger gap, metres.
        gripper_command: (n,) the commanded gap: 0 for a grasp (close), ``GRIPPER_MAX_WIDTH`` for open,
            or a width; what a replay commands.
        marks: times the operator marked as segment boundaries.
    """

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    gripper: np.ndarray
    gripper_command: np.ndarray
    marks: tuple[float, ...] = ()

    def __len__(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0

    def slice(self, i0: int, i1: int) -> Demonstration:
        """Samples ``i0`` to ``i1`` inclusive, with the marks that fall strictly inside."""
        t0, t1 = self.times[i0], self.times[i1]
        return Demonstration(
            self.times[i0 : i1 + 1],
            self.positions[i0 : i1 + 1],
            self.quaternions[i0 : i1 + 1],
            self.gripper[i0 : i1 + 1],
            self.gripper_command[i0 : i1 + 1],
            tuple(m for m in self.marks if t0 < m < t1),
        )


@dataclass
class Recorder:
    """Collects samples at a fixed rate; ``demonstration()`` gives the trimmed, checked result.

    Args:
        rate_hz: the sampling rate (the driver calls ``sample`` once per tick).
        workspace: (x, y, z) bounds the hand must stay inside, metres.
        min_duration, min_samples: what a demonstration needs after its still ends are trimmed.
    """

    rate_hz: float = 25.0
    workspace: Bounds = WORKSPACE
    min_duration: float = 0.5
    min_samples: int = 10
    _t: list[float] = field(default_factory=list)
    _p: list[np.ndarray] = field(default_factory=list)
    _q: list[np.ndarray] = field(default_factory=list)
    _g: list[float] = field(default_factory=list)
    _c: list[float] = field(default_factory=list)
    _marks: list[float] = field(default_factory=list)

    def sample(self, t: float, pose: Pose, gripper_width: float, gripper_command: float | None = None) -> None:
        """Record one sample; ``gripper_command``: the commanded width (0: close), default the measured one."""
        q = np.asarray(pose.quaternion, dtype=float)
        if self._q and float(np.dot(q, self._q[-1])) < 0.0:
            q = -q  # keep consecutive quaternions in one hemisphere
        self._t.append(float(t))
        self._p.append(np.asarray(pose.position, dtype=float))
        self._q.append(q)
        self._g.append(float(gripper_width))
        self._c.append(float(gripper_width if gripper_command is None else gripper_command))

    def mark(self, t: float | None = None) -> None:
        """Mark a segment boundary at ``t`` (default: the last sample's time)."""
        if t is None:
            if not self._t:
                return
            t = self._t[-1]
        self._marks.append(float(t))

    def __len__(self) -> int:
        return len(self._t)

    def raw(self) -> Demonstration:
        """Everything recorded, untrimmed and unchecked."""
        if not self._t:
            return Demonstration(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0), np.zeros(0), ())
        return Demonstration(
            np.array(self._t),
            np.array(self._p),
            np.array(self._q),
            np.array(self._g),
            np.array(self._c),
            tuple(self._marks),
        )

    def demonstration(self) -> Demonstration:
        """The recording with its still ends trimmed, checked (raises ``DemonstrationError``)."""
        demo = self.raw()
        check_workspace(demo, self.workspace)
        trimmed = trim_idle(demo)
        check_length(trimmed, self.min_duration, self.min_samples, what="the demonstration")
        return trimmed


def _moved(demo: Demonstration, ref: int) -> np.ndarray:
    """Per sample: has the hand or the gripper moved beyond the idle thresholds from sample ``ref``?"""
    dp = np.linalg.norm(demo.positions - demo.positions[ref], axis=1)
    dots = np.clip(np.abs(demo.quaternions @ demo.quaternions[ref]), 0.0, 1.0)
    dr = 2.0 * np.arccos(dots)
    dg = np.maximum(np.abs(demo.gripper - demo.gripper[ref]), np.abs(demo.gripper_command - demo.gripper_command[ref]))
    return (dp > IDLE_POSITION) | (dr > IDLE_ROTATION) | (dg > IDLE_GRIPPER)


def trim_idle(demo: Demonstration) -> Demonstration:
    """Drop the still start and end (keeping one still sample at each end); empty if nothing moved."""
    if len(demo) < 2:
        return demo.slice(0, len(demo) - 1) if len(demo) else demo
    start = _moved(demo, 0)
    if not start.any():
        return demo.slice(0, 0)
    i0 = max(0, int(np.argmax(start)) - 1)
    end = _moved(demo, len(demo) - 1)
    i1 = min(len(demo) - 1, len(demo) - int(np.argmax(end[::-1])))
    return demo.slice(i0, i1)


def check_length(demo: Demonstration, min_duration: float, min_samples: int, *, what: str) -> None:
    """Raise ``DemonstrationError`` unless ``demo`` lasts ``min_duration`` s over ``min_samples`` samples."""
    travel = float(np.max(np.linalg.norm(demo.positions - demo.positions[0], axis=1))) if len(demo) else 0.0
    turn = (
        float(np.max(2.0 * np.arccos(np.clip(np.abs(demo.quaternions @ demo.quaternions[0]), 0, 1))))
        if len(demo)
        else 0.0
    )
    grip = float(np.ptp(demo.gripper_command)) if len(demo) else 0.0
    if len(demo) <= 1 or (travel < MIN_TRAVEL and turn < MIN_TURN and grip < MIN_TRAVEL):
        raise DemonstrationError(
            f"{what} has no motion: the hand moved less than {MIN_TRAVEL * 1000:.0f} mm and turned less than "
            f"{np.degrees(MIN_TURN):.0f} deg; drive the robot through the motion with the teleoperator, then finish"
        )
    if demo.duration < min_duration or len(demo) < min_samples:
        raise DemonstrationError(
            f"{what} is too short: {demo.duration:.2f} s and {len(demo)} samples of motion once the still ends are "
            f"trimmed (it needs at least {min_duration:g} s and {min_samples} samples); demonstrate the whole "
            "motion, from the start pose to the end, before finishing"
        )


def check_workspace(demo: Demonstration, workspace: Bounds = WORKSPACE) -> None:
    """Raise ``DemonstrationError`` at the first sample outside ``workspace`` (plus a small tolerance)."""
    for axis, (lo, hi) in enumerate(workspace):
        v = demo.positions[:, axis] if len(demo) else np.zeros(0)
        bad = np.flatnonzero((v < lo - WORKSPACE_TOLERANCE) | (v > hi + WORKSPACE_TOLERANCE))
        if bad.size:
            i = int(bad[0])
            p = np.round(demo.positions[i], 3).tolist()
            raise DemonstrationError(
                f"the demonstration leaves the workspace at t={demo.times[i] - demo.times[0]:.2f} s: the hand is at "
                f"{p}, and {'xyz'[axis]} must stay between {lo:g} and {hi:g} m; keep the hand inside and record again"
            )


def grasp_index(demo: Demonstration, settle_s: float = 0.2) -> int | None:
    """The sample where the gripper has closed (commanded to close, the fingers settled); None if never."""
    g = demo.gripper
    if len(g) < 2:
        return None
    closing = np.flatnonzero(demo.gripper_command <= CLOSED_COMMAND)
    if not closing.size:
        return None
    i = int(closing[0])
    dt = float(np.median(np.diff(demo.times))) if len(demo) > 1 else 0.04
    k = max(2, round(settle_s / dt))
    for j in range(i, len(g) - 1):
        if np.ptp(g[j : j + k + 1]) < 3e-4:
            return j
    return len(g) - 1


def segments(
    demo: Demonstration, count: int, *, min_duration: float = 0.5, min_samples: int = 10
) -> list[Demonstration]:
    """Cut ``demo`` into ``count`` segments: at the operator's marks, else where the gripper closes.

    Consecutive segments share their boundary sample, so the motion is continuous.
    """
    if count == 1:
        return [demo]
    cuts: list[int]
    if demo.marks:
        cuts = sorted({int(np.searchsorted(demo.times, m)) for m in demo.marks})
        how = "marks"
    else:
        gi = grasp_index(demo)
        cuts = [] if gi is None else [gi]
        how = "gripper closings"
    if len(cuts) != count - 1:
        raise DemonstrationError(
            f"this skill is learned in {count} segments but the demonstration has {len(cuts)} cut(s) "
            f"(from {how}); mark each boundary (M in the keyboard teleoperator), or close the gripper "
            "on the handle to end the approach"
        )
    bounds = [0, *cuts, len(demo) - 1]
    out = []
    for k, (i0, i1) in enumerate(itertools.pairwise(bounds)):
        seg = demo.slice(i0, i1)
        check_length(seg, min_duration, min_samples, what=f"segment {k + 1} of {count}")
        out.append(seg)
    return out
