"""Stop and e-stop latency: from the request (another thread) to the robot's control step that holds.

Runs the warm-up plan through the Executor and stops it at random moments, with the head camera
rendering (the slowest part of a control step) and without, as fast as possible and paced to real
time (as the web supervisor runs it). Target: < 100 ms.

    python bench/stop_bench.py --trials 20 --out bench/results/stop_latency.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import threading
import time
from pathlib import Path

import numpy as np

from llmhrc.robot.sim.robot import SimConfig, SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.robot.sim.truth import true_scene
from llmhrc.runtime.control import RunControl
from llmhrc.runtime.executor import Executor
from llmhrc.runtime.perceive import TruthPerceiver
from llmhrc.skills.templates import paper_plan


def one(seed: int, delay_s: float, render_hz: float, realtime: float, emergency: bool) -> float | None:
    """One run stopped ``delay_s`` after it started; the robot lives on the run's thread (its renderer)."""
    control = RunControl(realtime=realtime)
    started = threading.Event()

    def run() -> None:
        with SimHSR(TASKS["warm_up_apple"].scene_spec(seed), SimConfig(render_hz=render_hz)) as robot:
            if render_hz >= 1.0:
                robot.on_frame.append(lambda _f: None)
            ex = Executor(robot, TruthPerceiver(), control=control)
            plan = paper_plan("warm_up_apple", true_scene(robot.world))
            started.set()
            ex.run(plan)

    t = threading.Thread(target=run)
    t.start()
    started.wait(60)
    time.sleep(delay_s)
    if emergency:
        control.emergency_stop()
    else:
        control.stop()
    t.join(60)
    return control.stop_latency_ms()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--out", type=Path, default=Path("bench/results/stop_latency.json"))
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    settings = {
        "fast, no rendering": (1e-9, 0.0),
        "fast, camera at 10 Hz": (10.0, 0.0),
        "real time, camera at 5 Hz (web supervisor)": (5.0, 1.0),
    }
    results: dict[str, object] = {}
    for label, (hz, rt) in settings.items():
        lat: list[float] = []
        for k in range(args.trials):
            v = one(k % 3, float(rng.uniform(0.5, 3.0)), hz, rt, emergency=bool(k % 2))
            if v is not None:
                lat.append(v)
        results[label] = {
            "trials": len(lat),
            "median_ms": round(float(np.median(lat)), 3),
            "p90_ms": round(float(np.percentile(lat, 90)), 3),
            "max_ms": round(float(np.max(lat)), 3),
        }
        print(label, results[label])
    doc = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "what": "ms from RunControl.stop()/emergency_stop() in another thread to the robot's control step that held",
        "target_ms": 100.0,
        "results": results,
        "met": all(r["max_ms"] < 100.0 for r in results.values()),  # type: ignore[index]
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
