"""Cartesian DMP of an end-effector pose: position, unit-quaternion orientation, gripper width.

Position (3-D) and gripper width (1-D, optional) are discrete DMPs (:mod:`llmhrc.dmp.discrete`);
the orientation is a quaternion DMP after Ude et al. (2014)::

    tau² dω/dt = alpha_y (beta_y r - tau ω) + f(s),   r = 2 log(g * conj(q)),   dq/dt = ½ ω * q

with ``ω`` the angular velocity in the world frame and ``r`` the rotation vector (angle · axis) from
the current orientation to the goal, on the shortest path. Integration is semi-implicit Euler,
``q_k = exp(dt ω_k) * q_(k-1)``, so the orientation stays a unit quaternion by construction (and is
renormalised against rounding). The orientation forcing term is not amplitude-scaled (as in
movement-primitives): Ude et al.'s per-axis scaling by ``2 log(g * conj(q0))`` depends on the world
axes and blows up for small demonstrated rotations. On tests/test_dmp.py's demonstration (a 1.2-rad
turn of the wrist, 500 samples over 2 s) the orientation is reproduced to 1.1 mrad (movement-primitives'
end-of-step Euler: 5.2 mrad).

Conventions: quaternions are (w, x, y, z), the same as :class:`llmhrc.core.Pose`, Hamilton product,
and a pose's quaternion rotates vectors from its own frame into the world frame. Consecutive
quaternions of a demonstration are put in the same hemisphere before fitting, so sign flips
(``q`` and ``-q`` are the same rotation) in recorded data do not matter.

Frames: :func:`to_frame` / :func:`from_frame` express a trajectory relative to an object's frame and
back, so that a skill taught relative to an oven at one place can be played for the oven elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from llmhrc.dmp.discrete import (
    Array,
    DMPBase,
    activations,
    check_times,
    check_values,
    check_vector,
    design,
    fit_weights,
    gradient,
    integrate_linear,
    phase,
    read_array,
    read_flags,
    read_length,
    require_keys,
)

# --- quaternions (w, x, y, z) ---------------------------------------------------------------------


def quat_multiply(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a * b`` of quaternions (..., 4), broadcasting."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_conjugate(q: ArrayLike) -> Array:
    """Conjugate (the inverse of a unit quaternion), (..., 4)."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_rotvec(q: ArrayLike) -> Array:
    """Rotation vector (angle · axis, angle in [0, pi]) of unit quaternions (..., 4): ``2 log(q)``."""
    q = np.asarray(q, dtype=float)
    w = q[..., :1]
    vec = np.where(w < 0.0, -q[..., 1:], q[..., 1:])  # q and -q are one rotation: take the shorter path
    norm = np.linalg.norm(vec, axis=-1, keepdims=True)
    # atan2(norm, |w|) / norm -> 1 / |w| as norm -> 0, exactly so in floating point; norm = 0 means vec = 0
    return vec * (2.0 * np.arctan2(norm, np.abs(w)) / np.maximum(norm, 1e-300))


def rotvec_to_quat(r: ArrayLike) -> Array:
    """Unit quaternions (..., 4) of rotation vectors (..., 3): ``exp(r / 2)``."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    return np.concatenate([np.cos(0.5 * angle), r * (np.sin(0.5 * angle) / np.maximum(angle, 1e-300))], axis=-1)


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Vectors ``v`` (..., 3) rotated by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_normalise(q: ArrayLike, name: str = "quaternion") -> Array:
    """Unit quaternions (..., 4), or a ValueError for a (near) zero one."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-6):
        raise ValueError(f"{name} must be a unit quaternion (w, x, y, z); got one with norm ~0")
    return q / norm


def align_hemisphere(q: Array) -> Array:
    """Flip signs so that each quaternion of (n, 4) is in the same hemisphere as the one before."""
    flips = np.sum(q[1:] * q[:-1], axis=1) < 0.0
    sign = np.concatenate([[1.0], np.cumprod(np.where(flips, -1.0, 1.0))])
    return q * sign[:, None]


def _velocity_products(q: Array) -> Array:
    later = np.concatenate([q[1:2], q[2:], q[-1:]])
    earlier = np.concatenate([q[:1], q[:-2], q[-2:-1]])
    return quat_multiply(later, quat_conjugate(earlier))


def _velocity_spans(t: Array) -> Array:
    return np.concatenate([t[1:2] - t[:1], t[2:] - t[:-2], t[-1:] - t[-2:-1]])


def integrate_quaternion(q0: Array, goal: Array, u: Array, dt: float, k: float, d: float) -> tuple[Array, Array]:
    """Orientations (n, 4) and angular velocities (n, 3) of the quaternion DMP by semi-implicit Euler.

    Step j: ``ω += dt (k r - d ω + u[j])`` with ``r = 2 log(g * conj(q))`` at sample j-1, then
    ``q = exp(dt ω) * q``; the forcing term is taken at the step's end phase, as in
    movement-primitives. ``u[0]`` is unused.
    """
    # A plain-float loop is the fast way in CPython. It tracks the error e = g * conj(q) rather than q:
    # q_k = exp(dt ω) * q_(k-1) is e_k = e_(k-1) * conj(exp(dt ω)), one product per step instead of two,
    # and q = conj(e) * g is recovered for all samples at once afterwards.
    n = len(u)
    ew, ex, ey, ez = quat_multiply(goal, quat_conjugate(q0)).tolist()
    wx = wy = wz = 0.0
    kdt, damp, half = k * dt, 1.0 - d * dt, 0.5 * dt
    errors, omegas = [ew, ex, ey, ez], [wx, wy, wz]
    push_e, push_w = errors.extend, omegas.extend
    sqrt, atan2, sin, cos = math.sqrt, math.atan2, math.sin, math.cos
    for fx, fy, fz in (u[1:] * dt).tolist():
        # kdt * r = c * (ex, ey, ez), on the shorter path (-e is the same rotation)
        vn = sqrt(ex * ex + ey * ey + ez * ez)
        if vn == 0.0:
            c = 0.0
        elif ew >= 0.0:
            c = 2.0 * kdt * atan2(vn, ew) / vn
        else:
            c = -2.0 * kdt * atan2(vn, -ew) / vn
        wx = damp * wx + c * ex + fx
        wy = damp * wy + c * ey + fy
        wz = damp * wz + c * ez + fz
        # e = e * conj(exp(dt ω)) = e * (ch, sh ω)
        wn = sqrt(wx * wx + wy * wy + wz * wz)
        if wn == 0.0:
            ch, sh = 1.0, 0.0
        else:
            ch, sh = cos(half * wn), -sin(half * wn) / wn
        px, py, pz = sh * wx, sh * wy, sh * wz
        ew, ex, ey, ez = (
            ew * ch - ex * px - ey * py - ez * pz,
            ew * px + ex * ch + ey * pz - ez * py,
            ew * py - ex * pz + ey * ch + ez * px,
            ew * pz + ex * py - ey * px + ez * ch,
        )
        push_e((ew, ex, ey, ez))
        push_w((wx, wy, wz))
    q = quat_multiply(quat_conjugate(np.fromiter(errors, float, 4 * n).reshape(n, 4)), goal)
    return q / np.linalg.norm(q, axis=1, keepdims=True), np.fromiter(omegas, float, 3 * n).reshape(n, 3)


# --- trajectories and frames ----------------------------------------------------------------------


@dataclass(frozen=True)
class PoseTrajectory:
    """A time series of end-effector poses.

    Attributes:
        times: (n,) seconds.
        positions: (n, 3) metres.
        quaternions: (n, 4) unit quaternions (w, x, y, z).
        gripper: (n,) gripper width in metres, or None.
        velocities: (n, 3) m/s, or None.
        angular_velocities: (n, 3) rad/s in the same frame as the positions, or None.
    """

    times: Array
    positions: Array
    quaternions: Array
    gripper: Array | None = None
    velocities: Array | None = None
    angular_velocities: Array | None = None


def _frame(frame_pos: ArrayLike, frame_quat: ArrayLike) -> tuple[Array, Array]:
    p = check_vector(frame_pos, 3, "frame_pos")
    q = quat_normalise(check_vector(frame_quat, 4, "frame_quat (w, x, y, z)"), "frame_quat")
    return p, q


def pose_to_frame(
    position: ArrayLike, quaternion: ArrayLike, frame_pos: ArrayLike, frame_quat: ArrayLike
) -> tuple[Array, Array]:
    """A world pose (position (..., 3), quaternion (..., 4)) expressed in the frame at ``frame_pos, frame_quat``."""
    p, q = _frame(frame_pos, frame_quat)
    qc = quat_conjugate(q)
    return quat_rotate(qc, np.asarray(position, dtype=float) - p), quat_multiply(qc, quaternion)


def pose_from_frame(
    position: ArrayLike, quaternion: ArrayLike, frame_pos: ArrayLike, frame_quat: ArrayLike
) -> tuple[Array, Array]:
    """The world pose of a pose given in the frame at ``frame_pos, frame_quat`` (inverse of :func:`pose_to_frame`)."""
    p, q = _frame(frame_pos, frame_quat)
    return quat_rotate(q, position) + p, quat_multiply(q, quaternion)


def to_frame(traj: PoseTrajectory, frame_pos: ArrayLike, frame_quat: ArrayLike) -> PoseTrajectory:
    """``traj`` (world frame) expressed in the frame whose world pose is ``frame_pos``, ``frame_quat`` (w, x, y, z)."""
    _, q = _frame(frame_pos, frame_quat)
    pos, quat = pose_to_frame(traj.positions, traj.quaternions, frame_pos, frame_quat)
    return _with_pose(traj, pos, quat, quat_conjugate(q))


def from_frame(traj: PoseTrajectory, frame_pos: ArrayLike, frame_quat: ArrayLike) -> PoseTrajectory:
    """``traj`` given in the frame at ``frame_pos``, ``frame_quat`` expressed in the world frame again."""
    _, q = _frame(frame_pos, frame_quat)
    pos, quat = pose_from_frame(traj.positions, traj.quaternions, frame_pos, frame_quat)
    return _with_pose(traj, pos, quat, q)


def _with_pose(traj: PoseTrajectory, pos: Array, quat: Array, rot: Array) -> PoseTrajectory:
    def turn(v: Array | None) -> Array | None:
        return None if v is None else quat_rotate(rot, v)

    return replace(
        traj,
        positions=pos,
        quaternions=quat,
        velocities=turn(traj.velocities),
        angular_velocities=turn(traj.angular_velocities),
    )


# --- the Cartesian DMP ----------------------------------------------------------------------------


def _pose_arg(value: Any, name: str, gripper: bool) -> tuple[Array, Array, float | None]:
    """Position, quaternion and gripper width (None when not given) of a pose argument."""
    if hasattr(value, "position") and hasattr(value, "quaternion"):
        grip = getattr(value, "gripper", None)
        p, q = value.position, value.quaternion
    else:
        arr = np.asarray(value, dtype=float).reshape(-1)
        if arr.shape not in ((7,), (8,)):
            raise ValueError(
                f"{name} must be a Pose (.position, .quaternion) or 7/8 numbers x y z qw qx qy qz [gripper]; "
                f"got {value!r}"
            )
        p, q, grip = arr[:3], arr[3:7], (arr[7] if len(arr) == 8 else None)
    if grip is not None and not gripper:
        raise ValueError(f"{name} gives a gripper width but this DMP was fitted without a gripper")
    position = check_vector(p, 3, f"{name} position")
    quat = quat_normalise(check_vector(q, 4, f"{name} quaternion (w, x, y, z)"), f"{name} quaternion")
    width = None if grip is None else float(check_vector(grip, 1, f"{name} gripper width")[0])
    return position, quat, width


class CartesianDMP(DMPBase):
    """DMP of an end-effector pose (+ gripper width); parameters as :class:`~llmhrc.dmp.discrete.DMPBase`.

    After :meth:`fit`: ``start`` and ``goal`` are the demonstration's first and last poses as 7 or 8
    numbers ``x y z qw qx qy qz [gripper]``; ``weights`` (N, 6 or 7) hold the forcing-term weights of
    x, y, z, the orientation's three rotation-vector components and the gripper; ``scaled`` says which
    of x, y, z (and gripper) use the ``(g - y0)`` amplitude scaling.
    """

    KIND = "cartesian_dmp"

    @property
    def has_gripper(self) -> bool:
        """Whether the gripper width is part of the DMP."""
        return self.weights is not None and self.weights.shape[1] == 7

    def fit(
        self, times: ArrayLike, positions: ArrayLike, quaternions: ArrayLike, gripper: ArrayLike | None = None
    ) -> CartesianDMP:
        """Learn from one demonstration: times (n,), positions (n, 3), quaternions (n, 4) (w, x, y, z), gripper (n,)."""
        t = check_times(times)
        n = len(t)
        pos = check_values(positions, n, "positions", 3)
        quat = align_hemisphere(quat_normalise(check_values(quaternions, n, "quaternions", 4), "quaternions"))
        lin = pos if gripper is None else np.hstack([pos, check_values(gripper, n, "gripper", 1)])
        t = t - t[0]
        tau = float(t[-1])
        a, b = self.alpha_y, self.beta_y
        # one pass over all dimensions: velocities (x, y, z, gripper, then ω), accelerations, and the
        # orientation error to the goal; the demonstration ends at rest, as the DMP does
        logs = quat_to_rotvec(np.concatenate([_velocity_products(quat), quat_multiply(quat[-1], quat_conjugate(quat))]))
        vel = np.hstack([gradient(t, lin), logs[:n] / _velocity_spans(t)[:, None]])
        vel[-1] = 0.0
        acc = gradient(t, vel)
        acc[-1] = 0.0
        m = lin.shape[1]
        self.scaled = self.fit_scaling(lin)
        lin_target = tau * tau * acc[:, :m] - a * (b * (lin[-1] - lin) - tau * vel[:, :m])
        lin_target /= np.where(self.scaled, lin[-1] - lin[0], 1.0)
        rot_target = tau * tau * acc[:, m:] - a * (b * logs[n:] - tau * vel[:, m:])
        targets = np.hstack([lin_target[:, :3], rot_target, lin_target[:, 3:]])
        s = phase(t, tau, self.alpha_s)
        self.weights = fit_weights(s, activations(s, self.centres, self.widths), targets, self.method)
        self.start = np.concatenate([pos[0], quat[0], lin[0, 3:]])
        self.goal = np.concatenate([pos[-1], quat[-1], lin[-1, 3:]])
        self.duration, self.dt = tau, tau / (n - 1)
        return self

    def fit_trajectory(self, traj: PoseTrajectory) -> CartesianDMP:
        """:meth:`fit` on a :class:`PoseTrajectory` (e.g. one from :func:`to_frame`)."""
        return self.fit(traj.times, traj.positions, traj.quaternions, traj.gripper)

    def _endpoint(self, value: Any, default: Array, name: str) -> tuple[Array, Array, Array]:
        if value is None:
            return default[:3], default[3:7], default[7:]
        p, q, grip = _pose_arg(value, name, self.has_gripper)
        return p, q, default[7:] if grip is None else np.array([grip])

    def rollout(
        self,
        start_pose: Any = None,
        goal_pose: Any = None,
        duration: float | None = None,
        dt: float | None = None,
    ) -> PoseTrajectory:
        """Integrate from ``start_pose`` (at rest) to ``goal_pose`` over ``duration`` s at a fixed step ``dt``.

        Poses are :class:`llmhrc.core.Pose`-like objects (``.position``, ``.quaternion`` (w, x, y, z)) or 7/8
        numbers ``x y z qw qx qy qz [gripper]``; a missing gripper width keeps the demonstration's. Each argument
        defaults to the demonstration's (``dt``: its mean sample spacing). Sample k is at ``k dt``.
        """
        if self.weights is None or self.start is None or self.goal is None or self.scaled is None:
            raise ValueError("the DMP has not been fitted: call fit() first")
        p0, q0, w0 = self._endpoint(start_pose, self.start, "start_pose")
        pg, qg, wg = self._endpoint(goal_pose, self.goal, "goal_pose")
        tau, step, times = self.timing(duration, dt)
        k, d = self.gains(tau)
        s = phase(times, tau, self.alpha_s)
        forcing = design(s, activations(s, self.centres, self.widths)) @ (self.weights / (tau * tau))
        y0, g = np.concatenate([p0, w0]), np.concatenate([pg, wg])
        u_lin = np.hstack([forcing[:, :3], forcing[:, 6:]]) * np.where(self.scaled, g - y0, 1.0)
        y, v = integrate_linear(y0, g, u_lin, step, k, d)
        quats, omega = integrate_quaternion(q0, qg, forcing[:, 3:6], step, k, d)
        return PoseTrajectory(
            times=times,
            positions=y[:, :3],
            quaternions=quats,
            gripper=y[:, 3] if self.has_gripper else None,
            velocities=v[:, :3],
            angular_velocities=omega,
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CartesianDMP:
        """Rebuild a fitted DMP from :meth:`to_dict`'s output; ValueError if ``data`` is malformed."""
        kind = cls.KIND
        data = require_keys(data, (*cls.CONFIG_KEYS, "start", "goal", "scaled", "weights"), kind)
        dmp = cls(**cls.config_kwargs(data, kind))
        size = read_length(data, "start", kind)
        if size not in (7, 8):
            raise ValueError(f"malformed {kind} dict: 'start' must hold 7 or 8 numbers (x y z qw qx qy qz [gripper])")
        dmp.start = read_array(data, "start", (size,), kind)
        dmp.goal = read_array(data, "goal", (size,), kind)
        for pose in (dmp.start, dmp.goal):
            if abs(np.linalg.norm(pose[3:7]) - 1.0) > 1e-6:
                raise ValueError(f"malformed {kind} dict: start and goal quaternions must be unit (w, x, y, z)")
        dmp.weights = read_array(data, "weights", (dmp.n_basis, size - 1), kind)
        dmp.scaled = read_flags(data, "scaled", size - 4, kind)
        dmp.read_timing(data, kind)
        return dmp
