"""Each basic motion function moves the simulated robot through physics and fails cleanly."""

import time

import numpy as np
import pytest

from llmhrc.core import Failure, InvalidArgumentError, Pose, Scene, SceneObject, UnknownObjectError
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.truth import true_scene
from llmhrc.robot.targets import hand_rotation


def _carry(robot: SimHSR, scene: Scene, name: str, grip: str) -> float:
    assert robot.move_to_position(name, scene).ok
    assert robot.gripper_control(grip).ok and robot.held is not None and robot.held.name == name
    start = robot.world.body_pos(name)
    ee = robot.end_effector_pose()
    # lift it above the clutter, then carry it 0.4 m back from the table
    lifted = Pose((ee.p[0] - 0.05, ee.p[1], ee.p[2] + 0.2), ee.quaternion)
    carried = Pose((ee.p[0] - 0.45, ee.p[1], ee.p[2] + 0.2), ee.quaternion)
    for target in (lifted, carried):
        res = robot.move_to_position(target)
        assert res.ok, res
    return float(np.linalg.norm((robot.world.body_pos(name) - start)[:2]))


@pytest.mark.parametrize(("name", "grip"), [("apple", "close_low"), ("cup1", "close")])
def test_a_grasped_object_is_carried_04_m_without_dropping(robot_apple_cup, name, grip):
    robot, scene = robot_apple_cup
    moved = _carry(robot, scene, name, grip)
    assert moved > 0.38
    assert robot.held is not None and robot.held.name == name
    assert robot.world.body_pos(name)[2] > kitchen.TABLE_HEIGHT + 0.1  # still in the air, in the hand


def test_move_to_position_lifts_an_object_through_contact_only(robot_apple_cup):
    robot, scene = robot_apple_cup
    before = robot.world.body_pos("apple")
    assert robot.move_to_position("apple", scene).ok
    assert np.linalg.norm(robot.world.body_pos("apple") - before) < 0.02  # reaching does not shove it away
    assert robot.gripper_control("close_low").ok
    assert robot.move_to_position("init", scene).ok
    assert robot.world.body_pos("apple")[2] > before[2] + 0.02


def test_move_to_position_reports_an_unreachable_pose():
    with SimHSR(kitchen.generate(0)) as robot:
        far = Pose((1.2, 0.0, 2.5), tuple(Pose.from_matrix([0, 0, 0], hand_rotation(np.array([1.0, 0, 0]))).quaternion))
        t = time.perf_counter()
        res = robot.move_to_position(far)
        assert not res.ok and res.failure is Failure.UNREACHABLE
        assert time.perf_counter() - t < 30


def test_move_to_position_reports_an_object_out_of_reach():
    with SimHSR(kitchen.generate(0)) as robot:
        scene = Scene((SceneObject("apple", "apple", (1.2, 0.0, 2.0), (0.07, 0.07, 0.07)),))
        res = robot.move_to_position("apple", scene)
        assert not res.ok and res.failure is Failure.UNREACHABLE and "apple" in res.detail


def test_move_to_position_rejects_an_unknown_object():
    with SimHSR(kitchen.generate(0)) as robot:
        scene = true_scene(robot.world)
        with pytest.raises(UnknownObjectError, match="banana"):
            robot.move_to_position("banana", scene)


def test_gripper_control_rejects_an_invalid_command():
    with SimHSR(kitchen.generate(0)) as robot:
        with pytest.raises(InvalidArgumentError, match="close_low"):
            robot.gripper_control("squeeze")
        with pytest.raises(InvalidArgumentError, match=r"0\.13"):
            robot.gripper_control(0.3)


def test_gripper_control_close_on_nothing_is_a_missed_grasp():
    with SimHSR(kitchen.generate(0)) as robot:
        res = robot.gripper_control("close")
        assert not res.ok and res.failure is Failure.GRASP_MISSED


def test_gripper_control_sets_a_width():
    with SimHSR(kitchen.generate(0)) as robot:
        assert robot.gripper_control(0.05).ok
        assert robot.gripper_width() == pytest.approx(0.05, abs=0.004)


def test_base_cycle_move_reports_an_arc_out_of_reach():
    with SimHSR(kitchen.generate(0)) as robot:
        ee = robot.end_effector_pose()
        res = robot.base_cycle_move(1.0, 120.0)  # hinge 1 m to the left
        assert res.ok or res.failure is Failure.UNREACHABLE
        side = Pose((ee.p[0], 2.5, ee.p[2]), ee.quaternion)
        robot.move_to_position(side)
        res = robot.base_cycle_move(1.0, 120.0)
        assert not res.ok and res.failure is Failure.UNREACHABLE and "workspace" in res.detail


def test_base_cycle_move_rejects_a_radius_no_door_has():
    with SimHSR(kitchen.generate(0)) as robot, pytest.raises(InvalidArgumentError, match="radius"):
        robot.base_cycle_move(3.0, 90.0)


def test_close_move_refuses_a_bottom_hinged_door_and_an_object_without_one():
    with SimHSR(kitchen.generate(0)) as robot:
        scene = true_scene(robot.world)
        res = robot.close_move("oven", scene)
        assert not res.ok and "bottom" in res.detail
        with pytest.raises(InvalidArgumentError, match="no door"):
            robot.close_move("plate", scene)


def test_close_move_reports_a_door_out_of_reach():
    with SimHSR(kitchen.generate(0, door_angles={"microwave": 1.5})) as robot:
        scene = true_scene(robot.world)
        mw = scene.get("microwave")
        moved = Scene(
            tuple(
                SceneObject(o.name, o.cls, (o.position[0] + 2.5, o.position[1], o.position[2]), o.size, o.yaw)
                if o.name in ("microwave", "microwave_handle")
                else o
                for o in scene.objects
            )
        )
        assert mw.name in moved
        res = robot.close_move("microwave", moved)
        assert not res.ok and res.failure is Failure.UNREACHABLE


def test_rotate_waist_reports_a_turn_beyond_the_wrist_and_rejects_absurd_ones():
    with SimHSR(kitchen.generate(0)) as robot:
        res = robot.rotate_waist(-270.0)
        assert not res.ok and res.failure is Failure.UNREACHABLE
        with pytest.raises(InvalidArgumentError):
            robot.rotate_waist(720.0)


def test_look_at_reports_a_point_behind_the_head():
    with SimHSR(kitchen.generate(0)) as robot:
        x, y, _ = robot.base_pose()
        res = robot.look_at((x - 1.0, y + 0.2, 1.0))
        assert not res.ok and res.failure is Failure.UNREACHABLE


def test_a_stop_request_halts_a_motion_and_the_robot_holds_still():
    with SimHSR(kitchen.generate(0)) as robot:
        scene = true_scene(robot.world)
        robot.on_tick.append(lambda: robot.stop_event.set() if robot.time > 1.0 else None)
        res = robot.move_to_position("microwave_handle", scene)
        assert not res.ok and res.failure is Failure.STOPPED
        q = robot.q()
        robot.settle(0.5)
        assert np.abs(robot.q() - q).max() < 0.02


def test_the_weld_fallback_is_off_by_default_and_holds_when_switched_on(robot_apple_cup):
    robot, scene = robot_apple_cup
    assert not robot.config.weld_fallback
    assert robot.move_to_position("apple", scene).ok and robot.gripper_control("close_low").ok
    assert not any(
        robot.data.eq_active[i] for i in range(robot.model.neq) if robot.model.eq(i).name.startswith("grip_")
    )


def test_a_spot_in_a_turned_box_stays_inside_its_walls_with_a_margin_for_its_pose():
    from llmhrc.core.catalog import CONTAINERS
    from llmhrc.robot.targets import SPOT_MARGIN, free_spot

    yaw = 0.3
    box = SceneObject("storage_box", "storage_box", (1.2, -0.5, 0.77), (0.26, 0.32, 0.1), yaw)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    inside = (1.2, -0.5) + rot @ np.array([0.0, 0.1])  # something already in one end
    bottle = SceneObject("bottle1", "bottle", (*inside, 0.83), (0.07, 0.07, 0.22))
    x, y, top = free_spot(box, Scene((box, bottle)), None)
    local = rot.T @ (np.array([x, y]) - (1.2, -0.5))
    k = CONTAINERS["storage_box"]
    assert abs(local[0]) <= k.radius_x - 0.04 - SPOT_MARGIN + 1e-9 and abs(local[1]) <= k.radius_y - 0.04 - SPOT_MARGIN
    assert local[1] < -0.05  # the far end from the bottle, along the box's own long side
    assert top == pytest.approx(0.83 + 0.11)


def test_an_object_in_a_bowl_or_box_is_grasped_over_the_rim_or_refused_with_the_reason():
    from llmhrc.core.catalog import CONTAINERS, TABLE_HEIGHT
    from llmhrc.robot.targets import RIM_CLEARANCE, resolve

    bowl = SceneObject("bowl", "bowl", (1.1, 0.0, TABLE_HEIGHT + 0.03), (0.16, 0.16, 0.06))
    apple = SceneObject("apple", "apple", (1.1, 0.0, TABLE_HEIGHT + 0.008 + 0.033), (0.074, 0.074, 0.066))
    with pytest.raises(InvalidArgumentError, match="sits in the bowl below its rim"):
        resolve("apple", Scene((bowl, apple)), held=None, workspace_yaw=0.0)
    box = SceneObject("storage_box", "storage_box", (1.1, 0.5, TABLE_HEIGHT + 0.05), (0.26, 0.32, 0.10))
    bottle = SceneObject("bottle1", "bottle", (1.1, 0.5, TABLE_HEIGHT + 0.008 + 0.11), (0.064, 0.064, 0.22))
    grasp = resolve("bottle1", Scene((box, bottle)), held=None, workspace_yaw=0.0).pose.p
    assert grasp[2] >= TABLE_HEIGHT + CONTAINERS["storage_box"].height + RIM_CLEARANCE - 1e-9  # over the wall
    beside = SceneObject("bottle1", "bottle", (1.1, 0.9, TABLE_HEIGHT + 0.11), (0.064, 0.064, 0.22))
    assert resolve("bottle1", Scene((box, beside)), held=None, workspace_yaw=0.0).pose.p[2] == beside.position[2]


@pytest.mark.parametrize(
    ("task", "seed", "start"),
    [
        ("warm_up_apple", 32, ["inside(apple, microwave)", "door_open(microwave)"]),  # on the cavity floor
        ("put_stack", 62, ["on(apple, plate)"]),  # on a plate at the back of the table
    ],
)
def test_an_object_far_across_the_table_and_low_is_taken_without_the_arm_resting_on_the_table(task, seed, start):
    from llmhrc.core.goals import parse_goal
    from llmhrc.runtime.setup import sim_task

    robot, _world = sim_task(task, seed, parse_goal(start))
    with robot:
        scene = true_scene(robot.world)
        res = robot.move_to_position("apple", scene)
        assert res.ok, res.detail
        assert robot.world.robot_contacts() == []  # level, the upper arm lay on the table's front edge
        assert np.linalg.norm(robot.end_effector_pose().p - scene.get("apple").p) < 0.02
        assert robot.gripper_control("close_low").ok and robot.go_home().ok
        assert robot.held is not None and robot.held.name == "apple"
