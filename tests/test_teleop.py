"""Teleoperation: key and message mapping, the recorder's checks and cuts, the driver, the scripted demonstrator."""

import json
import re

import numpy as np
import pytest

from llmhrc.core import Pose
from llmhrc.core.catalog import DOOR_OPEN
from llmhrc.robot.sim.motions import WORKSPACE
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.tasks import TASKS, door_angle
from llmhrc.teleop import (
    MAX_LINEAR,
    BrowserTeleoperator,
    DemonstrationError,
    KeyboardTeleoperator,
    Recorder,
    ScriptedDemonstrator,
    TeleopCommand,
    TeleopMessageError,
    TeleopState,
    drive,
    parse_message,
    segments,
)
from llmhrc.teleop.devices import key_action, parse_keys
from llmhrc.teleop.driver import integrate, to_world

HOME = Pose((0.5, 0.0, 0.8), (0.5, 0.5, 0.5, 0.5))


def _state(t: float = 0.0, width: float = 0.13) -> TeleopState:
    return TeleopState(t, HOME, HOME, width, (0.2, 0.0, 0.0))


# ---------------------------------------------------------------------------- keyboard


def test_terminal_input_is_split_into_keys_including_arrows_space_enter_and_escape():
    assert parse_keys("wA\x1b[A\x1b[D \r\x1bq") == ["w", "a", "up", "left", "space", "enter", "esc", "q"]


def test_each_key_maps_to_one_motion_of_the_hand_in_the_base_frame():
    assert key_action("w").linear == (1.0, 0.0, 0.0) and key_action("s").linear == (-1.0, 0.0, 0.0)
    assert key_action("a").linear == (0.0, 1.0, 0.0) and key_action("d").linear == (0.0, -1.0, 0.0)
    assert key_action("r").linear == (0.0, 0.0, 1.0) and key_action("f").linear == (0.0, 0.0, -1.0)
    assert key_action("left").angular == (0.0, 0.0, 1.0) and key_action("right").angular == (0.0, 0.0, -1.0)
    assert key_action("up").angular[1] < 0 < key_action("down").angular[1]  # pitch
    assert key_action("space").toggle_gripper and key_action("m").mark and key_action("x").done
    assert key_action("esc").done and key_action("7") is None


def test_the_keyboard_teleoperator_moves_while_a_key_is_held_and_toggles_the_gripper():
    now = [0.0]
    typed = ["w"]
    kb = KeyboardTeleoperator(lambda: typed.pop() if typed else "", clock=lambda: now[0], linear_speed=0.1)
    cmd = kb.command(_state())
    assert cmd.frame == "base" and cmd.linear == pytest.approx((0.1, 0.0, 0.0)) and cmd.gripper is None
    now[0] = 0.3  # still within the first press's hold
    assert kb.command(_state()).linear[0] == pytest.approx(0.1)
    now[0] = 1.0  # released: nothing typed for a while
    assert kb.command(_state()).linear == (0.0, 0.0, 0.0)
    typed.append(" ")
    assert kb.command(_state(width=0.13)).gripper == "close"
    typed.append(" ")
    assert kb.command(_state()).gripper == "open"
    typed.append("wa")
    both = kb.command(_state())
    assert both.linear == pytest.approx((0.1, 0.1, 0.0))
    typed.append("mx")
    last = kb.command(_state())
    assert last.mark and last.done


# ---------------------------------------------------------------------------- browser


def test_a_browser_message_becomes_a_command():
    cmd = parse_message('{"vx": 0.05, "vy": -0.02, "vz": 0, "wz": 0.3, "gripper": "close"}')
    assert cmd.linear == (0.05, -0.02, 0.0) and cmd.angular == (0.0, 0.0, 0.3)
    assert cmd.gripper == "close" and cmd.frame == "base" and not cmd.done
    assert parse_message({"gripper": 0.05, "frame": "world", "mark": True}).gripper == 0.05


@pytest.mark.parametrize(
    ("message", "says"),
    [
        ("{not json", "not JSON"),
        ("[1, 2]", "must be a JSON object"),
        ('{"vx": 0.1, "speed": 2}', "unknown key"),
        ('{"vx": "fast"}', "vx (m/s) must be a finite number"),
        ('{"vx": true}', "vx (m/s) must be a finite number"),
        (json.dumps({"vz": 10 * MAX_LINEAR}), "is outside"),
        ('{"wz": 5}', "is outside"),
        ('{"gripper": "squeeze"}', "gripper 'squeeze'"),
        ('{"gripper": 0.5}', "gripper width"),
        ('{"done": "yes"}', "done must be true or false"),
        ('{"frame": "camera"}', "frame must be"),
    ],
)
def test_a_bad_browser_message_is_rejected_saying_what_is_wrong(message, says):
    with pytest.raises(TeleopMessageError, match=re.escape(says)):
        parse_message(message)


def test_the_browser_teleoperator_stops_the_hand_when_messages_stop_and_acts_on_the_gripper_once():
    now = [0.0]
    br = BrowserTeleoperator(timeout_s=0.5, clock=lambda: now[0])
    assert br.command(_state()).linear == (0.0, 0.0, 0.0)  # nothing received yet
    br.feed('{"vx": 0.1, "gripper": "close"}')
    first = br.command(_state())
    assert first.linear == (0.1, 0.0, 0.0) and first.gripper == "close"
    assert br.command(_state()).gripper is None  # once
    now[0] = 0.4
    assert br.command(_state()).linear == (0.1, 0.0, 0.0)
    now[0] = 1.0  # the connection went quiet: stop
    assert br.command(_state()).linear == (0.0, 0.0, 0.0)
    with pytest.raises(TeleopMessageError):
        br.feed('{"vx": 9}')


# ---------------------------------------------------------------------------- recorder


def _record(xs, ts=None, grip=None, cmd=None, z=0.8) -> Recorder:
    rec = Recorder()
    ts = np.arange(len(xs)) * 0.04 if ts is None else ts
    for i, (t, x) in enumerate(zip(ts, xs)):
        g = 0.13 if grip is None else grip[i]
        rec.sample(float(t), Pose((float(x), 0.0, z), HOME.quaternion), g, None if cmd is None else cmd[i])
    return rec


def test_the_recorder_trims_the_still_ends_of_a_demonstration():
    xs = np.r_[np.full(30, 0.5), np.linspace(0.5, 0.7, 50), np.full(40, 0.7)]
    demo = _record(xs).demonstration()
    assert len(demo) == 50  # the motion, from its last still sample to its first still one
    assert demo.times[0] == pytest.approx(30 * 0.04) and demo.duration == pytest.approx(49 * 0.04)
    assert demo.positions[0, 0] == pytest.approx(0.5) and demo.positions[-1, 0] == pytest.approx(0.7)


def test_a_too_short_demonstration_is_rejected_saying_what_to_do():
    xs = np.r_[np.full(20, 0.5), np.linspace(0.5, 0.55, 5), np.full(20, 0.55)]
    with pytest.raises(
        DemonstrationError, match=r"too short: 0\.16 s and 5 samples .* at least 0\.5 s .* demonstrate the whole motion"
    ):
        _record(xs).demonstration()
    with pytest.raises(DemonstrationError, match="no motion"):
        _record(np.full(30, 0.5)).demonstration()


def test_a_demonstration_that_leaves_the_workspace_is_rejected_saying_where():
    top = WORKSPACE[2][1]
    rec = Recorder()
    for i, z in enumerate(np.linspace(1.0, top + 0.2, 60)):
        rec.sample(i * 0.04, Pose((0.5, 0.0, float(z)), HOME.quaternion), 0.13)
    with pytest.raises(DemonstrationError, match=r"leaves the workspace at t=.* z must stay between .* record again"):
        rec.demonstration()


def test_a_demonstration_is_cut_where_the_gripper_closes_or_at_the_operators_marks():
    n = 100
    xs = np.r_[np.linspace(0.5, 0.8, 50), np.full(20, 0.8), np.linspace(0.8, 0.6, 30)]
    cmd = np.r_[np.full(55, 0.13), np.zeros(45)]
    grip = np.r_[np.full(55, 0.13), np.linspace(0.13, 0.022, 5), np.full(40, 0.022)]
    demo = _record(xs, grip=grip, cmd=cmd).demonstration()
    first, second = segments(demo, 2)
    assert first.gripper_command[0] > 0.1 and first.gripper_command[-1] == 0.0  # the approach ends grasping
    assert first.gripper[-1] == pytest.approx(0.022)  # … once the fingers have settled
    assert np.allclose(first.positions[-1], second.positions[0])  # the segments join up
    assert len(first) + len(second) == len(demo) + 1
    rec = _record(xs)
    rec.mark(30 * 0.04)
    a, b = segments(rec.demonstration(), 2)
    assert a.times[-1] == pytest.approx(30 * 0.04) and not a.marks and not b.marks
    with pytest.raises(DemonstrationError, match="mark each boundary"):
        segments(_record(xs).demonstration(), 2)
    assert n == len(xs)


# ---------------------------------------------------------------------------- driver


def test_commands_are_turned_into_the_world_frame_and_clipped_to_the_speed_limits():
    lin, ang = to_world(TeleopCommand(linear=(1.0, 0.0, 0.0), angular=(0.0, 0.0, 0.1)), np.pi / 2)
    assert lin == pytest.approx([0.0, MAX_LINEAR, 0.0]) and ang == pytest.approx([0.0, 0.0, 0.1])
    moved = integrate(HOME, np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, np.pi / 2]), 1.0)
    assert moved.p == pytest.approx([0.6, 0.0, 0.8])
    assert moved.rotation[:, 2] == pytest.approx(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]) @ HOME.rotation[:, 2])


class _Up:
    """A teleoperator that pushes the hand straight up at full speed for a few seconds."""

    name = "up"

    def command(self, state: TeleopState) -> TeleopCommand:
        return TeleopCommand(linear=(0.0, 0.0, 1.0), frame="world", done=state.time > 5.0)


def test_the_driver_holds_the_hand_inside_its_limits_when_pushed_out():
    with SimHSR(TASKS["open_oven"].scene_spec(1)) as robot:
        result = drive(robot, _Up())
        demo = result.recorder.raw()
    assert result.finished and result.limited_ticks > 0
    assert demo.positions[:, 2].max() <= WORKSPACE[2][1] + 0.01
    speeds = np.linalg.norm(np.diff(demo.positions, axis=0), axis=1) / np.diff(demo.times)
    assert speeds.max() <= MAX_LINEAR * 1.2


def test_the_scripted_demonstrator_opens_the_oven_by_teleoperation():
    with SimHSR(TASKS["open_oven"].scene_spec(1)) as robot:
        result = drive(robot, ScriptedDemonstrator(robot.world, "open_oven", seed=1))
        assert result.finished
        assert door_angle(robot.world, "oven") > DOOR_OPEN + 0.1  # pulled down about the bottom hinge
        demo = result.recorder.demonstration()
    approach, opening = segments(demo, 2)  # cut where the gripper closed on the handle
    assert approach.gripper_command[-1] == 0.0 and approach.duration > 3.0 and opening.duration > 3.0


@pytest.mark.parametrize("bad", ["NaN", "true", '"1"'])
def test_the_joystick_and_the_headset_refuse_a_bad_number_in_the_same_words(bad):
    from llmhrc.teleop.vr import parse_vr_message

    with pytest.raises(TeleopMessageError) as joystick:
        parse_message(f'{{"vx": {bad}}}')
    with pytest.raises(TeleopMessageError) as headset:
        parse_vr_message(f'{{"trigger": {bad}}}')
    assert "must be a finite number; got" in str(joystick.value)
    assert "must be a finite number; got" in str(headset.value)


def test_a_teleoperated_hand_held_still_or_moved_back_and_forth_does_not_drift_the_body():
    """The servo IK takes the smallest joint motion: no creep of the base or arm in the null space."""
    with SimHSR(TASKS["open_oven"].scene_spec(0)) as robot:
        pose = robot.commanded_pose()
        q0 = robot.q().copy()
        for _ in range(250):  # the controller held still: 10 s of robot time
            robot.servo(pose, 0.04)
        assert np.abs(robot.q() - q0).max() < 1e-3
        for _ in range(3):  # 10 cm forward and back, three times
            for s in [*np.linspace(0, 0.1, 25), *np.linspace(0.1, 0, 25)]:
                robot.servo(Pose.from_matrix(pose.p + np.array([s, 0.0, 0.0]), pose.rotation), 0.04)
        assert np.linalg.norm(robot.commanded_pose().p - pose.p) < 1e-3
        robot.settle(1.0)  # the servos catch up with the last command
        assert np.abs(robot.q() - q0).max() < 3e-3
