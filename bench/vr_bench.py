"""VR teleoperation measured end to end: headless Chromium with IWER (the WebXR emulator) in the
supervisor's "Enter VR", on a real teaching session of the simulated HSR, on loopback.

* controller pose -> robot hand command: from the page sending a VR message (its clock) to the
  teleoperation driver turning it into the hand's command (the same machine's clock);
* the control loop: driver ticks per wall second while a person is in VR;
* stereo frames per eye reaching the page (uploaded to the XR texture), 640x480 each;
* the simulation's speed with the stereo pair rendering, side by side with it off: simulated seconds
  per wall second, free-running (its headroom) and paced while teaching (it must keep 1x).

    python bench/vr_bench.py --seconds 20 --out bench/results/vr.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
os.environ.setdefault("MUJOCO_GL", "egl")


def free_running(seconds: float) -> dict:
    """Simulated seconds per wall second of the HSR's control loop, stereo off and on, interleaved."""
    from llmhrc.robot.sim.robot import SimHSR
    from llmhrc.robot.sim.tasks import TASKS

    out: dict[str, list[float]] = {"off": [], "on": []}
    with SimHSR(TASKS["open_oven"].scene_spec(0)) as robot:
        robot.stereo_frames()  # the renderer made before timing
        for _ in range(3):
            for mode in ("off", "on"):
                robot.on_stereo[:] = [lambda a, b: None] if mode == "on" else []
                t0, s0 = time.perf_counter(), robot.time
                robot.settle(seconds)
                out[mode].append((robot.time - s0) / (time.perf_counter() - t0))
    return {m: round(float(np.median(v)), 2) for m, v in out.items()}


def in_browser(seconds: float) -> dict:
    from playwright.sync_api import sync_playwright

    from llmhrc.teleop import vr as vrmod
    from test_ui_browser import CHROMIUM, CHROMIUM_FLAGS, PLAN_TIMEOUT_MS, RUN_TIMEOUT_MS, TOKEN, _serve, expect
    from test_vr_browser import DEVICE, IWER, _wait_until

    uses: dict[int, float] = {}
    ticks: list[float] = []
    original = vrmod.VRTeleoperator.command

    def command(self, state):  # the driver's tick: which message it turned into the hand's command
        ticks.append(time.monotonic())
        if self.last_seq is not None and self.last_seq not in uses:
            uses[self.last_seq] = time.time()
        return original(self, state)

    vrmod.VRTeleoperator.command = command  # type: ignore[method-assign]
    work = Path("out/vr_bench")
    work.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p, _serve("open_oven", work / f"served-{os.getpid()}") as (url, session):
        ctx = p.chromium.launch_persistent_context(
            str(work / f"profile-{os.getpid()}"), executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
        )
        page = ctx.pages[0] if ctx.pages else ctx.new_page()
        page.add_init_script(path=str(IWER))
        page.add_init_script(script=DEVICE)
        page.goto(f"{url}/?token={TOKEN}")
        state = page.locator("#state")
        page.fill("#chat-input", "open the oven")
        page.press("#chat-input", "Enter")
        expect(state).to_have_attribute("data-state", "review", timeout=PLAN_TIMEOUT_MS)
        page.click("#btn-approve")
        expect(state).to_have_attribute("data-state", "needs_help", timeout=RUN_TIMEOUT_MS)
        page.click("#help-bar [data-option=teach]")
        expect(state).to_have_attribute("data-state", "teaching", timeout=20_000)

        def robot_rate(window: float) -> float:
            t0, s0 = time.perf_counter(), session.robot.time
            time.sleep(window)
            return (session.robot.time - s0) / (time.perf_counter() - t0)

        paced_off = robot_rate(min(seconds, 10.0))  # teaching, nobody in VR: no stereo rendering
        expect(page.locator("#btn-vr")).to_be_enabled(timeout=10_000)
        page.click("#btn-vr")
        _wait_until(page, "vr.session !== null && vr.images > 0", 30.0)
        page.evaluate(
            """(() => { window.vrSent = {}; const send = vrSend;
                 window.vrSend = (m) => {
                   if (m.seq) vrSent[m.seq] = performance.timeOrigin + performance.now();
                   send(m);
                 };
                 xrdev.controllers.right.updateButtonValue('squeeze', 1); })()"""
        )
        ticks.clear()
        images0, frames0, t0 = page.evaluate("vr.images"), page.evaluate("vr.frames"), time.monotonic()
        s0 = session.robot.time
        while time.monotonic() - t0 < seconds:  # the controller draws a slow 10 cm circle
            a = (time.monotonic() - t0) * 1.0
            page.evaluate(
                f"xrdev.controllers.right.position.set({0.2 + 0.05 * np.cos(a)}, {1.2 + 0.05 * np.sin(a)}, -0.3)"
            )
            time.sleep(0.05)
        wall = time.monotonic() - t0
        paced_on = (session.robot.time - s0) / wall
        images, frames = page.evaluate("vr.images") - images0, page.evaluate("vr.frames") - frames0
        sent = {int(k): v / 1000.0 for k, v in page.evaluate("vrSent").items()}
        ctx.close()
    vrmod.VRTeleoperator.command = original  # type: ignore[method-assign]
    lat = [uses[s] - sent[s] for s in sent if s in uses]
    tick_hz = (len(ticks) - 1) / (ticks[-1] - ticks[0]) if len(ticks) > 1 else 0.0
    return {
        "seconds": round(wall, 1),
        "controller_to_command_ms": {
            "median": round(float(np.median(lat)) * 1000, 1),
            "p90": round(float(np.percentile(lat, 90)) * 1000, 1),
            "messages_used": len(lat),
            "messages_sent": len(sent),
        },
        "control_loop_hz": round(tick_hz, 1),
        "xr_frames_hz": round(frames / wall, 1),
        "stereo_frames_per_eye_hz": round(images / wall, 1),
        "stereo_resolution_per_eye": [640, 480],
        "sim_speed_paced": {"stereo_off": round(paced_off, 3), "stereo_on": round(paced_on, 3)},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=Path("bench/results/vr.json"))
    a = ap.parse_args()
    t0 = time.perf_counter()
    res: dict = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    res["sim_speed_free_running"] = free_running(3.0)
    print("free running", res["sim_speed_free_running"], flush=True)
    res["browser"] = in_browser(a.seconds)
    print("browser", res["browser"], flush=True)
    res["bench_wall_s"] = round(time.perf_counter() - t0, 1)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
