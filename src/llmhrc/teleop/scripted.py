"""A scripted demonstrator: stands in for a person at the teleoperator.

Like a person looking at the kitchen, it reads the true geometry (where the handle is, where the
hinge is, how far the door is open) and drives the hand there with velocity commands: a smooth,
slightly noisy approach (seeded, so a demonstration can be repeated), a careful final approach,
the grasp, then the door's arc about its hinge. It is a ``Teleoperator``: the driver integrates its
velocities exactly as it does a keyboard's or a joystick's.

Demonstrations (``DEMOS``):

* ``open_oven``: approach and grasp the handle, pull the door down about its bottom (horizontal)
  hinge until it is open, let go and take the hand out from under the door.
* ``close_oven``: reach under the open door (fingers part-open, clear of the table's edge), grasp
  its handle, push the door up about the hinge until closed.
* ``open_cabinet``: push the door in below the handle to release the latch (segment mark), back off,
  then grasp the handle of the door that sprang ajar and swing it open about its vertical hinge.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import Pose
from llmhrc.core.catalog import APPLIANCES
from llmhrc.core.geometry import axis_angle, rotation_angle, rotvec
from llmhrc.robot.sim import hsr_model
from llmhrc.robot.sim.world import World
from llmhrc.robot.targets import hand_rotation
from llmhrc.teleop.devices import TeleopCommand, TeleopState

DEMOS = ("open_oven", "close_oven", "open_cabinet")
OVEN_OPEN_DEG = 84.0  # how far the person pulls the oven door (the table stops it at ~90)
CABINET_OPEN_DEG = 88.0
CLOSE_GRASP_TILT_DEG = 25.0  # the hand's pitch below the open oven door's when taking its handle
CLOSE_GRASP_WIDTH = 0.07  # the fingers opened this far (not fully) to reach under the open door


class _Step:
    """One phase of a demonstration; ``tick`` answers a command, or None once the phase is over."""

    def tick(self, state: TeleopState, demo: ScriptedDemonstrator) -> TeleopCommand | None:
        raise NotImplementedError


@dataclass
class _Pause(_Step):
    seconds: float
    _t0: float | None = None

    def tick(self, state, demo):
        if self._t0 is None:
            self._t0 = state.time
        return STILL_WORLD if state.time - self._t0 < self.seconds else None


@dataclass
class _Grip(_Step):
    command: str | float
    max_s: float = 2.0
    _t0: float | None = None
    _widths: list[float] = field(default_factory=list)

    def tick(self, state, demo):
        if self._t0 is None:
            self._t0 = state.time
            return TeleopCommand(frame="world", gripper=self.command)
        self._widths.append(state.gripper_width)
        settled = len(self._widths) >= 6 and np.ptp(self._widths[-6:]) < 3e-4
        if (settled and state.time - self._t0 > 0.3) or state.time - self._t0 > self.max_s:
            return None
        return STILL_WORLD


@dataclass
class _Mark(_Step):
    done: bool = False

    def tick(self, state, demo):
        if self.done:
            return None
        self.done = True
        return TeleopCommand(frame="world", mark=True)


@dataclass
class _Path(_Step):
    """Drive the commanded pose through ``poses`` (the last one precisely), at up to ``speed`` m/s.

    ``make`` builds the poses at the phase's first tick from what the demonstrator sees then.
    """

    make: Callable[[TeleopState], list[Pose]]
    speed: float = 0.15
    angular_speed: float = 0.6
    noise: float = 1.0  # scales the hand's tremor
    _poses: list[Pose] | None = None
    _i: int = 0
    _give_up: float = 0.0

    def tick(self, state, demo):
        if self._poses is None:
            self._poses = self.make(state)
            pts = [state.command_pose.p] + [p.p for p in self._poses]
            length = sum(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(pts))
            # a person who cannot get the hand any closer moves on
            self._give_up = state.time + 3.0 + 3.0 * length / self.speed + 2.0 * len(self._poses) / 25.0
        if state.time > self._give_up:
            return None
        cmd = state.command_pose
        while self._i < len(self._poses):
            tgt = self._poses[self._i]
            last = self._i == len(self._poses) - 1
            e = tgt.p - cmd.p
            r = rotvec(tgt.rotation @ cmd.rotation.T)
            d, a = float(np.linalg.norm(e)), float(np.linalg.norm(r))
            tol_p, tol_r = (0.0015, 0.01) if last else (0.005, 0.03)
            if d < tol_p and a < tol_r:
                self._i += 1
                continue
            dt = demo.dt
            speed = self.speed * demo.tempo
            if last:  # slow down into the goal like a person placing the hand
                speed = min(speed, max(0.01, np.sqrt(2.0 * 0.25 * d)))
            t_move = max(d / speed, a / (self.angular_speed * demo.tempo), dt)
            v, w = e / t_move, r / t_move
            v, w = demo.smooth(v, w, self.noise * (0.3 if last else 1.0))
            return TeleopCommand(tuple(v), tuple(w), "world")  # type: ignore[arg-type]
        demo.smooth(np.zeros(3), np.zeros(3), 0.0)
        return None


STILL_WORLD = TeleopCommand(frame="world")


class ScriptedDemonstrator:
    """A simulated person demonstrating one of ``DEMOS`` by teleoperation.

    Args:
        world: the simulated kitchen (read for its true geometry, like a person looking).
        demo: which demonstration.
        seed: seeds the human variation: via points, pauses, speed and the hand's tremor.
        rate_hz: the rate the driver asks for commands at.
    """

    name = "scripted"

    def __init__(self, world: World, demo: str, seed: int = 0, *, rate_hz: float = 25.0) -> None:
        if demo not in DEMOS:
            raise ValueError(f"no scripted demonstration {demo!r}; choose one of {', '.join(DEMOS)}")
        self.world = world
        self.demo = demo
        self.rng = np.random.default_rng(seed)
        self.dt = 1.0 / rate_hz
        self.tempo = float(self.rng.uniform(0.85, 1.15))  # this person's pace
        self._v = np.zeros(3)
        self._w = np.zeros(3)
        self._nv = np.zeros(3)
        self._nw = np.zeros(3)
        self._steps: list[_Step] | None = None
        self._i = 0

    # ------------------------------------------------------------------ the teleoperator interface

    def command(self, state: TeleopState) -> TeleopCommand:
        if self._steps is None:
            self._steps = getattr(self, f"_plan_{self.demo}")()
        while self._i < len(self._steps):
            cmd = self._steps[self._i].tick(state, self)
            if cmd is not None:
                return cmd
            self._i += 1
        return TeleopCommand(frame="world", done=True)

    def smooth(self, v: np.ndarray, w: np.ndarray, noise: float) -> tuple[np.ndarray, np.ndarray]:
        """Limit the hand's acceleration and add tremor (an Ornstein-Uhlenbeck velocity noise)."""
        dt = self.dt
        acc, ang_acc = 0.5, 2.0
        dv = v - self._v
        n = float(np.linalg.norm(dv))
        if n > acc * dt:
            dv *= acc * dt / n
        dw = w - self._w
        n = float(np.linalg.norm(dw))
        if n > ang_acc * dt:
            dw *= ang_acc * dt / n
        self._v, self._w = self._v + dv, self._w + dw
        tau = 0.3
        k = np.sqrt(2.0 * dt / tau)
        self._nv += -self._nv * dt / tau + 0.008 * k * self.rng.standard_normal(3)
        self._nw += -self._nw * dt / tau + 0.02 * k * self.rng.standard_normal(3)
        return self._v + noise * self._nv, self._w + noise * self._nw

    # ------------------------------------------------------------------ geometry a person sees

    def _frame(self, appliance: str) -> tuple[np.ndarray, np.ndarray]:
        return self.world.body_pos(appliance), self.world.body_mat(appliance)

    def _hinge(self, appliance: str) -> tuple[np.ndarray, np.ndarray]:
        """A point on the door's hinge axis and the axis (positive rotation opens the door)."""
        _, r = self._frame(appliance)
        p = self.world.body_pos(f"{appliance}_door")
        axis = -r[:, 1] if APPLIANCES[appliance].hinge == "bottom" else -r[:, 2]
        return p, axis

    def _door(self, appliance: str) -> float:
        return self.world.joint(f"{appliance}_door")

    def _jitter(self, scale: float) -> np.ndarray:
        return self.rng.uniform(-scale, scale, 3)

    def _pause(self, lo: float, hi: float) -> _Pause:
        return _Pause(float(self.rng.uniform(lo, hi)))

    def _arc(self, appliance: str, angle: Callable[[], float], speed: float = 0.3) -> _Path:
        """Turn the hand with the door about its hinge by ``angle()`` radians (read when the arc starts)."""

        def make(state: TeleopState) -> list[Pose]:
            c, axis = self._hinge(appliance)
            total = angle()
            start = state.command_pose
            n = max(2, int(np.ceil(abs(np.degrees(total)) / 2.0)))
            out = []
            for k in range(1, n + 1):
                rot = axis_angle(axis, total * k / n)
                out.append(Pose.from_matrix(c + rot @ (start.p - c), rot @ start.rotation))
            return out

        radius = 0.2 if APPLIANCES[appliance].hinge == "bottom" else 0.35
        return _Path(make, speed=speed * radius, angular_speed=speed, noise=0.25)

    def _approach(self, pre: Callable[[], Pose], goal: Callable[[], Pose], back: np.ndarray) -> list[_Step]:
        """Travel to a via point, then the pre-grasp pose, then slowly in to the goal."""

        def travel(state: TeleopState) -> list[Pose]:
            p = pre()
            via_p = p.p + back * 0.08 + self._jitter(0.03)
            # turn the hand on the way, not at the last moment
            r_via = _blend(state.command_pose.rotation, p.rotation, 0.6)
            return [Pose.from_matrix(via_p, r_via), p]

        return [
            _Path(travel, speed=0.18),
            _Path(lambda s: [goal()], speed=0.05, noise=0.4),
        ]

    # ------------------------------------------------------------------ the demonstrations

    def _plan_open_oven(self) -> list[_Step]:
        _, r = self._frame("oven")
        a = r[:, 0]
        h = self.world.site_pos("oven_handle")
        grasp = Pose.from_matrix(h, hand_rotation(a, fingers_vertical=True))
        pre = Pose.from_matrix(h - a * 0.12, grasp.rotation)
        target = np.radians(OVEN_OPEN_DEG + float(self.rng.uniform(-2.0, 2.0)))
        return [
            self._pause(0.4, 0.9),
            *self._approach(lambda: pre, lambda: grasp, -a),
            self._pause(0.2, 0.4),
            _Grip("close"),
            self._pause(0.2, 0.4),
            self._arc("oven", lambda: target - self._door("oven")),
            self._pause(0.3, 0.5),
            # let go and take the hand out from under the open door before anything else moves it
            _Grip("open"),
            _Path(lambda s: self._backed_off(s.command_pose, a), speed=0.1, noise=0.5),
            self._pause(0.4, 0.8),
        ]

    def _plan_close_oven(self) -> list[_Step]:
        _, r = self._frame("oven")
        a = r[:, 0]

        def grasp() -> Pose:
            # take the bar of the open door from below, the hand pitched somewhat less than the door so
            # the fingers clear both the door and the table's front edge
            _, axis = self._hinge("oven")
            tilt = axis_angle(axis, max(0.0, self._door("oven") - np.radians(CLOSE_GRASP_TILT_DEG)))
            rot = tilt @ hand_rotation(a, fingers_vertical=True)
            return Pose.from_matrix(self.world.site_pos("oven_handle"), rot)

        def pre() -> Pose:
            g = grasp()
            return Pose.from_matrix(g.p - g.rotation[:, 2] * 0.12, g.rotation)

        travel, final = self._approach(pre, grasp, -a)
        return [
            self._pause(0.4, 0.9),
            travel,
            _Grip(CLOSE_GRASP_WIDTH, max_s=1.0),
            final,
            self._pause(0.2, 0.4),
            _Grip("close"),
            self._pause(0.2, 0.4),
            self._arc("oven", lambda: -self._door("oven") - np.radians(1.5)),
            self._pause(0.4, 0.8),
        ]

    def _plan_open_cabinet(self) -> list[_Step]:
        g = APPLIANCES["cabinet"]
        o, r = self._frame("cabinet")
        a = r[:, 0]
        rot = hand_rotation(a, fingers_vertical=False)
        # press the door face below the handle with the open fingertips, between hinge and handle
        reach = hand_reach()
        face = o + r @ np.array([-g.door_thickness, g.width / 2.0 - 0.22, g.height / 2.0 - g.handle_half_length - 0.05])
        touch = Pose.from_matrix(face - a * reach, rot)
        push = Pose.from_matrix(face - a * (reach - 0.009), rot)
        pre = Pose.from_matrix(face - a * (reach + 0.10), rot)
        back = Pose.from_matrix(face - a * (reach + 0.13), rot)

        def handle_pre() -> Pose:
            g_rot = self._door_rotation("cabinet") @ rot
            return Pose.from_matrix(self.world.site_pos("cabinet_handle") - g_rot[:, 2] * 0.12, g_rot)

        def handle_grasp() -> Pose:
            g_rot = self._door_rotation("cabinet") @ rot
            return Pose.from_matrix(self.world.site_pos("cabinet_handle"), g_rot)

        target = np.radians(CABINET_OPEN_DEG + float(self.rng.uniform(-2.0, 2.0)))
        return [
            self._pause(0.4, 0.9),
            *self._approach(lambda: pre, lambda: touch, -a),
            _Path(lambda s: [push], speed=0.03, noise=0.2),
            self._pause(0.4, 0.6),
            _Mark(),  # the latch is released: the push ends here
            _Path(lambda s: [back], speed=0.2, noise=0.3),
            self._pause(0.8, 1.0),  # the unlatched door springs ajar
            _Path(lambda s: [handle_pre()], speed=0.12),
            _Path(lambda s: [handle_grasp()], speed=0.05, noise=0.4),
            self._pause(0.2, 0.4),
            _Grip("close"),
            self._pause(0.2, 0.4),
            self._arc("cabinet", lambda: target - self._door("cabinet"), speed=0.35),
            self._pause(0.4, 0.8),
        ]

    @staticmethod
    def _backed_off(pose: Pose, front: np.ndarray) -> list[Pose]:
        """Out along the hand's own axis, then back towards the robot."""
        out = pose.p - pose.rotation[:, 2] * 0.06
        return [Pose.from_matrix(out, pose.rotation), Pose.from_matrix(out - front * 0.10, pose.rotation)]

    def _door_rotation(self, appliance: str) -> np.ndarray:
        _, axis = self._hinge(appliance)
        return axis_angle(axis, self._door(appliance))


def hand_reach() -> float:
    """How far the fingertips stand ahead of the grasp site, metres."""
    return hsr_model.FINGERTIP_DEPTH - hsr_model.GRASP_SITE_DEPTH


def _blend(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """The rotation a fraction ``s`` of the way from ``a`` to ``b``."""
    r = rotvec(b @ a.T)
    ang = float(np.linalg.norm(r))
    if ang < 1e-9 or rotation_angle(a, b) < 1e-9:
        return b
    return axis_angle(r / ang, ang * s) @ a
