"""VR teleoperation in a real browser: headless Chromium with Meta's WebXR emulation runtime (IWER,
installed from npm by the Makefile, injected by the test only) driving the supervisor's "Enter VR" on a
real teaching session of the simulated HSR.
"""

from __future__ import annotations

import io
import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from llmhrc.teleop import TeleopState
from test_ui_browser import (
    RUN_TIMEOUT_MS,
    TOKEN,
    _approve_until_help,
    _serve,
    _wait_until,
    expect,
)

ROOT = Path(__file__).resolve().parents[1]
IWER = Path(os.environ.get("LLMHRC_IWER", ROOT / ".venv" / "iwer" / "node_modules" / "iwer" / "build" / "iwer.min.js"))
if not IWER.is_file():
    pytest.skip(
        f"no IWER at {IWER}: `make test` installs it from npm (npm install iwer@2.5.0)", allow_module_level=True
    )

DEVICE = """
window.xrdev = new IWER.XRDevice(IWER.metaQuest3, { stereoEnabled: true });
window.xrdev.installRuntime({ forceInstall: true });
window.xrdev.controllers.right.position.set(0.2, 1.2, -0.3);
"""
SCREENSHOT = ROOT / "docs" / "vr.png"


def _frames(page, n: int) -> None:
    """Wait for ``n`` more XR frames (the XR loop's pace varies on shared cores: count frames, not time)."""
    start = page.evaluate("vr.frames")
    _wait_until(page, f"vr.frames >= {start + n}", 30.0)


def _controller(page, x: float, y: float, z: float) -> None:
    page.evaluate(f"xrdev.controllers.right.position.set({x}, {y}, {z})")


def _button(page, name: str, value: float) -> None:
    page.evaluate(f"xrdev.controllers.right.updateButtonValue('{name}', {value})")


def _settle(session, seconds: float = 1.0) -> None:
    """Let the robot follow for ``seconds`` of its own time (the simulator runs at real time here)."""
    t0 = session.robot.time
    deadline = time.monotonic() + 30
    while session.robot.time < t0 + seconds and time.monotonic() < deadline:
        time.sleep(0.05)


def _head_at(session, pan: float, tilt: float) -> None:
    """Wait until the robot's head has turned to ``pan``, ``tilt`` (degrees, within 1) and stopped."""
    w = session.robot.world
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        if abs(math.degrees(w.joint("head_pan")) - pan) < 1 and abs(math.degrees(w.joint("head_tilt")) - tilt) < 1:
            _settle(session, 0.3)
            return
        time.sleep(0.05)
    raise AssertionError(f"the head did not turn to {pan}, {tilt}")


def _eyes(page) -> list[list[float]]:
    """Each eye's viewport read back from the XR framebuffer: a 4 x 4 grid of mean RGB, per eye."""
    return page.evaluate(
        """() => new Promise((done) => vr.session.requestAnimationFrame((t, frame) => {
          const gl = vr.gl, layer = vr.session.renderState.baseLayer;
          const pose = frame.getViewerPose(vr.refSpace);
          gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
          gl.useProgram(vr.program.program);
          gl.bindTexture(gl.TEXTURE_2D, vr.texture);
          const out = [];
          for (const view of pose.views) {
            const vp = layer.getViewport(view);
            gl.viewport(vp.x, vp.y, vp.width, vp.height);
            gl.uniform1f(vr.program.eye, view.eye === "right" ? 1.0 : 0.0);
            gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
            const px = new Uint8Array(vp.width * vp.height * 4);
            gl.readPixels(vp.x, vp.y, vp.width, vp.height, gl.RGBA, gl.UNSIGNED_BYTE, px);
            const grid = [];
            for (let gy = 3; gy >= 0; gy--) for (let gx = 0; gx < 4; gx++) {  // rows top first
              let s = [0, 0, 0], n = 0;
              for (let y = Math.floor(gy * vp.height / 4); y < (gy + 1) * vp.height / 4; y += 4)
                for (let x = Math.floor(gx * vp.width / 4); x < (gx + 1) * vp.width / 4; x += 4) {
                  const i = (y * vp.width + x) * 4; s[0] += px[i]; s[1] += px[i + 1]; s[2] += px[i + 2]; n++;
                }
              grid.push(...s.map((v) => v / n));
            }
            out.push(grid);
          }
          done(out);
        }))"""
    )


def _xr_picture(page, step: int = 3) -> np.ndarray:
    """What the headset shows, both eyes side by side, read back from the XR framebuffer (every ``step``-th pixel)."""
    w, h, flat = page.evaluate(
        f"""() => new Promise((done) => vr.session.requestAnimationFrame((t, frame) => {{
          const gl = vr.gl, layer = vr.session.renderState.baseLayer;
          vrFrame(t, frame);  // draw this frame now, then read it
          const W = layer.framebufferWidth, H = layer.framebufferHeight;
          const px = new Uint8Array(W * H * 4);
          gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
          gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, px);
          const out = [];
          for (let y = 0; y < H; y += {step}) for (let x = 0; x < W; x += {step}) {{
            const i = (y * W + x) * 4; out.push(px[i], px[i + 1], px[i + 2]);
          }}
          done([Math.ceil(W / {step}), Math.ceil(H / {step}), out]);
        }}))"""
    )
    return np.asarray(flat, np.uint8).reshape(h, w, 3)[::-1]  # GL rows start at the bottom


def _grid(img: np.ndarray) -> list[float]:
    h, w = img.shape[:2]
    return [
        float(v)
        for gy in range(4)
        for gx in range(4)
        for v in img[gy * h // 4 : (gy + 1) * h // 4, gx * w // 4 : (gx + 1) * w // 4].reshape(-1, 3).mean(0)
    ]


def _with_headset(page):
    """``page`` with the emulated Quest (IWER) and its scripted device loaded before the page's own."""
    page.add_init_script(path=str(IWER))
    page.add_init_script(script=DEVICE)
    return page


def _teach(page, state) -> None:
    page.click("#help-bar [data-option=teach]")
    expect(state).to_have_attribute("data-state", "teaching", timeout=20_000)


def _enter_vr(page) -> None:
    expect(page.locator("#btn-vr")).to_be_enabled(timeout=10_000)
    page.click("#btn-vr")


def test_a_person_in_vr_turns_the_head_moves_the_hand_with_the_clutch_and_closes_the_gripper(tab, tmp_path):
    from PIL import Image

    page = _with_headset(tab.page)
    with _serve("open_oven", tmp_path / "served") as (url, session):
        state = _approve_until_help(page, url, "open the oven")
        _teach(page, state)
        assert not session.stereo.attached  # nobody in VR: the pair is not rendered

        _enter_vr(page)
        _wait_until(page, "vr.session !== null && vr.images > 0", 30.0)
        _frames(page, 10)
        deadline = time.monotonic() + 15
        while session.stereo.count == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert session.stereo.attached and session.stereo.count > 0  # rendered now, for the headset
        _wait_until(page, "vr.lastFrame > 0", 15.0)  # the pair itself on the texture, not the head camera

        # the stereo pair reaches both eyes: each eye shows its own half of the pair
        _head_at(session, 0.0, 0.0)  # entering VR turned the head to the headset's (ahead): now still
        r = page.request.get(f"{url}/api/stereo.jpg", headers={"Authorization": f"Bearer {TOKEN}"})
        pair = np.asarray(Image.open(io.BytesIO(r.body())).convert("RGB"))
        half = pair.shape[1] // 2
        left_img, right_img = _grid(pair[:, :half]), _grid(pair[:, half:])
        _wait_until(page, f"vr.lastFrame >= {int(r.headers['x-frame'])}", 10.0)  # that pair or a later one
        left_eye, right_eye = (np.array(e) for e in _eyes(page))
        if os.environ.get("LLMHRC_SCREENSHOT"):
            Image.fromarray(_xr_picture(page)).save(SCREENSHOT)
        assert np.abs(left_eye - left_img).mean() < 12 and np.abs(right_eye - right_img).mean() < 12
        assert np.abs(left_eye - left_img).mean() < np.abs(left_eye - right_img).mean()
        assert np.abs(right_eye - right_img).mean() < np.abs(right_eye - left_img).mean()

        # the headset turned 30 degrees left and 20 down: the robot's head follows, within 2 degrees
        page.evaluate(
            "(() => { const q = IWER.eulerToQuat({ yaw: 30, pitch: -20, roll: 0 }); "
            "xrdev.quaternion.set(q.x, q.y, q.z, q.w); })()"
        )
        _frames(page, 5)
        _settle(session, 1.5)
        w = session.robot.world
        assert math.degrees(w.joint("head_pan")) == pytest.approx(30.0, abs=2.0)
        assert math.degrees(w.joint("head_tilt")) == pytest.approx(-20.0, abs=2.0)

        # the controller 10 cm forward without the grip: the hand stays
        robot = session.robot
        p0 = robot.end_effector_pose().p.copy()
        _controller(page, 0.2, 1.2, -0.4)
        _frames(page, 10)
        _settle(session, 1.0)
        assert np.linalg.norm(robot.end_effector_pose().p - p0) < 0.01
        # with the grip held, back to where it was and then 10 cm forward: the hand 10 cm forward
        _button(page, "squeeze", 1.0)
        _frames(page, 5)
        _controller(page, 0.2, 1.2, -0.5)
        _frames(page, 10)
        _settle(session, 1.5)
        yaw = robot.base_pose()[2]
        moved = robot.end_effector_pose().p - p0
        forward = float(moved @ np.array([np.cos(yaw), np.sin(yaw), 0.0]))
        assert forward == pytest.approx(0.10, abs=0.01), moved
        assert abs(float(moved @ np.array([-np.sin(yaw), np.cos(yaw), 0.0]))) < 0.01

        # the trigger closes the gripper
        assert robot.gripper_target() > 0.05
        _button(page, "trigger", 1.0)
        _frames(page, 5)
        _settle(session, 0.5)
        assert robot.gripper_target() == pytest.approx(0.0, abs=1e-6)

        # leaving VR mid-motion: the hand holds where it is
        _controller(page, 0.2, 1.5, -0.5)  # 30 cm up: takes over a second at the speed limit
        _frames(page, 2)
        page.evaluate("vr.session.end()")
        _wait_until(page, "vr.session === null", 10.0)
        _settle(session, 0.3)
        at_exit = robot.commanded_pose().p.copy()
        _settle(session, 1.0)
        assert np.linalg.norm(robot.commanded_pose().p - at_exit) < 0.005, "the hand kept going after leaving VR"
        assert robot.end_effector_pose().p[2] < p0[2] + 0.28  # it did not reach the controller's goal
        assert session.status().state == "teaching"  # the demonstration goes on, from the joystick
    assert not tab.errors, tab.errors


def test_at_a_pause_the_headset_still_turns_the_robots_head_and_both_eyes_see_while_the_arm_holds(tab, tmp_path):
    page = _with_headset(tab.page)
    with _serve("warm_up_apple", tmp_path / "served") as (url, session):
        state = page.locator("#state")
        page.goto(f"{url}/?token={TOKEN}")
        expect(page.locator("#conn")).to_have_text("live")
        session.control.realtime = 1.0  # a person watching: the run is still going when they pause it
        page.fill("#chat-input", "warm up the apple")
        page.press("#chat-input", "Enter")
        expect(state).to_have_attribute("data-state", "review", timeout=RUN_TIMEOUT_MS)
        page.click("#btn-approve")
        expect(state).to_have_attribute("data-state", "running", timeout=RUN_TIMEOUT_MS)
        time.sleep(1.0)
        page.click("#btn-pause")
        expect(state).to_have_attribute("data-state", "paused", timeout=20_000)
        robot = session.robot
        assert session.control.wait_held(10.0)
        q_held, t_held = robot.q(), robot.time

        _enter_vr(page)
        _wait_until(page, "vr.session !== null && vr.images > 0", 30.0)
        page.evaluate(
            "(() => { const q = IWER.eulerToQuat({ yaw: 30, pitch: -20, roll: 0 }); "
            "xrdev.quaternion.set(q.x, q.y, q.z, q.w); })()"
        )
        _frames(page, 10)
        _head_at(session, 30.0, -20.0)
        _wait_until(page, "vr.lastFrame > 0", 15.0)  # the stereo pair, rendered at the pause, on the texture
        assert robot.time > t_held and np.abs(robot.q() - q_held).max() < 2e-3  # the arm and base hold
        assert session.status().state == "paused"
        page.evaluate("vr.session.end()")
        _wait_until(page, "vr.session === null", 10.0)
        session.control.realtime = 0.0  # the rest as fast as the machine can
        page.click("#btn-resume")
        expect(state).to_have_attribute("data-state", re.compile("^(done|needs_help|failed)$"), timeout=RUN_TIMEOUT_MS)
        assert state.get_attribute("data-state") == "done" and session.status().success  # it went on as planned
    assert not tab.errors, tab.errors


def _replay(page, session, demo: str, seed: int) -> None:
    """A person's whole demonstration through the emulated controller: the scripted demonstrator says
    where the hand should go; the controller is moved there (grip held), its trigger pulled to grasp,
    A pressed at its marks and B at the end. The robot gets only what the page sends."""
    from llmhrc.core.geometry import mat_to_quat, rot_z
    from llmhrc.teleop import ScriptedDemonstrator
    from llmhrc.teleop.driver import integrate, to_world
    from llmhrc.teleop.vr import XR_TO_BASE

    robot = session.robot
    person = ScriptedDemonstrator(robot.world, demo, seed=seed)
    c0 = np.array([0.2, 1.2, -0.3])
    _controller(page, *c0)
    page.evaluate("xrdev.controllers.right.quaternion.set(0, 0, 0, 1)")
    _frames(page, 3)
    target = robot.commanded_pose()  # the squeeze anchors here
    _button(page, "squeeze", 1.0)
    _frames(page, 3)
    p0, r0 = target.p.copy(), target.rotation.copy()
    axes = rot_z(robot.base_pose()[2]) @ XR_TO_BASE  # XR -> the world, at the squeeze
    t_prev = robot.time
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        state = TeleopState(robot.time, robot.end_effector_pose(), target, robot.gripper_width(), robot.base_pose())
        cmd = person.command(state)
        dt = float(np.clip(state.time - t_prev, 0.02, 0.12))
        t_prev = state.time
        if cmd.gripper is not None or cmd.mark or cmd.done:  # the person waits until the hand is there
            until = time.monotonic() + 5
            while np.linalg.norm(robot.commanded_pose().p - target.p) > 0.003 and time.monotonic() < until:
                time.sleep(0.02)
        if cmd.gripper is not None:  # then pulls the trigger, or lets go, and sees the gripper go
            closing = cmd.gripper in ("close", "close_low")
            _button(page, "trigger", 1.0 if closing else 0.0)
            until = time.monotonic() + 5
            while (robot.gripper_target() > 0.01) == closing and time.monotonic() < until:
                time.sleep(0.02)
        if cmd.mark or cmd.done:
            button = "a-button" if cmd.mark else "b-button"
            _button(page, button, 1.0)
            _frames(page, 3)
            _button(page, button, 0.0)
            if cmd.done:
                _button(page, "squeeze", 0.0)
                return
        lin, ang = to_world(cmd, state.base[2])
        target = integrate(target, lin, ang, dt)
        xr_p = c0 + axes.T @ (target.p - p0)
        w, x, y, z = mat_to_quat(axes.T @ (target.rotation @ r0.T) @ axes)
        page.evaluate(
            f"(() => {{ const c = xrdev.controllers.right; c.position.set({xr_p[0]}, {xr_p[1]}, {xr_p[2]}); "
            f"c.quaternion.set({x}, {y}, {z}, {w}); }})()"
        )
        time.sleep(0.02)
    raise AssertionError(f"the {demo} demonstration did not end within 240 s")


def test_an_oven_opening_taught_through_the_vr_controller_is_saved_and_roast_apple_succeeds_with_it(tab, tmp_path):
    page = _with_headset(tab.page)
    with _serve("roast_apple", tmp_path / "served") as (url, session):
        state = _approve_until_help(page, url, "roast the apple")
        expect(page.locator("#help-text")).to_contain_text("open")
        _teach(page, state)
        _enter_vr(page)
        _wait_until(page, "vr.session !== null && vr.images > 0", 30.0)

        _replay(page, session, "open_oven", seed=0)
        expect(state).to_have_attribute("data-state", re.compile("^(teach_review|needs_help)$"), timeout=RUN_TIMEOUT_MS)
        chat = page.locator("#chat-log .msg").all_inner_texts()[-3:]
        assert state.get_attribute("data-state") == "teach_review", f"the demonstration was not taken: {chat}"
        expect(page.locator("#teach-segments")).to_contain_text("dmp_publish(open_oven_handle)")
        _button(page, "a-button", 1.0)  # A in review: save
        _frames(page, 3)
        _button(page, "a-button", 0.0)
        page.evaluate("vr.session.end()")
        expect(page.locator(".msg-teach").last).to_contain_text("open_oven_handle", timeout=RUN_TIMEOUT_MS)
        assert any(s.name.startswith("open_oven_handle") for s in session.taught_skills())

        # the rest of the task; a step the basic library cannot do either is shown by the scripted person
        for _ in range(3):
            expect(state).to_have_attribute(
                "data-state", re.compile("^(done|needs_help|failed)$"), timeout=RUN_TIMEOUT_MS
            )
            if state.get_attribute("data-state") != "needs_help":
                break
            asked = page.locator("#help-text").inner_text()
            page.select_option("#teach-demonstrator", "scripted")
            page.click("#help-bar [data-option=teach]")
            expect(state).not_to_have_attribute("data-state", "needs_help", timeout=20_000)
            expect(state).to_have_attribute(
                "data-state", re.compile("^(teach_review|needs_help)$"), timeout=RUN_TIMEOUT_MS
            )
            chat = page.locator("#chat-log .msg").all_inner_texts()[-4:]
            assert state.get_attribute("data-state") == "teach_review", f"asked: {asked}; then: {chat}"
            page.click("#btn-teach-save")
            expect(state).not_to_have_attribute("data-state", "teach_review", timeout=RUN_TIMEOUT_MS)
        expect(state).to_have_attribute("data-state", "done")
        expect(page.locator(".msg-ok").last).to_contain_text("Success")
        assert session.status().success
        expect(page.locator("#plan-tree")).to_contain_text("dmp_publish(open_oven_handle")
    assert not tab.errors, tab.errors
