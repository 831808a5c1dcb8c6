"""Simulator benchmark: physics steps/s, IK time per target, real-time factor with 10 Hz RGB-D.

Run with `make bench` (or `python bench/sim_bench.py --out FILE`); results go to a JSON file.
Quote medians: these machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from llmhrc.core import Pose
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.ik import WholeBodyIK
from llmhrc.robot.sim.robot import SimConfig
from llmhrc.robot.sim.world import World
from llmhrc.robot.targets import hand_rotation
from llmhrc.runtime.reference import run_reference_trial


def bench_steps(seeds: list[int], steps: int = 5000) -> list[float]:
    out = []
    for s in seeds:
        w = World(kitchen.generate(s))
        t = time.perf_counter()
        w.step(steps)
        out.append(steps / (time.perf_counter() - t))
    return out


def bench_ik(n: int = 200) -> list[float]:
    ik = WholeBodyIK(kitchen.BASE_X_MAX)
    rng = np.random.default_rng(0)
    q0 = np.array([0.2, 0.0, 0.0, 0.05, 0.0, 0.0, -np.pi / 2, 0.0])
    times, errors = [], []
    for _ in range(n):
        p = [rng.uniform(0.95, 1.25), rng.uniform(-0.8, 0.8), rng.uniform(0.75, 1.05)]
        yaw = rng.uniform(-0.4, 0.4)
        target = Pose.from_matrix(p, hand_rotation(np.array([np.cos(yaw), np.sin(yaw), 0.0])))
        t = time.perf_counter()
        sol = ik.solve(target, q0)
        times.append(time.perf_counter() - t)
        errors.append(sol.position_error)
    return times, errors


def bench_rtf(task: str, seeds: list[int], render_hz: float | None) -> list[dict[str, float]]:
    rows = []
    frames = [0]

    def count(_frame: object) -> None:
        frames[0] += 1

    for s in seeds:
        frames[0] = 0
        cfg = SimConfig(render_hz=render_hz or 10.0)
        r = run_reference_trial(task, s, config=cfg, on_frame=count if render_hz else None)
        rows.append(
            {
                "seed": s,
                "sim_s": r.sim_seconds,
                "wall_s": r.wall_seconds,
                "rtf": r.sim_seconds / r.wall_seconds,
                "frames": frames[0],
                "success": r.success,
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("bench/results/sim.json"))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--task", default="warm_up_apple")
    args = ap.parse_args()
    seeds = list(range(args.seeds))

    steps = bench_steps(seeds)
    ik_t, ik_e = bench_ik()
    plain = bench_rtf(args.task, seeds, None)
    rgbd = bench_rtf(args.task, seeds, 10.0)
    med = statistics.median
    result = {
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        },
        "physics_steps_per_s_median": round(med(steps)),
        "ik_ms_per_target_median": round(1000 * med(ik_t), 3),
        "ik_ms_per_target_p90": round(1000 * float(np.percentile(ik_t, 90)), 3),
        "ik_position_error_mm_median": round(1000 * med(ik_e), 3),
        "task": args.task,
        "rtf_physics_only_median": round(med(r["rtf"] for r in plain), 2),
        "rtf_with_10hz_rgbd_median": round(med(r["rtf"] for r in rgbd), 2),
        "target_rtf_with_10hz_rgbd": 3.0,
        "runs_physics_only": plain,
        "runs_10hz_rgbd": rgbd,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if not k.startswith("runs")}, indent=2))


if __name__ == "__main__":
    main()
