"""Teaching by demonstration: the sequence edits, frames, follow's refusals, dmp_publish, teach → library → reuse."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from llmhrc.cli import app
from llmhrc.core import Failure, MotionCall, Pose
from llmhrc.dmp import PoseTrajectory
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.robot.sim.truth import true_scene
from llmhrc.runtime.reference import library_skills, run_reference_trial
from llmhrc.runtime.sequence import door_angle_of, execute_call, target_frame
from llmhrc.runtime.teach import edit_sequence, teach
from llmhrc.skills.dmp_library import DMPLibrary
from llmhrc.skills.templates import close_sequence, open_sequence
from llmhrc.teleop import DemonstrationError, TeleopCommand

runner = CliRunner()
TAUGHT_AT, MOVED_TO = 0, 1  # the oven stands on the robot's left in scene 0, on its right in scene 1


def test_teaching_edits_the_sequence_as_the_paper_does():
    calls, edits = edit_sequence(open_sequence("oven"), ["open_oven_handle", "open_oven_handle_ex"], False)
    assert [str(c) for c in calls] == [
        "dmp_publish(open_oven_handle)",
        "dmp_publish(open_oven_handle_ex)",
        "gripper_control(open)",
        "move_to_position(init)",
    ]
    assert [str(e) for e in edits] == [
        "Replace move_to_position(oven_handle) → dmp_publish(open_oven_handle)",
        "Delete gripper_control(close)",
        "Replace base_cycle_move(0.175, 88) → dmp_publish(open_oven_handle_ex)",
    ]
    calls, edits = edit_sequence(close_sequence("oven"), ["close_oven", "close_oven_ex"], True)
    assert [str(c) for c in calls][:3] == [
        "dmp_publish(close_oven)",
        "dmp_publish(close_oven_ex)",
        "gripper_control(open)",  # the demonstration ended holding the handle
    ]
    assert str(edits[-1]) == "Insert gripper_control(open)"


@pytest.mark.parametrize("appliance", ["oven", "cabinet"])
def test_a_handles_frame_turns_with_its_door(appliance):
    world_spec = kitchen.generate(4, door_angles={appliance: np.radians(30)})
    with SimHSR(world_spec) as robot:
        scene = true_scene(robot.world)
        angle = robot.world.joint(f"{appliance}_door")  # the latch pulls the cabinet's back a little
        assert angle > np.radians(5) and door_angle_of(scene, appliance) == pytest.approx(angle, abs=0.01)
        frame = target_frame(scene, f"{appliance}_handle")
        assert frame.p == pytest.approx(scene.get(f"{appliance}_handle").p)
        fixed = target_frame(scene, appliance).rotation
        assert np.arccos(np.clip(frame.rotation[:, 0] @ fixed[:, 0], -1, 1)) == pytest.approx(angle, abs=0.01)


def _line(robot: SimHSR, end: np.ndarray, seconds: float = 2.0) -> PoseTrajectory:
    start = robot.end_effector_pose()
    s = np.linspace(0.0, 1.0, 40)[:, None]
    pos = start.p + s * (end - start.p)
    return PoseTrajectory(np.linspace(0.0, seconds, 40), pos, np.tile(start.quaternion, (40, 1)), None)


@pytest.mark.parametrize(
    ("end", "failure", "says"),
    [
        ((0.6, 0.0, 1.6), Failure.UNREACHABLE, "outside the workspace"),  # above the workspace
        ((2.2, 0.0, 1.0), Failure.UNREACHABLE, "no joint solution"),  # beyond the table: out of the arm's reach
        ((1.2, 0.0, 0.70), Failure.COLLISION, "would hit table"),  # into the table top
    ],
)
def test_follow_refuses_a_trajectory_it_cannot_do_before_moving(end, failure, says):
    with SimHSR(TASKS["open_oven"].scene_spec(2)) as robot:
        q, t = robot.q(), robot.time
        res = robot.follow(_line(robot, np.array(end)))
        assert not res.ok and res.failure is failure and says in res.detail and "nothing moved" in res.detail
        assert robot.time == t and np.allclose(robot.q(), q)


def test_follow_plays_a_reachable_trajectory_and_its_gripper_events():
    with SimHSR(TASKS["open_oven"].scene_spec(2)) as robot:
        traj = _line(robot, robot.end_effector_pose().p + np.array([0.0, 0.1, 0.05]))
        grip = np.where(np.arange(40) < 20, 0.13, 0.06)  # half way: a commanded width of 6 cm
        res = robot.follow(PoseTrajectory(traj.times, traj.positions, traj.quaternions, grip))
        assert res.ok, res.detail
        assert np.linalg.norm(robot.end_effector_pose().p - traj.positions[-1]) < 0.01
        assert robot.gripper_width() == pytest.approx(0.06, abs=0.005)


def test_dmp_publish_of_an_unknown_skill_fails_with_the_known_ones():
    with SimHSR(TASKS["open_oven"].scene_spec(2)) as robot:
        res = execute_call(robot, MotionCall("dmp_publish", ("open_oven_handle",)), true_scene(robot.world), {})
    assert not res.ok and "no learned skill 'open_oven_handle'" in res.detail and "--library" in res.detail


class _Idle:
    name = "idle"

    def command(self, state):
        return TeleopCommand(done=state.time > 3.0)


def test_teaching_rejects_a_demonstration_without_motion_and_saves_nothing(tmp_path):
    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
        with pytest.raises(DemonstrationError, match="no motion"):
            teach("open_oven", TAUGHT_AT, lib, demonstrator=_Idle())
        assert lib.names() == []


def test_an_oven_skill_taught_in_one_scene_opens_the_oven_where_another_scene_puts_it(tmp_path):
    path = tmp_path / "lib.sqlite"
    specs = [TASKS["open_oven"].scene_spec(s).appliances["oven"] for s in (TAUGHT_AT, MOVED_TO)]
    assert specs[0].y * specs[1].y < 0 and abs(specs[0].y - specs[1].y) > 2.0  # other side of the robot
    res = runner.invoke(app, ["teach", "open_oven", "--seed", str(TAUGHT_AT), "--library", str(path), "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["taught"] and report["success"] and "oven door at" in report["attempt"]
    assert report["skills"] == ["open_oven_handle", "open_oven_handle_ex"]
    with DMPLibrary.open(path) as lib:
        assert lib.sequence_for("open the oven") == tuple(report["sequence"])
        skill = lib.load("open_oven_handle")
        assert skill.grasps and skill.target == "oven_handle" and skill.dmp.n_basis == 15
        assert [str(p) for p in lib.load("open_oven_handle_ex").effects] == ["door_open(oven)"]
        skills = library_skills(lib)
    moved = run_reference_trial("open_oven", MOVED_TO, skills=skills)
    assert moved.success, (moved.reason, moved.failed_call, moved.failure)
    assert not run_reference_trial("open_oven", MOVED_TO).success  # the basic library still cannot
    res = runner.invoke(
        app, ["sim", "run-sequence", "--task", "open_oven", "--seeds", "1", "--start", "3", "--library", str(path)]
    )
    assert res.exit_code == 0 and "1/1 succeeded" in res.output, res.output


def test_a_cabinet_skill_pushes_the_latch_then_swings_the_door_open_in_another_scene(tmp_path):
    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
        report = teach("open_cabinet", TAUGHT_AT, lib)
        assert report.taught and report.success, report.reason
        assert report.skills == ["open_cabinet", "open_cabinet_ex"]  # the paper's names
        skills = library_skills(lib)
    trial = run_reference_trial("open_cabinet", 2, skills=skills)
    assert trial.success, (trial.reason, trial.failed_call)


def test_teaching_what_already_works_teaches_nothing(tmp_path):
    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
        teach("close_oven", TAUGHT_AT, lib)
        again = teach("close_oven", TAUGHT_AT, lib)
    assert not again.taught and again.success and "goal holds" in again.attempt
    assert again.skills == []


def test_follow_starts_where_the_hand_is():
    with SimHSR(TASKS["open_oven"].scene_spec(2)) as robot:
        start = robot.end_effector_pose()
        away = Pose(tuple(start.p + np.array([0.2, 0.0, 0.0])), start.quaternion)
        traj = PoseTrajectory(np.array([0.0, 1.0]), np.array([away.p, away.p]), np.tile(away.quaternion, (2, 1)))
        res = robot.follow(traj)
    assert not res.ok and "starts 200 mm from the hand" in res.detail


class _Arm:
    """A robot with the protocol's motions but no way to put its scene back (a real arm)."""

    time = 0.0

    def close(self):
        pass


def test_a_robot_that_cannot_put_the_scene_back_is_refused_teaching_and_nothing_is_saved(tmp_path):
    from llmhrc.runtime.setup import SimTaskWorld

    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib, SimHSR(TASKS["open_oven"].scene_spec(0)) as sim:
        with pytest.raises(DemonstrationError, match="lacks Snapshots"):
            teach("open_oven", TAUGHT_AT, lib, robot=_Arm(), world=SimTaskWorld(sim, None))
        with pytest.raises(ValueError, match="both a robot and its task world"):
            teach("open_oven", TAUGHT_AT, lib, robot=sim)
        assert lib.names() == []
