"""The robot over ROS 2, against the same robot in process, side by side on one machine.

* warm_up_apple on SEEDS seeds: `llmhrc run "warm up the apple" --yes` in process, and the same
  through `llmhrc sim ros2-bridge` + `llmhrc run --robot ros2` (two processes over DDS); success
  and wall time of each (the CLI's whole run, model loading included, in both).
* roast_apple on SEEDS seeds through the bridge, with the oven skill taught over ROS on the first
  seed (the scripted person at Ros2Robot) and replayed from the library on the others.
* Camera frames bridge -> Ros2Robot's subscriptions: latency (publish to arrival, one clock) and
  frames lost, 640x480 RGB + depth at 10 Hz, reliable QoS, for FRAME_S seconds.
* Stop over ROS: from the request to the bridge's acknowledgement that the joints hold, STOPS times.

    python bench/ros2_bench.py --seeds 5 --out bench/results/ros2.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).with_name("llmhrc")


def _env(domain: int) -> dict[str, str]:
    return {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }


def _run(args: list[str], env: dict[str, str], timeout: float = 900) -> tuple[dict, float]:
    t0 = time.perf_counter()
    p = subprocess.run(
        [str(BIN), "run", *args, "--yes", "--json"], env=env, capture_output=True, text=True, timeout=timeout
    )
    wall = time.perf_counter() - t0
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    out = json.loads(lines[-1]) if lines else {"final": f"no outcome (rc {p.returncode})", "success": False}
    return out, wall


def _over_ros(task: str, seed: int, command: str, library: Path, runs: Path, domain: int) -> tuple[dict, float]:
    env = _env(domain)
    bridge = subprocess.Popen(
        [str(BIN), "sim", "ros2-bridge", "--task", task, "--seed", str(seed)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    up = threading.Event()

    def drain() -> None:  # its messages (stderr) are read to the end, so that it never blocks on them
        assert bridge.stderr is not None
        for line in bridge.stderr:
            if line.startswith("serving"):
                up.set()
        up.set()

    threading.Thread(target=drain, daemon=True).start()
    try:
        up.wait(60)  # "serving …": the robot is up, as a real one would be; the clock starts
        return _run(["--robot", "ros2", command, "--library", str(library), "--runs-dir", str(runs)], env)
    finally:
        bridge.terminate()
        bridge.wait(20)


def tasks(seeds: int, work: Path) -> dict:
    rows = []
    for seed in range(seeds):
        lib = work / f"warm_{seed}.sqlite"
        a, wa = _run(
            ["warm up the apple", "--seed", str(seed), "--library", str(lib), "--runs-dir", str(work)], _env(30)
        )
        b, wb = _over_ros("warm_up_apple", seed, "warm up the apple", lib, work, 31 + seed)
        rows.append(
            {
                "seed": seed,
                "in_process": {"success": a.get("success"), "wall_s": round(wa, 2)},
                "ros2": {"success": b.get("success"), "wall_s": round(wb, 2), "reason": b.get("reason")},
            }
        )
        print("warm_up_apple", rows[-1], flush=True)
    roast = []
    lib = work / "roast.sqlite"  # taught over ROS on the first seed, replayed on the others
    for seed in range(seeds):
        out, wall = _over_ros("roast_apple", seed, "roast the apple", lib, work, 50 + seed)
        roast.append(
            {"seed": seed, "success": out.get("success"), "wall_s": round(wall, 2), "reason": out.get("reason")}
        )
        print("roast_apple", roast[-1], flush=True)
    # wall time only where both sides did the whole task (a refusal ends a run early)
    both = [r for r in rows if r["in_process"]["success"] and r["ros2"]["success"]]
    ip = [r["in_process"]["wall_s"] for r in both]
    ros = [r["ros2"]["wall_s"] for r in both]
    return {
        "warm_up_apple": rows,
        "warm_up_apple_success": {
            "in_process": sum(bool(r["in_process"]["success"]) for r in rows),
            "ros2": sum(bool(r["ros2"]["success"]) for r in rows),
            "of": seeds,
        },
        "wall_s_median": {"in_process": float(np.median(ip)), "ros2": float(np.median(ros)), "seeds": len(both)},
        "wall_ratio_median": round(float(np.median(np.array(ros) / np.array(ip))), 3),
        "roast_apple": roast,
        "roast_apple_success": {"ros2": sum(bool(r["success"]) for r in roast), "of": seeds},
    }


_LISTENER = """
import json, sys, time, threading
from llmhrc.runtime.setup import ros2_task
robot, world = ros2_task()
got = []
robot.link.on_image.append(lambda rgb, stamp, wall: got.append((rgb, stamp, wall)))
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[1])
k = 0
while time.monotonic() < end:  # the head sweeps the table: new frames to render, as in a scan
    robot.look_at((1.3, -0.6 + 1.2 * (k % 2), 0.8))
    k += 1
robot.close()
print(json.dumps(got))
"""


def frames(seconds: float, domain: int) -> dict:
    """Every RGB-D pair the bridge publishes, matched to its arrival at Ros2Robot's subscriptions in
    publication order (one clock, time.monotonic); the head sweeps, so frames are rendered anew."""
    from llmhrc.robot.ros2.bridge import SimBridge
    from llmhrc.robot.ros2.mapping import Ros2Mapping
    from llmhrc.runtime.setup import sim_task

    os.environ.update(_env(domain))
    robot, _ = sim_task("warm_up_apple", 0)
    bridge = SimBridge(robot, Ros2Mapping(domain_id=domain), task="warm_up_apple", seed=0)

    def serve() -> None:
        try:
            bridge.run()
        finally:
            robot.close()  # on the thread that rendered: its GL context is current there

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        p = subprocess.Popen([sys.executable, "-c", _LISTENER, str(seconds)], env=_env(domain), stdout=subprocess.PIPE,
                             text=True)  # fmt: skip
        assert p.stdout is not None
        p.stdout.readline()  # ready: count from here
        t_ready = time.monotonic()
        got = json.loads(p.communicate(timeout=seconds + 120)[0].strip().splitlines()[-1])
    finally:
        bridge.shutdown()
        th.join(10)
    t_end = max((w for _, _, w in got), default=t_ready)
    by_stamp: dict[float, list[float]] = {}
    for stamp, wall in bridge.frames:
        by_stamp.setdefault(round(stamp, 6), []).append(wall)
    arrivals: dict[tuple[bool, float], list[float]] = {}
    for is_rgb, stamp, wall in got:
        arrivals.setdefault((bool(is_rgb), round(stamp, 6)), []).append(wall)
    sent, lat = [], []
    for stamp, walls_sent in by_stamp.items():  # the n-th frame of a stamp arrives as the n-th of it
        rgb, depth = sorted(arrivals.get((True, stamp), [])), sorted(arrivals.get((False, stamp), []))
        for n, wall in enumerate(sorted(walls_sent)):
            if not t_ready + 0.5 <= wall <= t_end - 0.5:
                continue
            sent.append((stamp, wall))
            if n < len(rgb) and n < len(depth):
                lat.append(max(rgb[n], depth[n]) - wall)
    sent.sort(key=lambda x: x[1])
    walls = [w for _, w in sent]
    return {
        "seconds": round(walls[-1] - walls[0], 1) if walls else 0.0,
        "frames_sent": len(sent),
        "frames_received": len(lat),
        "frames_lost": len(sent) - len(lat),
        "rate_hz": round((len(walls) - 1) / (walls[-1] - walls[0]), 2) if len(walls) > 1 else 0.0,
        "latency_ms_median": round(float(np.median(lat)) * 1000, 2) if lat else None,
        "latency_ms_p90": round(float(np.percentile(lat, 90)) * 1000, 2) if lat else None,
        "latency_ms_max": round(float(np.max(lat)) * 1000, 2) if lat else None,
    }


def stops(n: int, domain: int) -> dict:
    from llmhrc.runtime.setup import ros2_task

    env = _env(domain)
    os.environ.update(env)
    bridge = subprocess.Popen(
        [str(BIN), "sim", "ros2-bridge", "--task", "warm_up_apple"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rng = random.Random(0)
    lat = []
    try:
        robot, world = ros2_task()
        scene = world.known_scene()
        targets = ["apple", "microwave_handle", "oven_handle"]  # each a long move from init
        for i in range(n):
            out: list = []
            th = threading.Thread(target=lambda t=targets[i % 3], o=out: o.append(robot.move_to_position(t, scene)))
            start, deadline = robot.time, time.monotonic() + 10
            th.start()
            under_way = rng.uniform(0.2, 1.0)  # robot seconds into the motion (up to 10x real time)
            while robot.time < start + under_way and th.is_alive() and time.monotonic() < deadline:
                time.sleep(0.002)
            asked = time.perf_counter()
            robot.stop_event.set()
            th.join(30)
            seen = robot.stop_observed_at()
            if out and out[0].failure is not None and seen is not None:
                lat.append(seen - asked)
            robot.reset_stop()
            robot.move_to_position("init", scene)
        robot.close()
    finally:
        bridge.terminate()
        bridge.wait(20)
    return {
        "stops": len(lat),
        "of": n,
        "latency_ms_median": round(float(np.median(lat)) * 1000, 2),
        "latency_ms_p90": round(float(np.percentile(lat, 90)) * 1000, 2),
        "latency_ms_max": round(float(np.max(lat)) * 1000, 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--frame-seconds", type=float, default=30.0)
    ap.add_argument("--stops", type=int, default=20)
    ap.add_argument("--skip-tasks", action="store_true")
    ap.add_argument("--work", type=Path, default=Path("out/ros2_bench"))
    ap.add_argument("--out", type=Path, default=Path("bench/results/ros2.json"))
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    for f in a.work.glob("*.sqlite"):
        f.unlink()
    t0 = time.perf_counter()
    res: dict = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    res["frames"] = frames(a.frame_seconds, 70)
    print("frames", res["frames"], flush=True)
    res["stop"] = stops(a.stops, 71)
    print("stop", res["stop"], flush=True)
    if not a.skip_tasks:
        res.update(tasks(a.seeds, a.work))
    res["bench_wall_s"] = round(time.perf_counter() - t0, 1)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
