"""The robot model matches the HSR-B's public kinematics and the camera's geometry is right."""

import mujoco
import numpy as np
import pytest

from llmhrc.robot.sim import hsr_model, kitchen
from llmhrc.robot.sim.camera import intrinsics
from llmhrc.robot.sim.robot import SimHSR

# (lower, upper) from shared/reference/hsr_kinematics.md
HSR_B_LIMITS = {
    "arm_lift": (0.0, 0.69),
    "torso_lift": (0.0, 0.345),
    "arm_flex": (-2.62, 0.0),
    "arm_roll": (-2.09, 3.84),
    "wrist_flex": (-1.92, 1.22),
    "wrist_roll": (-1.92, 3.67),
    "head_pan": (-3.84, 1.75),
    "head_tilt": (-1.57, 0.52),
}


@pytest.fixture(scope="module")
def robot():
    with SimHSR(kitchen.generate(0)) as r:
        yield r


@pytest.mark.parametrize(("joint", "limits"), HSR_B_LIMITS.items())
def test_joint_limits_are_the_hsr_b_figures(robot, joint, limits):
    m = robot.model
    assert np.allclose(m.jnt_range[m.joint(joint).id], limits)


def test_joint_axes_follow_the_hsr_b_layout(robot):
    m = robot.model
    axes = {
        "arm_lift": (0, 0, 1),
        "arm_flex": (0, -1, 0),
        "arm_roll": (0, 0, 1),
        "wrist_flex": (0, -1, 0),
        "wrist_roll": (0, 0, 1),
        "head_pan": (0, 0, 1),
        "head_tilt": (0, -1, 0),
    }
    for j, ax in axes.items():
        assert np.allclose(m.jnt_axis[m.joint(j).id], ax), j


def test_torso_follows_the_arm_lift_at_half_speed(robot):
    q = robot.q()
    q[3] = 0.4
    assert robot._track([q]).ok
    assert robot.world.joint("arm_lift") == pytest.approx(0.4, abs=0.005)
    assert robot.world.joint("torso_lift") == pytest.approx(0.2, abs=0.005)


def test_camera_has_xtion_like_intrinsics():
    k = intrinsics()
    assert k[0, 0] == pytest.approx(577.3, abs=0.5) and k[0, 0] == k[1, 1]
    assert (k[0, 2], k[1, 2]) == (319.5, 239.5)


def test_camera_frame_gives_rgb_depth_and_segmentation():
    robot = SimHSR(kitchen.generate(0))
    robot.look_at(robot.world.site_pos("microwave_handle"))
    f = robot.camera_frame(segmentation=True)
    assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (480, 640) and 0.3 < float(np.median(f.depth)) < 5.0
    assert f.segmentation is not None and ("microwave_handle", "microwave_handle") in f.instances.values()
    handle_id = next(i for i, v in f.instances.items() if v[0] == "microwave_handle")
    assert (f.segmentation == handle_id).sum() > 30
    robot.close()


def test_deprojecting_a_pixel_lands_on_the_object_it_shows():
    """Eq. 1 and 2 of the paper with the frame's K and T_c^w recover the handle's world position."""
    robot = SimHSR(kitchen.generate(0))
    handle = robot.world.site_pos("microwave_handle")
    robot.look_at(handle)
    f = robot.camera_frame()
    t_wc = np.linalg.inv(f.T_cw)
    pc = t_wc[:3, :3] @ handle + t_wc[:3, 3]
    u, v = (f.K @ (pc / pc[2]))[:2]
    d = float(f.depth[round(v), round(u)])
    p_c = d * np.linalg.inv(f.K) @ np.array([round(u), round(v), 1.0])
    p_w = f.T_cw[:3, :3] @ p_c + f.T_cw[:3, 3]
    robot.close()
    # the pixel shows the handle bar's surface, within its radius of the axis
    assert np.linalg.norm(p_w - handle) < 0.02


def test_gripper_opens_to_the_hsr_gap(robot):
    assert robot.gripper_control("open").ok
    assert robot.gripper_width() == pytest.approx(2 * hsr_model.FINGER_MAX, abs=0.003)


def test_physics_step_is_two_milliseconds_with_elliptic_cones(robot):
    m = robot.model
    assert m.opt.timestep == 0.002 and m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
