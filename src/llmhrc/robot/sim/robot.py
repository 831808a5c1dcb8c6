"""The simulated HSR: the basic motion library (``sim.motions``) moving the robot through MuJoCo physics.

The joint paths the library plans are tracked by the joint position servos; objects move only
through contact.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from llmhrc.core import Failure, InvalidArgumentError, MotionResult, Pose
from llmhrc.core.camera import CameraFrame
from llmhrc.core.geometry import mat_to_quat
from llmhrc.core.plan import GRIPPER_COMMANDS, GRIPPER_MAX_WIDTH
from llmhrc.robot.sim import hsr_model, kitchen
from llmhrc.robot.sim.camera import HeadCamera, StereoCamera
from llmhrc.robot.sim.ik import WholeBodyIK
from llmhrc.robot.sim.motions import MAX_MOTION_S, HsrMotions, head_within_limits
from llmhrc.robot.sim.world import World
from llmhrc.robot.targets import Held, Target

CONTROL_DT = 0.01  # servo set-points are updated at 100 Hz
STEPS_PER_TICK = 5  # of the 2 ms physics step
COLLISION_DEPTH = 0.003  # penetration that counts as a collision in follow's check, metres


@dataclass(frozen=True)
class SimConfig:
    """Settings of the simulated robot.

    Attributes:
        speed: fraction of the joint velocity limits used by motions.
        weld_fallback: attach grasped objects with a weld constraint (off: friction only).
        render_hz: rate at which ``on_frame`` callbacks get a camera frame while moving.
        stereo_hz: rate (simulated) at which ``on_stereo`` callbacks get the stereo pair while any listen.
    """

    speed: float = 0.7
    weld_fallback: bool = False
    render_hz: float = 10.0
    stereo_hz: float = 20.0


@dataclass(frozen=True)
class SimSnapshot:
    """The simulation state ``SimHSR.snapshot`` saves (physics, run-time model changes, what is held)."""

    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    time: float
    qacc_warmstart: np.ndarray
    eq_active: np.ndarray
    eq_data: np.ndarray
    forcerange: np.ndarray
    jnt_range: np.ndarray
    jnt_stiffness: np.ndarray
    qpos_spring: np.ndarray
    latches: dict[str, tuple[bool, bool]]
    held: tuple[object, object, object]


class SimHSR(HsrMotions):
    """A simulated Toyota HSR in a randomised kitchen.

    Args:
        spec: the scene; see ``kitchen.generate``.
        config: robot settings.
    """

    control_dt = CONTROL_DT  # the servo period: teleoperation ticks are multiples of it

    def __init__(self, spec: kitchen.SceneSpec, config: SimConfig | None = None) -> None:
        self.config = config or SimConfig()
        self.world = World(spec)
        self.ik = WholeBodyIK(kitchen.BASE_X_MAX)
        self.held: Held | None = None
        self._held_body: int | None = None
        self._grasp_candidate: Target | None = None
        self.stop_event = threading.Event()  # set: hold at the next control step, refuse motions
        self.estopped = False
        self._stop_seen: float | None = None
        self.on_frame: list[Callable[[CameraFrame], None]] = []
        self.on_tick: list[Callable[[], None]] = []
        self._camera: HeadCamera | None = None
        self._render_every = max(1, round(1.0 / (self.config.render_hz * CONTROL_DT)))
        # the stereo pair, rendered only while someone listens (a person in VR)
        self.on_stereo: list[Callable[[np.ndarray, np.ndarray], None]] = []
        self._stereo: StereoCamera | None = None
        self._held_q: np.ndarray | None = None  # where ``step_held`` holds the arm and base
        self._stereo_every = max(1, round(1.0 / (self.config.stereo_hz * CONTROL_DT)))
        self._tick = 0
        self.gaze: np.ndarray | None = None  # world point the head keeps looking at while moving
        self._scratch: mujoco.MjData | None = None  # for follow's collision check
        self.settle(0.3)

    # ------------------------------------------------------------------ state

    @property
    def model(self):
        return self.world.model

    @property
    def data(self):
        return self.world.data

    @property
    def time(self) -> float:
        return float(self.world.data.time)

    def q(self) -> np.ndarray:
        """Current joint values of the IK joints."""
        return self.world.data.qpos[self.world.ik_qadr].copy()

    def end_effector_pose(self) -> Pose:
        s = self.world.data.site("grasp_site")
        return Pose.from_matrix(s.xpos, s.xmat.reshape(3, 3))

    def base_pose(self) -> tuple[float, float, float]:
        return self.world.base_pose()

    def gripper_width(self) -> float:
        return 2.0 * self.world.joint("hand_l_finger")

    def _q_command(self) -> np.ndarray:
        return self.world.data.ctrl[self.world.ik_act].copy()

    def _speed(self) -> float:
        return self.config.speed

    def gripper_target(self) -> float:
        """The finger gap the gripper servo is commanded to (0 while closing on something)."""
        return 2.0 * float(self.world.data.ctrl[self.world.act["gripper"]])

    @property
    def camera(self) -> HeadCamera:
        if self._camera is None:
            self._camera = HeadCamera(self.world.model, instances=self.world.instance_of_geom)
        return self._camera

    def camera_frame(self, *, segmentation: bool = False) -> CameraFrame:
        return self.camera.frame(self.world.data, segmentation=segmentation)

    def stereo_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """The head's stereo pair now: left and right RGB."""
        if self._stereo is None:
            self._stereo = StereoCamera(self.world.model)
        return self._stereo.frames(self.world.data)

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        if self._stereo is not None:
            self._stereo.close()
            self._stereo = None

    # ------------------------------------------------------------------ low level

    def _observe_stop(self) -> None:
        if self._stop_seen is None:
            self._stop_seen = time.perf_counter()
        self._hold_still()

    def emergency_stop(self) -> None:
        """Hold every joint where it is at the next control step and refuse motions until ``reset_stop``.

        (In simulation the brakes are the position servos frozen at the measured joint values.)
        """
        self.estopped = True
        self.stop_event.set()

    def _advance(self) -> None:
        self._held_q = None
        if self.stop_event.is_set() and self._stop_seen is None:
            self._observe_stop()
        if self.gaze is not None:
            self._aim_head(self.gaze)
        self.world.step(STEPS_PER_TICK)
        self._tick += 1
        for cb in self.on_tick:
            cb()
        if self.on_frame and self._tick % self._render_every == 0:
            frame = self.camera_frame()
            for cb in self.on_frame:
                cb(frame)
        self._stream_stereo()

    def _stream_stereo(self) -> None:
        if self.on_stereo and self._tick % self._stereo_every == 0:
            left, right = self.stereo_frames()
            for scb in self.on_stereo:
                scb(left, right)

    def step_held(self, head: tuple[float, float] | None = None) -> None:
        """One control step while a pause holds the robot (``robot.abilities.StepsWhileHeld``).

        The arm and the base hold where they were measured at the first held step (as a real
        robot's controllers hold when its goals are cancelled); the head turns towards ``head``
        (pan, tilt in radians, clipped to its limits) if given; the physics and the stereo pair go
        on, and ``on_tick`` is not called (the pause waits there). A motion the pause interrupted
        goes on along its path at the next ``_advance``.
        """
        if self._held_q is None:
            self._held_q = self.q()
            self._set_arm_targets(self._held_q)
        if head is not None:
            self._command_head(*head_within_limits(*head))
        self.world.step(STEPS_PER_TICK)
        self._tick += 1
        self._stream_stereo()

    def settle(self, seconds: float) -> None:
        for _ in range(round(seconds / CONTROL_DT)):
            self._advance()

    def _set_arm_targets(self, q: np.ndarray) -> None:
        d = self.world.data
        d.ctrl[self.world.ik_act] = q
        d.ctrl[self.world.act["torso_lift"]] = 0.5 * q[3]

    def _holding_ok(self) -> bool:
        if self._held_body is None:
            return True
        touched = self.world.finger_contacts()
        return sum(self._held_body in s for s in touched.values()) >= 1

    def _track(
        self, path: Sequence[np.ndarray], speed: float | None = None, *, check_grasp: bool = True, settle: float = 0.25
    ) -> MotionResult:
        """Drive the servos through joint waypoints; time-parametrised by velocity limits."""
        vmax = self._vmax(speed)
        t0 = self.time
        q_prev = self.world.data.ctrl[self.world.ik_act].copy()
        total = sum(float(np.max(np.abs(b - a) / vmax)) for a, b in zip([q_prev, *path[:-1]], path))
        if total > MAX_MOTION_S:
            return MotionResult.failed(
                Failure.TIMEOUT, f"the motion would take {total:.0f} s (limit {MAX_MOTION_S:.0f} s)"
            )
        lost_for = 0.0
        for q_next in path:
            q_next = np.asarray(q_next, dtype=float)
            dur = max(float(np.max(np.abs(q_next - q_prev) / vmax)), CONTROL_DT)
            n = max(1, int(np.ceil(dur / CONTROL_DT)))
            for k in range(1, n + 1):
                if self.stop_event.is_set():
                    self._observe_stop()
                    return MotionResult.failed(Failure.STOPPED, "stopped on request", self.time - t0)
                s = k / n
                s = s * s * (3 - 2 * s) if len(path) == 1 else s
                self._set_arm_targets(q_prev + (q_next - q_prev) * s)
                self._advance()
                if check_grasp and not self._holding_ok():
                    lost_for += CONTROL_DT
                    if lost_for > 0.15:
                        name = self.held.name if self.held else "object"
                        self._release_tracking()
                        self._hold_still()
                        return MotionResult.failed(
                            Failure.GRASP_LOST, f"{name} slipped out of the gripper", self.time - t0
                        )
                else:
                    lost_for = 0.0
            q_prev = q_next
        self.settle(settle)
        return MotionResult.success(duration=self.time - t0)

    def _hold_still(self) -> None:
        self._set_arm_targets(self.q())

    def _release_tracking(self) -> None:
        self.held = None
        self._held_body = None

    # ------------------------------------------------------------------ teleoperation and trajectories

    def _servo_to(self, q_cmd: np.ndarray, dq: np.ndarray, duration: float) -> None:
        n = max(1, round(duration / CONTROL_DT))
        for i in range(1, n + 1):
            self._set_arm_targets(q_cmd + dq * (i / n))
            self._advance()

    def _play(self, path: Sequence[np.ndarray], durations: Sequence[float]) -> MotionResult | None:
        q_prev = self._q_command()
        for q_next, dur in zip(path, durations):
            n = int(np.ceil(dur / CONTROL_DT - 1e-6))
            if n == 0:
                self._set_arm_targets(q_next)
            for i in range(1, n + 1):
                if self.stop_event.is_set():
                    self._observe_stop()
                    return MotionResult.failed(Failure.STOPPED, "stopped on request")
                self._set_arm_targets(q_prev + (q_next - q_prev) * (i / n))
                self._advance()
            q_prev = q_next
        return None

    def _blocked_by(self) -> list[str]:
        return self.world.robot_contacts({self._held_body} if self._held_body is not None else set())

    def _preshape_gripper(self, width: float) -> None:
        self.world.data.ctrl[self.world.act["gripper"]] = width / 2.0

    def _camera_height(self) -> float:
        return float(self.world.data.cam_xpos[self.model.camera("head_rgbd").id][2])

    def _move_head(self, pan: float, tilt: float) -> MotionResult:
        w = self.world
        w.data.ctrl[w.act["head_pan"]] = pan
        w.data.ctrl[w.act["head_tilt"]] = tilt
        self.settle(0.6)
        return MotionResult.success()

    def _command_head(self, pan: float, tilt: float) -> None:
        w = self.world
        w.data.ctrl[w.act["head_pan"]] = pan
        w.data.ctrl[w.act["head_tilt"]] = tilt

    def set_gripper(self, command: str | float) -> None:
        """Start opening or closing the gripper without waiting (for teleoperation).

        ``gripper_control`` is the blocking call that waits for the fingers and reports a grasp.
        """
        if isinstance(command, str) and command not in GRIPPER_COMMANDS:
            raise InvalidArgumentError(f"set_gripper({command!r}): use one of {', '.join(GRIPPER_COMMANDS)} or a width")
        w = self.world
        act = w.act["gripper"]
        force = 8.0 if command == "close_low" else 25.0
        w.model.actuator_forcerange[act] = (-force, force)
        if command == "open":
            self._set_weld(None)
            self._release_tracking()
            self._grasp_candidate = None
            w.data.ctrl[act] = hsr_model.FINGER_MAX
        elif isinstance(command, str):
            w.data.ctrl[act] = 0.0
        else:
            w.data.ctrl[act] = float(np.clip(command, 0.0, GRIPPER_MAX_WIDTH)) / 2.0

    def _movable_parts(self, target: str | None) -> set[int]:
        """Body ids of the parts a motion aimed at ``target`` may push: an appliance's door and knob."""
        if not target:
            return set()
        base = target.removesuffix("_handle").removesuffix("_knob")
        m = self.world.model
        out = set()
        for name in (f"{base}_door", f"{base}_knob", base if base in self.world.spec.objects else ""):
            if name and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0:
                out.add(m.body(name).id)
        return out

    def _path_collision(self, path: Sequence[np.ndarray], target: str | None) -> tuple[int, list[str]] | None:
        """First joint waypoint (index, "robot part would hit body" texts) where the robot penetrates the scene.

        Kinematic only, on a scratch copy of the state; contacts the robot already has are ignored, and
        so are the fingers' (force-limited, they stop on what they touch; their opening changes on the way).
        """
        allowed = self._movable_parts(target)
        if self._held_body is not None:
            allowed.add(self._held_body)
        w = self.world
        m = w.model
        if self._scratch is None:
            self._scratch = mujoco.MjData(m)
        d = self._scratch
        d.qpos[:] = w.data.qpos
        torso = w.qadr["torso_lift"]

        def hits() -> set[tuple[int, int]]:
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            out = set()
            for c in d.contact[: d.ncon]:
                if c.dist > -COLLISION_DEPTH:
                    continue
                b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
                for g, b, ob in ((c.geom1, b1, b2), (c.geom2, b2, b1)):
                    mine = b in w.robot_bodies and g not in w.finger_geoms
                    if mine and ob not in w.robot_bodies and ob != 0 and ob not in allowed:
                        out.add((int(g), ob))
            return out

        already = hits()
        for i, q in enumerate(path):
            d.qpos[w.ik_qadr] = q
            d.qpos[torso] = 0.5 * q[3]
            new = hits() - already
            if new:
                parts = {f"{m.body(int(m.geom_bodyid[g])).name} would hit {m.body(ob).name}" for g, ob in new}
                return i, sorted(parts)
        return None

    def snapshot(self) -> SimSnapshot:
        """The whole simulation state, to go back to with ``restore`` (e.g. to retry a step)."""
        w = self.world
        m, d = w.model, w.data
        return SimSnapshot(
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
            act=d.act.copy(),
            ctrl=d.ctrl.copy(),
            time=float(d.time),
            qacc_warmstart=d.qacc_warmstart.copy(),
            eq_active=d.eq_active.copy(),
            eq_data=m.eq_data.copy(),
            forcerange=m.actuator_forcerange.copy(),
            jnt_range=m.jnt_range.copy(),
            jnt_stiffness=m.jnt_stiffness.copy(),
            qpos_spring=m.qpos_spring.copy(),
            latches={k: (v.latched, v.popped) for k, v in w.latches.items()},
            held=(self.held, self._held_body, self._grasp_candidate),
        )

    def restore(self, snap: SimSnapshot) -> None:
        """Put the simulation back to a ``snapshot``."""
        w = self.world
        m, d = w.model, w.data
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = snap.qpos, snap.qvel, snap.act, snap.ctrl
        d.time = snap.time
        d.qacc_warmstart[:] = snap.qacc_warmstart
        d.eq_active[:] = snap.eq_active
        m.eq_data[:] = snap.eq_data
        m.actuator_forcerange[:] = snap.forcerange
        m.jnt_range[:] = snap.jnt_range
        m.jnt_stiffness[:] = snap.jnt_stiffness
        m.qpos_spring[:] = snap.qpos_spring
        for k, (latched, popped) in snap.latches.items():
            w.latches[k].latched, w.latches[k].popped = latched, popped
        self.held, self._held_body, self._grasp_candidate = snap.held
        mujoco.mj_forward(m, d)

    def gripper_control(self, command: str | float) -> MotionResult:
        """``open``, ``close`` (25 N), ``close_low`` (8 N, for fragile things) or a width in metres."""
        if self.stop_event.is_set():
            self._observe_stop()
            return MotionResult.failed(Failure.STOPPED, "the robot is stopped: reset the stop first")
        w = self.world
        m = w.model
        act = w.act["gripper"]
        if isinstance(command, str):
            if command not in GRIPPER_COMMANDS:
                raise InvalidArgumentError(
                    f"gripper_control({command!r}): use one of {', '.join(GRIPPER_COMMANDS)} "
                    f"or a width in metres (0 to {GRIPPER_MAX_WIDTH:g})"
                )
        elif not 0.0 <= float(command) <= GRIPPER_MAX_WIDTH:
            raise InvalidArgumentError(
                f"gripper_control({command}): width must be between 0 and {GRIPPER_MAX_WIDTH:g} m"
            )
        t0 = self.time
        force = 8.0 if command == "close_low" else 25.0
        m.actuator_forcerange[act] = (-force, force)
        if command == "open":
            self._set_weld(None)
            w.data.ctrl[act] = hsr_model.FINGER_MAX
            self.settle(0.5)
            self._release_tracking()
            self._grasp_candidate = None
            return MotionResult.success("open", self.time - t0)
        target = 0.0 if isinstance(command, str) else float(command) / 2.0
        w.data.ctrl[act] = target
        self.settle(0.6)
        touched = w.finger_contacts()
        both = set.intersection(*touched.values()) if touched else set()
        if isinstance(command, str) and not both:
            if self.gripper_width() < 0.004:
                return MotionResult.failed(Failure.GRASP_MISSED, "gripper closed on nothing", self.time - t0)
            return MotionResult.success(f"closed to {self.gripper_width() * 1000:.0f} mm", self.time - t0)
        if both:
            body = next(iter(both))
            name = m.body(body).name
            if self.config.weld_fallback:
                self._set_weld(name)
            if name in w.spec.objects:
                cand = self._grasp_candidate
                site_z = self.end_effector_pose().p[2]
                bottom = float(w.body_pos(name)[2])
                self.held = Held(name, w.spec.objects[name].cls, float(site_z - bottom))
                self._held_body = body
                if cand is not None and cand.obj is not None and cand.obj.name != name:
                    detail = f"holding {name} (aimed at {cand.obj.name})"
                else:
                    detail = f"holding {name}"
                return MotionResult.success(detail, self.time - t0)
            return MotionResult.success(f"gripping {name}", self.time - t0)
        return MotionResult.success(f"width {self.gripper_width() * 1000:.0f} mm", self.time - t0)

    def _set_weld(self, body: str | None) -> None:
        """The weld fallback: hold ``body`` rigidly in the hand (None releases every weld)."""
        m, d = self.world.model, self.world.data
        for i in range(m.neq):
            if m.eq(i).name.startswith("grip_"):
                d.eq_active[i] = 0
        if body is None:
            return
        i = m.eq(f"grip_{body}").id
        palm, obj = d.body("hand_palm_link"), d.body(body)
        rp = palm.xmat.reshape(3, 3)
        ro = obj.xmat.reshape(3, 3)
        m.eq_data[i, 0:3] = 0.0
        m.eq_data[i, 3:6] = rp.T @ (obj.xpos - palm.xpos)
        m.eq_data[i, 6:10] = mat_to_quat(rp.T @ ro)
        m.eq_data[i, 10] = 1.0
        d.eq_active[i] = 1

    def _aim_head(self, p: np.ndarray) -> None:
        """Start turning the head towards ``p`` (clipped to its limits) without waiting."""
        self._command_head(*head_within_limits(*self._head_angles(p)))
