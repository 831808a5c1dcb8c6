"""VR teleoperation without a browser: message checks, the clutch, the dead-man rules, the trigger, the
head, the stereo pair, and a headset's messages driving the simulated HSR through the driver."""

import math
import time

import numpy as np
import pytest

from llmhrc.core import Pose
from llmhrc.robot.sim import hsr_model
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.runtime.stereo_view import StereoView
from llmhrc.teleop import TeleopMessageError, TeleopState, drive
from llmhrc.teleop.devices import BrowserTeleoperator
from llmhrc.teleop.vr import VRTeleoperator, WithVR, parse_vr_message

HOME = Pose((0.5, 0.0, 0.8), (0.5, 0.5, 0.5, 0.5))


def _state(yaw: float = 0.0, p: tuple[float, float, float] = (0.5, 0.0, 0.8)) -> TeleopState:
    pose = Pose(p, (0.5, 0.5, 0.5, 0.5))
    return TeleopState(0.0, pose, pose, 0.13, (0.0, 0.0, yaw))


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _msg(**kw: object) -> dict:
    return {"active": True, "tracked": True, "head": [0, 0], "hand": [0.0, 1.2, -0.3], "grip": False, **kw}


@pytest.mark.parametrize(
    ("message", "says"),
    [
        ("[1, 2]", "must be a JSON object"),
        ('{"hand": [0, 1]}', "hand must be a list of 3 numbers"),
        ('{"hand": [0, 1, 9]}', "outside"),
        ('{"head": [200, 0]}', "outside"),
        ('{"trigger": 1.5}', "trigger = 1.5 is outside"),
        ('{"grip": 1}', "grip must be true or false"),
        ('{"fly": true}', "unknown key(s) fly"),
        ('{"hand": [0, NaN, 0]}', "finite"),
        ('{"scale": 50}', "scale = 50 is outside"),
        ('{"hand_q": [0, 0, 0, 0.5]}', "must be a unit quaternion"),
        ("{", "not JSON"),
    ],
)
def test_a_bad_vr_message_is_refused_saying_what_is_wrong(message, says):
    with pytest.raises(TeleopMessageError, match=None) as e:
        parse_vr_message(message)
    assert says in str(e.value)


def test_the_hand_follows_the_controller_only_while_the_grip_is_held_in_the_robots_frame():
    clock = Clock()
    vr = VRTeleoperator(clock=clock)
    vr.feed(_msg(grip=False))
    assert vr.command(_state()).position is None  # no grip: the hand holds
    vr.feed(_msg(grip=True))
    assert vr.command(_state()).position == pytest.approx((0.5, 0.0, 0.8))  # the squeeze anchors here
    # 10 cm forward (-z in XR), 5 cm to the right (+x), 2 cm up (+y)
    vr.feed(_msg(grip=True, hand=[0.05, 1.22, -0.4]))
    assert vr.command(_state()).position == pytest.approx((0.6, -0.05, 0.82))
    # with the base turned 90 degrees left, forward is the world's +y
    vr2 = VRTeleoperator(clock=clock, scale=2.0)
    vr2.feed(_msg(grip=True))
    vr2.command(_state(yaw=math.pi / 2))
    vr2.feed(_msg(grip=True, hand=[0.0, 1.2, -0.4]))
    assert vr2.command(_state(yaw=math.pi / 2)).position == pytest.approx((0.5, 0.2, 0.8))
    # let go, move the controller back, squeeze again: the hand does not jump back
    vr.feed(_msg(grip=False, hand=[0.0, 1.2, -0.3]))
    assert vr.command(_state(p=(0.6, -0.05, 0.82))).position is None
    vr.feed(_msg(grip=True, hand=[0.0, 1.2, -0.3]))
    assert vr.command(_state(p=(0.6, -0.05, 0.82))).position == pytest.approx((0.6, -0.05, 0.82))


def test_the_hand_turns_as_the_controller_turns_since_the_squeeze_in_the_robots_frame():
    from llmhrc.core.geometry import axis_angle, rot_z, rotation_angle

    q0 = [0.0, 0.0, 0.0, 1.0]
    yaw30 = [0.0, math.sin(math.radians(15)), 0.0, math.cos(math.radians(15))]  # 30 degrees about XR up
    for base_yaw in (0.0, 1.0):
        vr = VRTeleoperator(clock=Clock())
        vr.feed(_msg(grip=True, hand_q=q0))
        assert np.allclose(np.reshape(vr.command(_state(yaw=base_yaw)).rotation, (3, 3)), HOME.rotation)
        vr.feed(_msg(grip=True, hand_q=yaw30))
        got = np.reshape(vr.command(_state(yaw=base_yaw)).rotation, (3, 3))
        # a turn about the vertical is the same turn about the world's vertical, whatever the heading
        assert rotation_angle(got, rot_z(math.radians(30)) @ HOME.rotation) < 1e-9
    # tilting the controller forward (about XR x, to the right) turns the hand about the robot's -y
    vr = VRTeleoperator(clock=Clock())
    vr.feed(_msg(grip=True, hand_q=q0))
    vr.command(_state())
    vr.feed(_msg(grip=True, hand_q=[math.sin(math.radians(-10)), 0.0, 0.0, math.cos(math.radians(-10))]))
    got = np.reshape(vr.command(_state()).rotation, (3, 3))
    assert rotation_angle(got, axis_angle([0.0, -1.0, 0.0], math.radians(-20)) @ HOME.rotation) < 1e-9


def test_the_hand_holds_when_vr_is_left_tracking_is_lost_or_messages_stop():
    clock = Clock()
    vr = VRTeleoperator(clock=clock, timeout_s=0.5)
    for cut in ({"active": False}, {"tracked": False}, {"hand": None}):
        vr.feed(_msg(grip=True))
        vr.command(_state())
        vr.feed({**_msg(grip=True, hand=[0.0, 1.2, -0.5]), **cut})
        cmd = vr.command(_state())
        assert cmd.position is None and cmd.linear == (0.0, 0.0, 0.0), cut
    vr.feed(_msg(grip=True))
    vr.command(_state())
    vr.feed(_msg(grip=True, hand=[0.0, 1.2, -0.5]))
    clock.t = 0.6  # silence: the websocket is slow or gone
    assert vr.command(_state()).position is None and not vr.active
    # messages come again, the grip still held and the trigger pulled meanwhile: the same squeeze goes on
    vr.feed(_msg(grip=True, hand=[0.0, 1.2, -0.5], trigger=1.0))
    cmd = vr.command(_state())
    assert cmd.gripper == "close" and cmd.position == pytest.approx((0.7, 0.0, 0.8))


def test_the_head_follows_the_headset_and_the_trigger_sets_the_gripper_once_it_moves():
    vr = VRTeleoperator(clock=Clock())
    vr.feed(_msg(head=[30.0, -20.0], trigger=0.0))
    cmd = vr.command(_state())
    assert cmd.head == pytest.approx((math.radians(30), math.radians(-20)))
    assert cmd.gripper is None  # entering VR changes nothing
    vr.feed(_msg(trigger=1.0))
    assert vr.command(_state()).gripper == "close"
    assert vr.command(_state()).gripper is None  # once
    vr.feed(_msg(trigger=0.5))
    assert vr.command(_state()).gripper == pytest.approx(0.5 * 0.13, abs=1e-3)
    vr.feed(_msg(trigger=0.0))
    assert vr.command(_state()).gripper == "open"
    vr.feed(_msg(mark=True))
    vr.feed(_msg())
    assert vr.command(_state()).mark  # a press between two ticks still counts
    vr.feed(_msg(done=True))
    assert vr.command(_state()).done


def test_the_browser_joystick_drives_while_no_headset_is_in_vr():
    clock = Clock()
    vr, pad = VRTeleoperator(clock=clock), BrowserTeleoperator(clock=clock)
    both = WithVR(vr, pad)
    pad.feed({"vx": 0.1})
    assert both.command(_state()).linear == (0.1, 0.0, 0.0)
    vr.feed(_msg(grip=True))
    cmd = both.command(_state())
    assert cmd.linear == (0.0, 0.0, 0.0) and cmd.position is not None  # the headset has it
    pad.feed({"mark": True})
    assert both.command(_state()).mark


def test_the_simulated_hsr_has_the_hsr_b_stereo_pair_and_renders_it_on_demand():
    with SimHSR(TASKS["open_oven"].scene_spec(0)) as robot:
        m, d = robot.world.model, robot.world.data
        left, right = (d.cam_xpos[m.camera(n).id] for n in hsr_model.STEREO_CAMERAS)
        assert np.linalg.norm(left - right) == pytest.approx(0.14, abs=1e-6)  # the HSR-B's baseline
        got: list = []
        robot.on_stereo.append(lambda a, b: got.append((a, b)))
        robot.settle(0.5)
        assert len(got) == pytest.approx(0.5 * robot.config.stereo_hz, abs=1)
        a, b = got[-1]
        assert a.shape == b.shape == (480, 640, 3) and a.std() > 10
        assert np.abs(a.astype(int) - b.astype(int)).mean() > 1.0  # two viewpoints, not one image twice
        robot.on_stereo.clear()
        robot.settle(0.3)
        assert len(got) == pytest.approx(0.5 * robot.config.stereo_hz, abs=1)  # nobody looks: no rendering


def test_the_stereo_view_renders_only_while_vr_messages_come():
    with SimHSR(TASKS["open_oven"].scene_spec(0)) as robot:
        view = StereoView(robot, lambda: np.zeros((480, 640, 3), np.uint8), idle_s=2.0)
        assert view.jpeg()[0] == 0  # the head camera until the pair renders
        view.touch()
        robot.settle(0.2)
        n, data = view.jpeg()
        assert n >= 2 and data[:2] == b"\xff\xd8"
        time.sleep(3.5)  # no message since: the view lets go
        assert not view.attached and robot.on_stereo == []


def test_a_headset_drives_the_simulated_hand_and_head_through_the_driver():
    clock = Clock()
    vr = VRTeleoperator(clock=clock, timeout_s=1e9)

    class Script:
        """The controller squeezed, moved 10 cm forward over 1 s, the headset turned 30 degrees left."""

        name = "vr-script"

        def __init__(self) -> None:
            self.k = 0

        def command(self, state):
            self.k += 1
            f = min(1.0, self.k / 25)
            vr.feed(_msg(grip=True, hand=[0.0, 1.2, -0.3 - 0.1 * f], head=[30.0 * f, -20.0 * f]))
            cmd = vr.command(state)
            return cmd if self.k < 60 else type(cmd)(done=True)

    with SimHSR(TASKS["open_oven"].scene_spec(0)) as robot:
        x0 = robot.end_effector_pose().p.copy()
        drive(robot, Script())
        moved = robot.end_effector_pose().p - x0
        yaw = robot.base_pose()[2]
        forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        assert float(moved @ forward) == pytest.approx(0.10, abs=0.01)
        pan, tilt = robot.world.joint("head_pan"), robot.world.joint("head_tilt")
        assert math.degrees(pan) == pytest.approx(30.0, abs=2.0) and math.degrees(tilt) == pytest.approx(-20.0, abs=2.0)


def test_at_a_pause_mid_motion_the_headset_still_turns_the_head_and_sees_while_the_rest_holds():
    import threading

    from llmhrc.runtime.control import RunControl

    with SimHSR(TASKS["open_oven"].scene_spec(0)) as robot:
        control = RunControl(realtime=1.0)  # as a person watches
        control.attach(robot)
        view = StereoView(robot, lambda: None, idle_s=60.0)
        control.while_held.append(view.step_while_held)
        base, lift = robot.viewpoint()
        out: list = []  # the lift 25 cm up: a motion long enough to pause in the middle of

        def move() -> None:  # on its own thread, as the session's worker: it renders, so it closes
            out.append(robot.move_viewpoint(base, lift + 0.25))
            robot.close()

        th = threading.Thread(target=move)
        th.start()
        time.sleep(0.2)
        control.pause()
        assert control.wait_held(5.0)
        assert th.is_alive()  # held mid-motion
        held_q, held_t = robot.q(), robot.time
        time.sleep(0.3)
        assert robot.time == held_t  # nobody in VR: the pause stands exactly still

        pan, tilt = math.radians(30.0), math.radians(-20.0)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:  # a headset's messages at 30 Hz
            view.touch((pan, tilt))
            time.sleep(1 / 30)
        assert math.degrees(robot.world.joint("head_pan")) == pytest.approx(30.0, abs=2.0)
        assert math.degrees(robot.world.joint("head_tilt")) == pytest.approx(-20.0, abs=2.0)
        assert view.count >= 10  # the pair is still rendered for the eyes
        assert np.abs(robot.q() - held_q).max() < 2e-3  # base and arm hold
        assert robot.time > held_t

        control.resume()
        th.join(30)
        assert out and out[0].ok
        assert robot.viewpoint()[1] == pytest.approx(lift + 0.25, abs=0.01)  # finished where it was going


def test_serve_https_makes_a_self_signed_certificate_once_that_a_client_can_verify(tmp_path, monkeypatch):
    import ssl
    import threading
    import urllib.request

    import uvicorn

    from conftest import free_port
    from llmhrc.ui.tls import CertificateError, certificate

    monkeypatch.setenv("LLMHRC_HOME", str(tmp_path))
    cert, key = certificate(None, None, "127.0.0.1")
    assert cert.read_bytes().startswith(b"-----BEGIN CERTIFICATE") and oct(key.stat().st_mode)[-3:] == "600"
    made = cert.stat().st_mtime_ns
    assert certificate(None, None, "127.0.0.1") == (cert, key) and cert.stat().st_mtime_ns == made  # kept
    with pytest.raises(CertificateError, match="give both --cert and --key"):
        certificate(cert, None, "127.0.0.1")
    (tmp_path / "bad.pem").write_text("hello")
    with pytest.raises(CertificateError, match="is not PEM"):
        certificate(tmp_path / "bad.pem", key, "127.0.0.1")

    async def app(scope, receive, send):
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"secure"})

    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            app, host="127.0.0.1", port=port, ssl_certfile=str(cert), ssl_keyfile=str(key), log_level="error"
        )
    )
    threading.Thread(target=server.run, daemon=True).start()
    try:
        ctx = ssl.create_default_context(cafile=str(cert))  # trusted once, as a headset's browser would
        deadline = time.monotonic() + 10
        while not server.started and time.monotonic() < deadline:
            time.sleep(0.05)
        with urllib.request.urlopen(f"https://127.0.0.1:{port}/", context=ctx, timeout=5) as r:
            assert r.read() == b"secure"
    finally:
        server.should_exit = True
