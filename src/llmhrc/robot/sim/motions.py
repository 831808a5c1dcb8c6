"""The HSR's basic motion library, planned on its own kinematic model whatever drives the joints.

Every motion is planned as Cartesian waypoints for the grasp site, solved by the whole-body IK
(base x, y, yaw + lift + arm) and timed by the joint velocity limits. How the joint path is
carried out is the backend's: the simulator tracks it with MuJoCo's servos (``sim.robot.SimHSR``),
a real robot with its controllers over ROS 2 (``robot.ros2.Ros2Robot``). A backend implements the
hooks at the top of ``HsrMotions``.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Sequence
from typing import Self

import numpy as np

from llmhrc.core import Failure, InvalidArgumentError, MotionResult, Pose, Scene
from llmhrc.core.catalog import APPLIANCES, HANDLE_DEPTH, TABLE_HEIGHT, Kind, kind_of
from llmhrc.core.geometry import axis_angle, rot_z, rotation_angle
from llmhrc.core.plan import GRIPPER_MAX_WIDTH
from llmhrc.robot.abilities import ServoStep
from llmhrc.robot.base import PoseTrajectoryLike
from llmhrc.robot.sim import hsr_model, kitchen
from llmhrc.robot.sim.ik import WholeBodyIK
from llmhrc.robot.targets import PLACE_CLEARANCE, Held, Target, facing, hand_rotation, resolve

WORKSPACE = ((-3.0, 3.0), (-3.0, 3.0), (0.05, 1.45))  # grasp-site limits, metres
MAX_MOTION_S = 60.0  # robot seconds one motion may take before it is refused as a timeout
SERVO_BASE_COST = 0.02  # teleoperation: the whole-body IK moves the base readily
KNOB_PREGRASP_WIDTH = 0.06  # metres between the fingers when approaching a knob
HELD_OVER_APPLIANCE = 0.03  # metres between what is carried and an appliance's top as the base drives up
SERVO_IK_ITERS = 10  # IK iterations per teleoperation step (the target is at most a step away)
SERVO_POSTURE_SCALE = 0.02  # the arm's posture weight while teleoperated, relative to planned motions
FOLLOW_BASE_COST = 0.02
FOLLOW_START_TOLERANCE = 0.05  # a trajectory must start this close to the hand, metres
GRIPPER_EVENT_STEP = 0.01  # a commanded gripper width this far from the current command is a gripper event
VIEW_STEP_MAX = 0.5  # metres the base may step sideways for a second look
# an object grasped this far past the table's front edge and at most this high over the table is
# taken, or set down, with the hand pitched down (``_reach_axis``); nothing standing on the table
# itself is that far (kitchen.generate: at most 0.24 m), a plate's or a cavity's contents are
FAR_REACH = 0.25
LOW_REACH = 0.08
REACH_PITCH = np.radians(15.0)
CLOSE_SWEEP_MARGIN = 0.45  # radians: close_move starts its sweep this much wider than the door is seen


class HsrMotions:
    """The basic motion library of the HSR over abstract joint-level hooks (see the module)."""

    # set by the backend's __init__
    ik: WholeBodyIK
    held: Held | None
    gaze: np.ndarray | None
    stop_event: threading.Event
    estopped: bool
    _stop_seen: float | None  # time.perf_counter() when the robot was seen to hold after a stop
    _grasp_candidate: Target | None

    # ------------------------------------------------------------------ lifecycle and stopping

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stop_observed_at(self) -> float | None:
        """``time.perf_counter()`` of the control step that first saw ``stop_event`` (None: not yet)."""
        return self._stop_seen

    def reset_stop(self) -> None:
        """Accept motions again after a stop or an emergency stop."""
        self.estopped = False
        self._stop_seen = None
        self.stop_event.clear()

    # ------------------------------------------------------------------ hooks a backend implements

    @property
    def time(self) -> float:
        raise NotImplementedError

    def _speed(self) -> float:
        """The fraction of the joint velocity limits motions use."""
        raise NotImplementedError

    def q(self) -> np.ndarray:
        """The measured values of the IK joints (``hsr_model.IK_JOINTS``)."""
        raise NotImplementedError

    def _q_command(self) -> np.ndarray:
        """The IK joints' values the controllers are driving to now."""
        raise NotImplementedError

    def end_effector_pose(self) -> Pose:
        raise NotImplementedError

    def base_pose(self) -> tuple[float, float, float]:
        raise NotImplementedError

    def settle(self, seconds: float) -> None:
        raise NotImplementedError

    def gripper_control(self, command: str | float) -> MotionResult:
        raise NotImplementedError

    def gripper_target(self) -> float:
        raise NotImplementedError

    def _track(
        self, path: Sequence[np.ndarray], speed: float | None = None, *, check_grasp: bool = True, settle: float = 0.25
    ) -> MotionResult:
        """Drive the joints through waypoints, timed by the velocity limits, then let them settle."""
        raise NotImplementedError

    def _play(self, path: Sequence[np.ndarray], durations: Sequence[float]) -> MotionResult | None:
        """Drive the joints through waypoints, each reached ``durations[i]`` after the one before
        (``follow``); a failed MotionResult when stopped, None when played."""
        raise NotImplementedError

    def _servo_to(self, q_cmd: np.ndarray, dq: np.ndarray, duration: float) -> None:
        """One teleoperation step: move the joint targets from ``q_cmd`` by ``dq`` over ``duration``."""
        raise NotImplementedError

    def _hold_still(self) -> None:
        raise NotImplementedError

    def _blocked_by(self) -> list[str]:
        """What the robot is touching that stops it (names; empty where the backend cannot tell)."""
        raise NotImplementedError

    def _path_collision(self, path: Sequence[np.ndarray], target: str | None) -> tuple[int, list[str]] | None:
        """First waypoint (index, "part would hit body" texts) at which the robot would enter the scene,
        the parts of ``target`` and what is held excepted; None where it is clear or cannot be told."""
        raise NotImplementedError

    def _preshape_gripper(self, width: float) -> None:
        """Open the fingers to ``width`` without waiting."""
        raise NotImplementedError

    def _camera_height(self) -> float:
        """The head camera's height over the floor now, metres."""
        raise NotImplementedError

    def _move_head(self, pan: float, tilt: float) -> MotionResult:
        """Turn the head to ``pan``/``tilt`` (within limits) and wait until it is there."""
        raise NotImplementedError

    def _command_head(self, pan: float, tilt: float) -> None:
        """Start turning the head to ``pan``/``tilt`` (within limits); do not wait."""
        raise NotImplementedError

    # ------------------------------------------------------------------ planning

    def _plan_cartesian(
        self,
        poses: Sequence[Pose],
        *,
        base_cost: float | None = None,
        base_hint: np.ndarray | None = None,
        step: float = 0.02,
        rot_step: float = 0.08,
    ) -> tuple[list[np.ndarray] | None, str]:
        """IK for a polyline of grasp-site poses, densified; (None, reason) when unreachable."""
        if base_cost is not None:
            self.ik.posture.cost[:3] = [base_cost, base_cost, base_cost * 0.5]
        else:
            self.ik.posture.cost[:3] = [0.05, 0.05, 0.025]
        q = self.q()
        base0 = q[:3].copy()
        prev = self.end_effector_pose()
        waypoints: list[Pose] = []
        for goal in poses:
            p = goal.p
            for axis, (lo, hi) in enumerate(WORKSPACE):
                if not lo <= p[axis] <= hi:
                    return None, f"target {np.round(p, 3).tolist()} is outside the workspace"
            dist = float(np.linalg.norm(goal.p - prev.p))
            ang = rotation_angle(prev.rotation, goal.rotation)
            n = max(1, int(np.ceil(max(dist / step, ang / rot_step))))
            waypoints += [_interpolate(prev, goal, k / n) for k in range(1, n + 1)]
            prev = goal
        out: list[np.ndarray] = []
        for i, wp in enumerate(waypoints):
            bt = None
            if base_hint is not None:
                f = min(1.0, 1.5 * (i + 1) / len(waypoints))
                bt = base0 + (base_hint - base0) * f
            sol = self.ik.solve(wp, q, base_target=bt)
            if not sol.converged():
                sol = self.ik.solve(wp, sol.q, base_target=bt, max_iters=120)
            if not sol.converged(0.008, 0.08):
                return None, (
                    f"no joint solution reaches {np.round(wp.p, 3).tolist()} "
                    f"(off by {sol.position_error * 1000:.0f} mm, "
                    f"{np.degrees(sol.orientation_error):.0f} deg)"
                )
            q = sol.q
            out.append(q)
        return out, ""

    def _base_hint(self, target: Pose, approach: np.ndarray) -> np.ndarray:
        """A comfortable base pose for reaching ``target``: facing it, arm's length away."""
        a = np.array([approach[0], approach[1], 0.0])
        a /= np.linalg.norm(a)
        left = np.array([-a[1], a[0], 0.0])
        xy = target.p - a * 0.56 - left * 0.078
        x = min(xy[0], kitchen.BASE_X_MAX)
        yaw = float(np.arctan2(a[1], a[0]))
        cur = self.q()[2]
        yaw = cur + (yaw - cur + np.pi) % (2 * np.pi) - np.pi
        return np.array([x, xy[1], yaw])

    def _execute_poses(
        self,
        poses: Sequence[Pose],
        *,
        base_cost: float | None = None,
        base_hint: np.ndarray | None = None,
        speed: float | None = None,
        check_grasp: bool = True,
        what: str = "target",
    ) -> MotionResult:
        path, why = self._plan_cartesian(poses, base_cost=base_cost, base_hint=base_hint)
        if path is None:
            return MotionResult.failed(Failure.UNREACHABLE, f"{what}: {why}")
        res = self._track(path, speed, check_grasp=check_grasp)
        if not res.ok:
            return res
        err = float(np.linalg.norm(self.end_effector_pose().p - poses[-1].p))
        if err > 0.03:
            hits = self._blocked_by()
            if hits:
                return MotionResult.failed(
                    Failure.COLLISION, f"{what}: blocked by {', '.join(hits)} ({err * 1000:.0f} mm short)", res.duration
                )
            return MotionResult.failed(Failure.TIMEOUT, f"{what}: stopped {err * 1000:.0f} mm short", res.duration)
        return res

    def _approach(self, pose: Pose) -> np.ndarray:
        """The hand's approach axis projected on the floor (the base's heading if it points down)."""
        a = pose.rotation[:, 2].copy()
        a[2] = 0.0
        if np.linalg.norm(a) < 1e-6:
            a = facing(self.base_pose()[2])
        return a / np.linalg.norm(a)

    def _retreat_poses(self, back: float = 0.08, up: float = 0.03) -> list[Pose]:
        cur = self.end_effector_pose()
        a = self._approach(cur)
        return [Pose.from_matrix(cur.p - a * back + np.array([0, 0, up]), cur.rotation)]

    def commanded_pose(self) -> Pose:
        """The grasp-site pose the joint controllers are driving to (the measured one lags it a little)."""
        return self.ik.forward(self._q_command())

    def servo(self, pose: Pose, duration: float, *, base_cost: float = SERVO_BASE_COST) -> ServoStep:
        """One teleoperation step: move the grasp site towards ``pose`` for ``duration`` seconds.

        The pose is clipped to the workspace, solved by the whole-body IK from the current joint
        targets (joint limits hold there) and the step is shortened to the joint velocity limits,
        so a pose too far away or out of reach is approached, never jumped to. The returned
        ``ServoStep.pose`` is what the new joint targets reach: re-anchor the command to it.
        """
        if not (np.isfinite(duration) and 0.0 < duration <= 1.0):
            raise InvalidArgumentError(f"servo: step duration {duration} s must be in (0, 1]")
        lo, hi = np.array([w[0] for w in WORKSPACE]), np.array([w[1] for w in WORKSPACE])
        p = np.clip(pose.p, lo, hi)
        clipped = bool(np.any(p != pose.p))
        target = Pose.from_matrix(p, pose.rotation)
        saved = self.ik.posture.cost.copy()
        self.ik.posture.cost[:3] = [base_cost, base_cost, base_cost * 0.5]
        # the smallest joint motion that moves the hand: the posture pulls towards where the joints
        # are, not the IK's home posture. A pull home would reconfigure the arm (the velocity-limited
        # step of that leaves the commanded pose) and, with the hand held still, drift the body in
        # the null space: the base crept 4 cm and the wrist turned 6 degrees in 12 s of holding
        self.ik.posture.cost[3:] *= SERVO_POSTURE_SCALE
        q_cmd = self._q_command()
        try:
            sol = self.ik.solve(target, q_cmd, arm_posture=q_cmd[3:], max_iters=SERVO_IK_ITERS)
        finally:
            self.ik.posture.cost[:] = saved
        dq = sol.q - q_cmd
        vmax = self._vmax(None) * duration
        scale = float(np.max(np.abs(dq) / vmax))
        if scale > 1.0:
            dq /= scale
        self._servo_to(q_cmd, dq, duration)
        return ServoStep(self.ik.forward(q_cmd + dq), sol.converged(0.01, 0.1) and not clipped, scale > 1.0, clipped)

    def _vmax(self, speed: float | None) -> np.ndarray:
        speed = speed or self._speed()
        return np.array([hsr_model.JOINTS[n].velocity for n in hsr_model.IK_JOINTS]) * speed

    def follow(
        self, trajectory: PoseTrajectoryLike, target: str | None = None, *, base_cost: float = FOLLOW_BASE_COST
    ) -> MotionResult:
        """Follow a grasp-site trajectory: times (n,), positions (n, 3), quaternions (n, 4) w-x-y-z, gripper (n,).

        Refused before anything moves when a pose is outside the workspace, has no joint solution,
        or would put the robot into the scene (a kinematic collision check along the joint path).
        ``target`` names what the motion manipulates (e.g. ``oven_handle``): its moving parts may be
        touched. Gripper widths are commanded widths (0: grasp, ``GRIPPER_MAX_WIDTH``: open), played as
        ``gripper_control`` calls where they change; timing follows ``times``, slowed where the joint
        velocity limits need it.
        """
        try:
            times, pos, quat, grip = _trajectory_arrays(trajectory)
        except ValueError as e:
            return MotionResult.failed(Failure.UNREACHABLE, f"follow: {e}")
        if float(times[-1] - times[0]) > MAX_MOTION_S:
            return MotionResult.failed(
                Failure.TIMEOUT, f"follow: the trajectory lasts over {MAX_MOTION_S:.0f} s; nothing moved"
            )
        cur = self.end_effector_pose()
        gap = float(np.linalg.norm(pos[0] - cur.p))
        if gap > FOLLOW_START_TOLERANCE:
            return MotionResult.failed(
                Failure.UNREACHABLE,
                f"follow: the trajectory starts {gap * 1000:.0f} mm from the hand; "
                "roll it out from end_effector_pose() (nothing moved)",
            )
        for i, p in enumerate(pos):
            for axis, (lo, hi) in enumerate(WORKSPACE):
                if not lo <= p[axis] <= hi:
                    return MotionResult.failed(
                        Failure.UNREACHABLE,
                        f"follow: the pose at t={times[i]:.2f} s, {np.round(p, 3).tolist()}, is outside the workspace "
                        f"({'xyz'[axis]} must be {lo:g} to {hi:g} m); nothing moved",
                    )
        self.ik.posture.cost[:3] = [base_cost, base_cost, base_cost * 0.5]
        q = self._q_command()
        path: list[np.ndarray] = []
        for i in range(len(times)):
            goal = Pose(tuple(pos[i]), tuple(quat[i]))  # type: ignore[arg-type]
            sol = self.ik.solve(goal, q)
            if not sol.converged():
                sol = self.ik.solve(goal, sol.q, max_iters=120)
            if not sol.converged(0.008, 0.08):
                return MotionResult.failed(
                    Failure.UNREACHABLE,
                    f"follow: no joint solution reaches the pose at t={times[i]:.2f} s, {np.round(pos[i], 3).tolist()} "
                    f"(off by {sol.position_error * 1000:.0f} mm, {np.degrees(sol.orientation_error):.0f} deg); "
                    "nothing moved",
                )
            q = sol.q
            path.append(q)
        hit = self._path_collision(path, target)
        if hit is not None:
            i, names = hit
            return MotionResult.failed(
                Failure.COLLISION,
                f"follow: at t={times[i]:.2f} s the robot's {', '.join(names)}; nothing moved",
            )
        events = _gripper_events(grip, self.gripper_target())
        self.gaze = pos[-1]
        t0 = self.time
        vmax = self._vmax(None)
        q_prev = self._q_command()
        durations = []
        for i, q_next in enumerate(path):
            dt = float(times[i] - times[i - 1]) if i else 0.0
            durations.append(max(dt, float(np.max(np.abs(q_next - q_prev) / vmax))))
            q_prev = q_next
        cuts = [0, *sorted(i for i in events if i > 0), len(path)]
        for a, b in itertools.pairwise(cuts):
            if a in events:
                res = self.gripper_control(events[a])
                if not res.ok:
                    why = f"follow: at t={times[a]:.2f} s: {res.detail}"
                    return MotionResult.failed(res.failure or Failure.GRASP_MISSED, why, self.time - t0)
            stopped = self._play(path[a:b], durations[a:b])
            if stopped is not None:
                return MotionResult(False, stopped.failure, stopped.detail, self.time - t0)
        self.settle(0.25)
        err = float(np.linalg.norm(self.end_effector_pose().p - pos[-1]))
        if err > 0.03:
            hits = self._blocked_by()
            why = f"blocked by {', '.join(hits)}" if hits else "could not keep up"
            return MotionResult.failed(
                Failure.COLLISION if hits else Failure.TIMEOUT,
                f"follow: {why} ({err * 1000:.0f} mm short of the end)",
                self.time - t0,
            )
        return MotionResult.success(f"followed {len(times)} poses", self.time - t0)

    def move_to_position(self, target: Pose | str, scene: Scene | None = None) -> MotionResult:
        """Move the grasp site to a pose, an object (``apple``), ``X_above``, ``X_inside`` or ``init``."""
        if isinstance(target, str) and target == "init":
            return self.go_home()
        if isinstance(target, Pose):
            tgt = Target(target, target.rotation[:, 2], 0.08, None)
        else:
            if scene is None:
                raise InvalidArgumentError(f"move_to_position({target!r}) needs a scene to resolve the name")
            tgt = resolve(target, scene, held=self.held, workspace_yaw=kitchen.TABLE_YAW)
            if tgt.obj is not None and target == tgt.obj.name:
                tgt = self._pitched_if_far_and_low(tgt)
        what = target if isinstance(target, str) else "pose"
        goal = tgt.pose
        pre = Pose(tuple(goal.p - tgt.approach * tgt.approach_distance), goal.quaternion)  # type: ignore[arg-type]
        hint = self._base_hint(goal, tgt.approach)
        if tgt.obj is not None and kind_of(tgt.obj.cls) is Kind.KNOB and self.gripper_target() > KNOB_PREGRASP_WIDTH:
            # fully open fingers would land on the door beside a narrow control panel
            self._preshape_gripper(KNOB_PREGRASP_WIDTH)
        self.gaze = goal.p
        t0 = self.time
        retreat = self._retreat_poses(back=0.06, up=0.0)
        res = self._execute_poses(retreat, base_cost=0.5, what=f"{what} (retreat)")
        if not res.ok and res.failure is not Failure.TIMEOUT:
            return res
        # lift clear of the clutter (with what is held) before travelling, come down in front of the goal
        cur = self.end_effector_pose()
        clear_z = max(cur.p[2], pre.p[2]) + 0.03
        if self.held is not None and scene is not None:
            clear_z = max(clear_z, self._clutter_top(scene) + self.held.grasp_height + 0.03)
        if self.held is not None and tgt.obj is not None and kind_of(tgt.obj.cls) is Kind.APPLIANCE:
            # the base's last leg brings the arm up to the appliance as it is held: what is carried
            # rides over the appliance's front edge, then comes down in front of the opening
            # (level with its top, an apple caught the microwave's edge: warm_up_apple seed 22)
            top = float(tgt.obj.p[2]) + APPLIANCES[tgt.obj.cls].height
            clear_z = max(clear_z, top + self.held.grasp_height + HELD_OVER_APPLIANCE)
        if np.linalg.norm(hint[:2] - self.q()[:2]) > 0.25:
            if self.held is not None:  # what is held rides over open doors while the base drives
                res = self._execute_poses(
                    [Pose((cur.p[0], cur.p[1], clear_z), cur.quaternion)], base_cost=0.5, what=f"{what} (lift)"
                )
                if not res.ok:
                    return res
            res = self._drive_base(hint)
            if not res.ok:
                return res
            cur = self.end_effector_pose()
            clear_z = max(clear_z, cur.p[2])
        up = Pose((cur.p[0], cur.p[1], clear_z), cur.quaternion)
        over = Pose((pre.p[0], pre.p[1], clear_z), goal.quaternion)
        res = self._execute_poses([up, over, pre, goal], base_hint=hint, what=what)
        if res.ok and tgt.obj is not None:
            self._grasp_candidate = tgt
        return MotionResult(res.ok, res.failure, res.detail, self.time - t0)

    def _pitched_if_far_and_low(self, tgt: Target) -> Target:
        """The grasp of an object far across the table and low (on a plate at the back, on a
        microwave's cavity floor), with the hand pitched down ``REACH_PITCH`` (``_reach_axis``)."""
        a = _reach_axis(tgt.pose.p, tgt.approach)
        if a is tgt.approach:
            return tgt
        return Target(Pose.from_matrix(tgt.pose.p, hand_rotation(a)), a, tgt.approach_distance, tgt.obj)

    def reach_base(self, target: str, scene: Scene) -> tuple[float, float, float]:
        """Where the base will stand to reach ``target`` (Algorithm 2's triangle starts there)."""
        tgt = resolve(target, scene, held=self.held, workspace_yaw=kitchen.TABLE_YAW)
        x, y, yaw = self._base_hint(tgt.pose, tgt.approach)
        return float(x), float(y), float(yaw)

    def table_area(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x_min, x_max), (y_min, y_max)) of the table where things may be set down within reach."""
        x0 = kitchen.TABLE_FRONT_X + 0.10
        return (x0, x0 + 0.16), (-kitchen.TABLE_HALF_LENGTH + 0.12, kitchen.TABLE_HALF_LENGTH - 0.12)

    def hold(self) -> None:
        """Hold every joint where it is now."""
        self._hold_still()

    def table_place_pose(self, x: float, y: float) -> Pose:
        """The grasp-site pose that sets what is held down on the table at (x, y), approached from the front."""
        height = self.held.grasp_height if self.held is not None else 0.04
        p = np.array([x, y, TABLE_HEIGHT + PLACE_CLEARANCE + height])
        return Pose.from_matrix(p, hand_rotation(_reach_axis(p, facing(kitchen.TABLE_YAW))))

    def handover_pose(self) -> Pose:
        """The grasp-site pose that holds what is in the hand out to the person (``person``)."""
        return Pose.from_matrix(np.asarray(kitchen.HANDOVER_POINT, float), hand_rotation(facing(kitchen.TABLE_YAW)))

    def _clutter_top(self, scene: Scene) -> float:
        """Highest top of the free objects on the table, except the one held."""
        tops = [
            o.position[2] + o.size[2] / 2
            for o in scene.objects
            if kind_of(o.cls) in (Kind.GRASPABLE, Kind.CONTAINER) and (self.held is None or o.name != self.held.name)
        ]
        return max(tops, default=TABLE_HEIGHT)

    def _drive_base(self, base: np.ndarray) -> MotionResult:
        """Drive the base to (x, y, yaw) with the arm held as it is: back off, across, then in.

        Travelling along the table at the standoff line keeps the hand clear of open doors.
        """
        q = self.q()
        legs = []
        if abs(base[1] - q[1]) > 0.25 and q[0] > kitchen.STANDOFF_X:
            legs.append(np.r_[kitchen.STANDOFF_X, q[1:3], q[3:]])
        legs.append(np.r_[min(q[0], kitchen.STANDOFF_X), base[1:3], q[3:]])
        legs.append(np.r_[base, q[3:]])
        return self._track(legs)

    def go_home(self) -> MotionResult:
        """``init``: back away, park the base at the standoff line and fold the arm."""
        t0 = self.time
        res = self._execute_poses(self._retreat_poses(), what="init (retreat)", base_cost=0.5)
        if not res.ok and res.failure is not Failure.TIMEOUT:
            return res
        q = self.q()
        home = q.copy()
        home[0] = min(q[0], kitchen.STANDOFF_X)
        for i, n in enumerate(hsr_model.IK_JOINTS[3:], start=3):
            home[i] = hsr_model.HOME[n]
        if self.held is not None:  # raise the lift so what is held clears the table
            need = TABLE_HEIGHT + 0.04 + self.held.grasp_height - self.ik.forward(home).p[2]
            home[3] = float(np.clip(home[3] + max(0.0, need), 0.0, hsr_model.JOINTS["arm_lift"].upper))
        res = self._track([home])
        if not res.ok:
            return res
        return MotionResult.success("home", self.time - t0)

    def base_cycle_move(self, radius: float, angle: float = 90.0) -> MotionResult:
        """Swing the gripped handle on a circle about a vertical axis ``radius`` away.

        A positive ``angle`` (degrees) has the hinge on the left of the hand, as seen by
        the robot, and swings the handle towards the robot: a door with a vertical axis
        opens. ``radius`` is measured along the door; the axis lies ``HANDLE_DEPTH`` behind
        the handle. The base moves on the circle with the hand (whole-body IK, low base cost).
        """
        if not 0.05 <= radius <= 1.0:
            raise InvalidArgumentError(f"base_cycle_move: radius {radius} m is not a door's (0.05 to 1.0 m)")
        if not 1.0 <= abs(angle) <= 120.0:
            raise InvalidArgumentError(f"base_cycle_move: angle {angle} deg must be between 1 and 120 in size")
        cur = self.end_effector_pose()
        self.gaze = cur.p
        a = self._approach(cur)
        left = np.array([-a[1], a[0], 0.0])
        side = 1.0 if angle > 0 else -1.0
        center = cur.p + side * radius * left + HANDLE_DEPTH * a
        poses = []
        n = max(2, int(abs(angle) / 3.0))
        for k in range(1, n + 1):
            r = rot_z(-side * np.radians(abs(angle)) * k / n)
            poses.append(Pose.from_matrix(center + r @ (cur.p - center), r @ cur.rotation))
        return self._execute_poses(poses, base_cost=0.005, speed=0.35, check_grasp=False, what="base_cycle_move")

    def close_move(self, obj: str, scene: Scene | None = None) -> MotionResult:
        """Push a vertical-axis door shut from its outer face; the sweep follows the door's size."""
        if scene is None:
            raise InvalidArgumentError(f"close_move({obj!r}) needs a scene")
        o = scene.get(obj)
        try:
            kind = kind_of(o.cls)
        except KeyError:
            kind = None
        if kind is not Kind.APPLIANCE:
            raise InvalidArgumentError(f"close_move({obj!r}): {obj} has no door; name an appliance")
        g = APPLIANCES[o.cls]
        if g.hinge != "left":
            return MotionResult.failed(
                Failure.UNREACHABLE,
                f"close_move closes doors with a vertical axis; the {o.cls}'s door is hinged at the bottom",
            )
        handle = scene.get(f"{obj}_handle")
        self.gaze = handle.p
        rz = rot_z(o.yaw)
        hinge = np.array([0.0, g.width / 2.0, 0.0])
        h_local = rz.T @ (handle.p - o.p)
        v = h_local[:2] - hinge[:2]
        v0 = np.array([-g.door_thickness - g.handle_standoff, -g.handle_offset])
        theta0 = -(np.arctan2(v[1], v[0]) - np.arctan2(v0[1], v0[0]))
        theta0 = float((theta0 + np.pi) % (2 * np.pi) - np.pi)
        if theta0 < 0.06:
            return MotionResult.success("already closed")
        # a perceived open door's angle is often tens of degrees short (seen nearly edge-on); the
        # sweep starts wider, as far as the door can go: from past the door the hand meets its
        # outer face on the way in, whereas a start short of it would run into the door
        theta0 = min(g.open_limit - 0.03, theta0 + CLOSE_SWEEP_MARGIN)
        rc = 0.55 * g.door_width
        p0 = np.array([-g.door_thickness, g.width / 2.0 - rc, 0.0])
        n0 = np.array([-1.0, 0.0, 0.0])
        z = o.p[2] + g.height / 2.0

        def contact(theta: float, out: float) -> Pose:
            r = rot_z(-theta)
            pl = hinge + r @ (p0 - hinge)
            nl = r @ n0
            p = o.p + rz @ pl
            n = rz @ nl
            p = np.array([p[0], p[1], z]) + n * out
            return Pose.from_matrix(p, hand_rotation(-n))

        press = hsr_model.FINGERTIP_DEPTH - hsr_model.GRASP_SITE_DEPTH - 0.006
        # go round the door's free edge to its outer face, then press and sweep it shut
        start = contact(theta0 + 0.08, press + 0.12)
        r0 = rot_z(-theta0)
        tip = o.p + rz @ (hinge + r0 @ np.array([-g.door_thickness, -g.door_width, 0.0]))
        out_n = rz @ (r0 @ n0)
        front = rz @ n0
        around = np.array([tip[0], tip[1], z]) + front * 0.15
        poses = [
            Pose(tuple(around), start.quaternion),
            Pose(tuple(around + out_n * 0.17), start.quaternion),  # type: ignore[arg-type]
            start,
            contact(theta0 + 0.04, press + 0.01),
        ]
        n = max(2, int(np.degrees(theta0) / 3.0))
        for k in range(1, n + 1):
            th = theta0 + 0.04 - (theta0 + 0.07) * k / n
            poses.append(contact(th, press))
        poses.append(contact(-0.03, press + 0.10))
        t0 = self.time
        res = self._execute_poses(self._retreat_poses(0.06, 0.02), base_cost=0.5, what="close_move (retreat)")
        if not res.ok and res.failure is not Failure.TIMEOUT:
            return res
        res = self._execute_poses(poses, base_cost=0.01, speed=0.35, what="close_move")
        if not res.ok:
            return res
        return MotionResult.success(f"pushed {obj} door through {np.degrees(theta0):.0f} deg", self.time - t0)

    def rotate_waist(self, degree: float) -> MotionResult:
        """Turn the hand about its approach axis by ``degree`` (positive: clockwise as the robot sees it)."""
        if not -270.0 <= degree <= 270.0:
            raise InvalidArgumentError(f"rotate_waist({degree}): turn by -270 to 270 degrees")
        cur = self.end_effector_pose()
        a = cur.rotation[:, 2]
        n = max(2, int(abs(degree) / 5.0))
        poses = [
            Pose.from_matrix(cur.p, axis_angle(a, np.radians(degree) * k / n) @ cur.rotation) for k in range(1, n + 1)
        ]
        return self._execute_poses(poses, base_cost=0.2, speed=0.4, check_grasp=False, what="rotate_waist")

    def look_at(self, target: Pose | str | tuple[float, float, float], scene: Scene | None = None) -> MotionResult:
        """Point the head camera at a world point, a pose or a named object."""
        if isinstance(target, str):
            if scene is None:
                raise InvalidArgumentError(f"look_at({target!r}) needs a scene")
            p = scene.get(target).p
        elif isinstance(target, Pose):
            p = target.p
        else:
            p = np.asarray(target, dtype=float)
        return self._point_head(p)

    def viewpoint(self) -> tuple[tuple[float, float, float], float]:
        """Where the head camera looks from: the base pose and the lift."""
        q = self.q()
        return (float(q[0]), float(q[1]), float(q[2])), float(q[3])

    def lift_range(self) -> tuple[float, float]:
        j = hsr_model.JOINTS["arm_lift"]
        return float(j.lower), float(j.upper)

    def camera_from(self, base: tuple[float, float, float], lift: float) -> np.ndarray:
        """About where the head camera would be with the base at ``base`` and the lift at ``lift``: over
        the pan axis, raised with the torso (half the lift)."""
        x, y, yaw = base
        z = self._camera_height() + 0.5 * (lift - float(self.q()[3]))
        return np.array([x + 0.02 * np.cos(yaw), y + 0.02 * np.sin(yaw), z])

    def move_viewpoint(self, base: tuple[float, float, float], lift: float) -> MotionResult:
        """Drive the base to ``base`` and the lift to ``lift`` with the arm as it is (a look from there).

        The base may step at most ``VIEW_STEP_MAX``, and not nearer the table than where it stands or the
        standoff line.
        """
        q = self.q()
        lo, hi = self.lift_range()
        target = np.r_[np.asarray(base, float), np.clip(lift, lo, hi), q[4:]]
        step = float(np.linalg.norm(target[:2] - q[:2]))
        if step > VIEW_STEP_MAX + 1e-6 or target[0] > max(q[0], kitchen.STANDOFF_X) + 0.02:
            return MotionResult.failed(
                Failure.UNREACHABLE,
                f"move_viewpoint: a {step:.2f} m step to x {target[0]:.2f} m "
                f"(at most {VIEW_STEP_MAX} m, and not nearer the table than {kitchen.STANDOFF_X} m)",
            )
        return self._track([target])

    def point_head(self, pan: float, tilt: float) -> tuple[float, float]:
        """Start turning the head to ``pan``, ``tilt`` (radians; clipped to its limits) without waiting
        (teleoperation: a person's head in VR); returns what was commanded."""
        if not (np.isfinite(pan) and np.isfinite(tilt)):
            raise InvalidArgumentError(f"point_head({pan}, {tilt}): pan and tilt must be finite radians")
        pan, tilt = head_within_limits(pan, tilt)
        self.gaze = None
        self._command_head(pan, tilt)
        return pan, tilt

    def _head_angles(self, p: np.ndarray, base: tuple[float, float, float] | None = None) -> tuple[float, float]:
        """Pan and tilt that point the head at world point ``p`` from base pose ``base``."""
        bx, by, byaw = base or self.base_pose()
        # the pan axis stands over the base centre; the camera sits about 0.2 m above the tilt axis
        c, s = np.cos(byaw), np.sin(byaw)
        origin = np.array([bx + 0.02 * c, by + 0.02 * s, self._camera_height()])
        return hsr_model.head_pan_tilt(origin, byaw, p)

    def _point_head(self, p: np.ndarray) -> MotionResult:
        pan, tilt = self._head_angles(p)
        pj, tj = hsr_model.JOINTS["head_pan"], hsr_model.JOINTS["head_tilt"]
        if not (pj.lower <= pan <= pj.upper and tj.lower <= tilt <= tj.upper):
            return MotionResult.failed(Failure.UNREACHABLE, f"head cannot point at {np.round(p, 2).tolist()}")
        t0 = self.time
        self.gaze = None
        res = self._move_head(pan, tilt)
        if not res.ok:
            return res
        return MotionResult.success(f"pan {np.degrees(pan):.0f} deg, tilt {np.degrees(tilt):.0f} deg", self.time - t0)


def head_within_limits(pan: float, tilt: float) -> tuple[float, float]:
    """``pan`` and ``tilt`` (radians) clipped to the head's joint limits."""
    pj, tj = hsr_model.JOINTS["head_pan"], hsr_model.JOINTS["head_tilt"]
    return float(np.clip(pan, pj.lower, pj.upper)), float(np.clip(tilt, tj.lower, tj.upper))


def _interpolate(a: Pose, b: Pose, s: float) -> Pose:
    p = a.p + (b.p - a.p) * s
    r_rel = a.rotation.T @ b.rotation
    ang = rotation_angle(a.rotation, b.rotation)
    if ang < 1e-6:
        return Pose.from_matrix(p, b.rotation)
    axis = np.array([r_rel[2, 1] - r_rel[1, 2], r_rel[0, 2] - r_rel[2, 0], r_rel[1, 0] - r_rel[0, 1]])
    if np.linalg.norm(axis) < 1e-9:  # 180 degrees
        _, v = np.linalg.eigh(r_rel + r_rel.T)
        axis = v[:, -1]
    return Pose.from_matrix(p, a.rotation @ axis_angle(axis, ang * s))


def _trajectory_arrays(traj: PoseTrajectoryLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Checked arrays of a trajectory; ValueError saying what is wrong."""
    t = np.asarray(traj.times, dtype=float).reshape(-1)
    n = len(t)
    pos = np.asarray(traj.positions, dtype=float)
    quat = np.asarray(traj.quaternions, dtype=float)
    if n < 2 or pos.shape != (n, 3) or quat.shape != (n, 4):
        raise ValueError(
            f"a trajectory needs n >= 2 times, (n, 3) positions and (n, 4) quaternions; "
            f"got {n}, {pos.shape}, {quat.shape}"
        )
    grip = None if traj.gripper is None else np.asarray(traj.gripper, dtype=float).reshape(-1)
    if grip is not None and grip.shape != (n,):
        raise ValueError(f"gripper widths must be (n,) = ({n},); got {grip.shape}")
    arrays = [t, pos, quat] + ([grip] if grip is not None else [])
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ValueError("the trajectory holds NaN or infinite values")
    if np.any(np.diff(t) <= 0):
        raise ValueError("trajectory times must increase")
    norm = np.linalg.norm(quat, axis=1, keepdims=True)
    if np.any(norm < 1e-6):
        raise ValueError("a quaternion of the trajectory is zero")
    return t, pos, quat / norm, grip


def _gripper_events(grip: np.ndarray | None, current: float) -> dict[int, str | float]:
    """Sample index → gripper command where the commanded widths move away from the current command."""
    if grip is None:
        return {}
    events: dict[int, str | float] = {}
    level = current
    n = len(grip)
    i = 0
    while i < n:
        if abs(grip[i] - level) <= GRIPPER_EVENT_STEP:
            i += 1
            continue
        j = i
        while j + 1 < n and abs(grip[j + 1] - grip[j]) > 5e-4:  # a smooth signal: where it settles
            j += 1
        level = float(grip[j])
        if level <= 0.002:
            events[i] = "close"
        elif level >= GRIPPER_MAX_WIDTH - 0.002:
            events[i] = "open"
        else:
            events[i] = level
        i = j + 1
    return events


def _reach_axis(p: np.ndarray, approach: np.ndarray) -> np.ndarray:
    """The hand's approach axis for grasp-site point ``p``: ``approach`` itself, or pitched down
    ``REACH_PITCH`` where ``p`` lies ``FAR_REACH`` past the table's front edge and at most
    ``LOW_REACH`` over the table: held level there, the upper arm rests on the table's front edge
    before the fingers get there."""
    depth = float((p[:2] - np.array([kitchen.TABLE_FRONT_X, 0.0])) @ facing(kitchen.TABLE_YAW)[:2])
    if depth < FAR_REACH or p[2] > TABLE_HEIGHT + LOW_REACH:
        return approach
    return approach * np.cos(REACH_PITCH) - np.array([0.0, 0.0, np.sin(REACH_PITCH)])
