"""The DMP maths: reproduction, generalisation, quaternions, frames, serialisation, bad input, movement-primitives."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from llmhrc.core import Pose
from llmhrc.dmp import CartesianDMP, DiscreteDMP, PoseTrajectory, from_frame, pose_to_frame, to_frame
from llmhrc.dmp.cartesian import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat
from llmhrc.dmp.discrete import integrate_linear

MM = 1e-3
DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # hand pointing down: pi about x


def _demo(n: int = 500, duration: float = 2.0) -> PoseTrajectory:
    """A smooth reach with a lift and a 1.2-rad turn of the wrist, at rest at both ends, closing the gripper."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    pos = np.stack([0.5 + 0.4 * mj, -0.1 + 0.2 * mj, 0.8 + 0.1 * mj + 0.1 * np.sin(np.pi * mj) ** 2], axis=1)
    axis = np.array([0.6, 0.0, 0.8])
    quat = quat_multiply(rotvec_to_quat((1.2 * mj)[:, None] * axis), DOWN)
    return PoseTrajectory(t, pos, quat, gripper=0.08 - 0.06 * mj)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between quaternion rows of ``a`` and ``b``."""
    return np.linalg.norm(quat_to_rotvec(quat_multiply(a, quat_conjugate(b))), axis=-1)


def _interp(t: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, times, values[:, i]) for i in range(values.shape[1])], axis=1)


@pytest.fixture(scope="module")
def demo() -> PoseTrajectory:
    return _demo()


@pytest.fixture(scope="module")
def fitted(demo: PoseTrajectory) -> CartesianDMP:
    return CartesianDMP().fit_trajectory(demo)


# --- reproduction and generalisation ------------------------------------------------------------


def test_reproduces_the_demonstration_within_2_mm_and_6_mrad(demo, fitted):
    # 2 mm: the Euler step lags the demonstration a little at this 4 ms step (0.2 mm at the end)
    out = fitted.rollout()
    assert out.times.shape == demo.times.shape and out.times[-1] == pytest.approx(demo.times[-1])
    assert np.abs(out.positions - demo.positions).max() < 2 * MM
    assert _angle(out.quaternions, demo.quaternions).max() < 6e-3
    assert np.abs(out.gripper - demo.gripper).max() < 1 * MM


def test_discrete_dmp_reproduces_each_dimension_within_2_mm(demo):
    out = DiscreteDMP().fit(demo.times, demo.positions).rollout()
    assert np.abs(out.positions - demo.positions).max() < 2 * MM
    # velocities and accelerations are the integrator's, consistent with the positions
    assert np.abs(np.diff(out.positions, axis=0) - out.velocities[1:] * (out.times[1] - out.times[0])).max() < 1e-12
    assert out.accelerations.shape == out.positions.shape


def test_new_start_and_goal_are_reached_with_the_demonstrated_shape(demo):
    dmp = DiscreteDMP().fit(demo.times, demo.positions)
    assert dmp.scaled.all()  # every dimension is a clear point-to-point motion here
    start, goal = demo.positions[0] + [0.05, -0.02, 0.0], demo.positions[-1] + [0.2, 0.1, -0.03]
    out = dmp.rollout(start=start, goal=goal)
    assert np.abs(out.positions[-1] - goal).max() < 1 * MM
    # the paper's amplitude scaling: (y - y0) / (g - y0) follows the demonstration's
    expected = start + (demo.positions - demo.positions[0]) * (goal - start) / (demo.positions[-1] - demo.positions[0])
    assert np.abs(out.positions - expected).max() < 3 * MM


def test_temporal_scaling_changes_the_duration_but_keeps_the_path(demo, fitted):
    slow = fitted.rollout(duration=4.0)
    assert slow.times[-1] == pytest.approx(4.0) and len(slow.times) == 2 * len(demo.times) - 1
    same_path = _interp(slow.times / 2.0, demo.times, demo.positions)
    assert np.abs(slow.positions - same_path).max() < 1 * MM
    assert np.abs(slow.velocities).max() < 0.55 * np.abs(fitted.rollout().velocities).max()


def test_a_dimension_that_returns_to_its_start_does_not_blow_up_for_a_new_goal():
    t = np.linspace(0.0, 2.0, 500)
    s = t / 2.0
    lift = np.stack([0.4 * s**3 * (10 - 15 * s + 6 * s**2), 0.8 + 0.15 * np.sin(np.pi * s) ** 2 + 1e-5 * s], axis=1)
    dmp = DiscreteDMP().fit(t, lift)
    assert dmp.scaled.tolist() == [True, False]
    goal = [0.4, 0.85]
    out = dmp.rollout(goal=goal)
    assert np.abs(out.positions[-1] - goal).max() < 1 * MM
    z = out.positions[:, 1]
    assert z.max() < 0.95 + 0.05 + 0.01 and z.min() > 0.8 - 0.01  # the lift, shifted towards the new goal
    # the paper's form (g - y0) f would have multiplied the lift by 0.05 / 1e-5
    naive = DiscreteDMP(scale_min_offset=1e-12, scale_min_ratio=0.0).fit(t, lift).rollout(goal=goal)
    assert np.abs(naive.positions[:, 1]).max() > 10.0


def test_closed_form_integration_equals_the_euler_loop():
    rng = np.random.default_rng(1)
    n, dt, k, d = 300, 0.01, 39.0, 12.5
    y0, goal, u, v0 = rng.normal(size=2), rng.normal(size=2), rng.normal(size=(n, 2)) * 20, rng.normal(size=2)
    y, v = y0.copy(), v0.copy()
    ys, vs = [y.copy()], [v.copy()]
    for j in range(1, n):
        v = v + dt * (k * (goal - y) - d * v + u[j])
        y = y + dt * v
        ys.append(y.copy())
        vs.append(v.copy())
    closed_y, closed_v = integrate_linear(y0, goal, u, dt, k, d, v0)
    assert np.abs(closed_y - np.array(ys)).max() < 1e-10
    assert np.abs(closed_v - np.array(vs)).max() < 1e-9


def test_default_weights_method_is_the_more_accurate_one(demo):
    errors = {}
    for method in ("lstsq", "lwr"):
        out = CartesianDMP(method=method).fit_trajectory(demo).rollout()
        errors[method] = np.abs(out.positions - demo.positions).max()
        assert np.isfinite(out.positions).all()
    default = CartesianDMP().method
    other = "lwr" if default == "lstsq" else "lstsq"
    assert errors[default] <= errors[other]
    assert errors["lwr"] < 50 * MM  # locally weighted regression works, only less precisely


# --- orientation ----------------------------------------------------------------------------------


def test_quaternions_stay_unit_even_for_a_large_new_rotation(fitted):
    goal = quat_multiply(rotvec_to_quat([0.0, 0.0, 2.9]), fitted.goal[3:7])  # ~166 degrees further
    out = fitted.rollout(goal_pose=np.concatenate([fitted.goal[:3], goal]))
    assert np.abs(np.linalg.norm(out.quaternions, axis=1) - 1.0).max() < 1e-12
    assert _angle(out.quaternions[-1:], goal[None])[0] < 1e-3


def test_sign_flips_in_the_demonstration_change_nothing(demo, fitted):
    flipped = demo.quaternions.copy()
    flipped[np.random.default_rng(0).random(len(flipped)) < 0.3] *= -1.0
    other = CartesianDMP().fit(demo.times, demo.positions, flipped, demo.gripper)
    assert np.abs(other.weights - fitted.weights).max() < 1e-9
    a, b = fitted.rollout(), other.rollout()
    assert _angle(a.quaternions, b.quaternions).max() < 1e-9
    assert np.abs(np.diff(b.quaternions, axis=0)).max() < 0.01  # a continuous output, no sign jumps


# --- frames ---------------------------------------------------------------------------------------

OVEN_A = (np.array([1.2, 0.3, 0.4]), rotvec_to_quat([0.0, 0.0, 0.3]))
OVEN_B = (np.array([1.5, -0.4, 0.45]), rotvec_to_quat([0.0, 0.0, -0.6]))


def test_to_frame_and_back_returns_the_original(demo):
    there = to_frame(demo, *OVEN_A)
    assert np.abs(there.positions - demo.positions).max() > 0.1  # it did move
    back = from_frame(there, *OVEN_A)
    assert np.abs(back.positions - demo.positions).max() < 1e-12
    assert _angle(back.quaternions, demo.quaternions).max() < 1e-12
    assert np.array_equal(back.gripper, demo.gripper)


def test_a_skill_taught_in_the_object_frame_follows_the_moved_object(demo):
    dmp = CartesianDMP().fit_trajectory(to_frame(demo, *OVEN_A))
    robot = Pose((0.6, 0.2, 0.9), tuple(DOWN))  # wherever the robot's hand is now, in the world
    p, q = pose_to_frame(robot.position, robot.quaternion, *OVEN_B)
    out = from_frame(dmp.rollout(start_pose=np.concatenate([p, q])), *OVEN_B)
    # the end: the demonstration's goal relative to the oven, at the oven's new pose
    goal_p, goal_q = pose_to_frame(demo.positions[-1], demo.quaternions[-1], *OVEN_A)
    want = from_frame(PoseTrajectory(np.zeros(1), goal_p[None], goal_q[None]), *OVEN_B)
    assert np.abs(out.positions[0] - robot.position).max() < 1e-12
    assert np.abs(out.positions[-1] - want.positions[0]).max() < 1 * MM
    assert _angle(out.quaternions[-1:], want.quaternions)[0] < 1e-3


def test_rollout_accepts_a_pose_object_and_8_numbers(fitted):
    start = Pose((0.55, -0.05, 0.82), tuple(DOWN))
    out = fitted.rollout(start_pose=start, goal_pose=[*fitted.goal[:7], 0.0])
    assert np.abs(out.positions[0] - start.position).max() < 1e-12
    assert out.gripper[-1] == pytest.approx(0.0, abs=1 * MM)
    assert out.gripper[0] == pytest.approx(fitted.start[7])


# --- serialisation and bad input ------------------------------------------------------------------


def test_to_dict_survives_json_and_rebuilds_the_same_dmp(fitted):
    data = json.loads(json.dumps(fitted.to_dict()))
    again = CartesianDMP.from_dict(data)
    a, b = fitted.rollout(), again.rollout()
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.quaternions, b.quaternions)
    discrete = DiscreteDMP().fit(np.linspace(0, 1, 50), np.linspace(0, 1, 50) ** 2)
    assert np.array_equal(
        DiscreteDMP.from_dict(json.loads(json.dumps(discrete.to_dict()))).rollout().positions,
        discrete.rollout().positions,
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("weights"), r"missing key\(s\) \['weights'\]"),
        (lambda d: d.update(weights=[[0.0] * 6] * 3), r"'weights' must have shape \(15, 7\); got shape \(3, 6\)"),
        (lambda d: d.update(weights=[[float("nan")] * 7] * 15), "'weights' holds NaN or infinite values"),
        (lambda d: d.update(weights="nope"), r"'weights' must be numbers of shape \(15, 7\)"),
        (lambda d: d.update(weights=[[10**400] * 7] * 15), r"'weights' must be numbers of shape \(15, 7\)"),
        (lambda d: d.update(n_basis=10**6), "'n_basis' must be an integer from 2 to 200"),
        (lambda d: d.update(duration=1e5, dt=1e-3), "duration must be at most 600 s"),
        (lambda d: d.update(duration=500.0, dt=1e-4), r"would take 5e\+06 samples; at most 100000"),
        (lambda d: d.update(duration=-1.0), "'duration' must be a positive number"),
        (lambda d: d.update(method="magic"), "'method' must be one of"),
        (lambda d: d.update(start=[0.0] * 5), "'start' must hold 7 or 8 numbers"),
        (lambda d: d.update(scaled=[1, 0, 1, 1]), "'scaled' must be a list of 4 booleans"),
        (lambda d: d.update(type="discrete_dmp"), "'type' is 'discrete_dmp'"),
    ],
)
def test_a_malformed_dict_is_a_clear_value_error(fitted, change, message):
    data = fitted.to_dict()
    change(data)
    with pytest.raises(ValueError, match=message):
        CartesianDMP.from_dict(data)


def test_a_dict_that_is_not_a_mapping_is_a_clear_value_error():
    with pytest.raises(ValueError, match="expected a mapping, got list"):
        CartesianDMP.from_dict([1, 2, 3])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t, p, q: (t[:5], p[:5], q[:5]), "at least 10 samples; got 5"),
        (lambda t, p, q: (np.zeros_like(t), p, q), "zero duration"),
        (lambda t, p, q: (t[::-1], p, q), "strictly increasing; sample 1 "),
        (lambda t, p, q: (np.r_[t[:10], t[9], t[11:]], p, q), "strictly increasing; sample 10"),
        (lambda t, p, q: (t, np.where(np.arange(len(p))[:, None] == 7, np.nan, p), q), r"NaN .* sample\(s\) \[7\]"),
        (lambda t, p, q: (t, p, np.where(np.arange(len(q))[:, None] == 3, np.inf, q)), "quaternions contain NaN"),
        (lambda t, p, q: (t, p[:, :2], q), r"positions must have shape \(500, 3\)"),
        (lambda t, p, q: (t, p, q[:-1]), r"quaternions must have shape \(500, 4\)"),
        (lambda t, p, q: (t, p, q * 0.0), "unit quaternion"),
        (lambda t, p, q: (t[:, None], p, q), "1-D array of sample times"),
    ],
)
def test_a_bad_demonstration_is_a_clear_value_error(demo, edit, message):
    t, p, q = edit(demo.times.copy(), demo.positions.copy(), demo.quaternions.copy())
    with pytest.raises(ValueError, match=message):
        CartesianDMP().fit(t, p, q)


def test_bad_rollout_arguments_are_clear_value_errors(fitted):
    with pytest.raises(ValueError, match="dt must be a positive"):
        fitted.rollout(dt=0.0)
    with pytest.raises(ValueError, match="too coarse"):
        fitted.rollout(dt=0.5)
    with pytest.raises(ValueError, match="duration must be a positive"):
        fitted.rollout(duration=math.nan)
    with pytest.raises(ValueError, match="7/8 numbers"):
        fitted.rollout(goal_pose=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="has not been fitted"):
        CartesianDMP().rollout()
    no_gripper = CartesianDMP().fit(np.linspace(0, 1, 20), np.zeros((20, 3)), np.tile(DOWN, (20, 1)))
    with pytest.raises(ValueError, match="fitted without a gripper"):
        no_gripper.rollout(goal_pose=[0, 0, 0, 1, 0, 0, 0, 0.05])


# --- movement-primitives, the reference implementation ----------------------------------------


def _mp_weights(dmp: CartesianDMP) -> np.ndarray:
    """Our weights in movement-primitives' unscaled form (ours are divided by g - y0 where scaled)."""
    amplitude = np.where(dmp.scaled[:3], dmp.goal[:3] - dmp.start[:3], 1.0)
    return dmp.weights[:, :6] * np.r_[amplitude, 1.0, 1.0, 1.0]


def test_same_fit_and_same_trajectory_as_movement_primitives(demo):
    mp_dmp = pytest.importorskip("movement_primitives.dmp")
    demo_dt = demo.times[1] - demo.times[0]
    ours = CartesianDMP(goal_scaling=False).fit(demo.times, demo.positions, demo.quaternions)
    goal = np.concatenate([demo.positions[-1] + [0.1, -0.05, 0.05], rotvec_to_quat([0.0, 0.0, 0.4])])
    goal[3:] = quat_multiply(goal[3:], demo.quaternions[-1])

    def theirs(dt: float, goal: np.ndarray) -> tuple[object, np.ndarray]:
        ref = mp_dmp.CartesianDMP(execution_time=demo.times[-1], dt=dt, n_weights_per_dim=15, int_dt=dt)
        ref.imitate(demo.times, np.hstack([demo.positions, demo.quaternions]))
        ref.configure(goal_y=goal)
        # "euler-cython": the default RK4 evaluates the forcing term a step ahead
        return ref, ref.open_loop(step_function="euler-cython", quaternion_step_function="cython")[1]

    ref, _ = theirs(demo_dt, goal)
    ref_weights = np.vstack([ref.forcing_term_pos.weights_, ref.forcing_term_rot.weights_]).T
    assert np.abs(_mp_weights(ours) - ref_weights).max() < 1e-8 * np.abs(ref_weights).max()

    # The same semi-implicit Euler step (forcing term at the step's end): the same trajectory, at the
    # demonstration's own step and at a finer one
    for dt in (demo_dt, demo_dt / 10):
        _, y = theirs(dt, goal)
        out = ours.rollout(goal_pose=goal, dt=dt)
        n = min(len(y), len(out.times))
        assert n >= len(out.times) - 1
        assert np.abs(y[:n, :3] - out.positions[:n]).max() < 0.5 * MM
        assert _angle(y[:n, 3:], out.quaternions[:n]).max() < 0.5e-3


def test_discrete_dmp_matches_movement_primitives_for_a_new_goal(demo):
    mp_dmp = pytest.importorskip("movement_primitives.dmp")
    step = demo.times[1] - demo.times[0]
    ours = DiscreteDMP(goal_scaling=False).fit(demo.times, demo.positions)
    ref = mp_dmp.DMP(3, execution_time=demo.times[-1], dt=step, n_weights_per_dim=15, int_dt=step)
    ref.imitate(demo.times, demo.positions)
    assert np.abs(ref.forcing_term.weights_.T - ours.weights).max() < 1e-8 * np.abs(ours.weights).max()
    start, goal = demo.positions[0] - 0.05, demo.positions[-1] + [0.1, 0.1, -0.1]
    ref.configure(start_y=start, goal_y=goal)
    _, y = ref.open_loop(step_function="euler-cython")
    out = ours.rollout(start=start, goal=goal, dt=step)
    n = min(len(y), len(out.times))
    assert np.abs(y[:n] - out.positions[:n]).max() < 0.5 * MM
