"""The DMP bounds' budget: peak memory and time of the largest rollout any stored or imported DMP may ask for.

``llmhrc.dmp.discrete`` caps a rollout at ``MAX_SAMPLES`` samples (and a demonstration at as many, over at
most ``MAX_DURATION_S``). This measures, with ``tracemalloc`` (which sees numpy's buffers), the peak memory
of a 7-D pose + gripper rollout at that cap and at a few smaller sizes, and its median time; the module's
docstring states the budget this confirms. Run ``python bench/dmp_memory_bench.py --out FILE``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np

from llmhrc.dmp import CartesianDMP, PoseTrajectory
from llmhrc.dmp.discrete import MAX_DURATION_S, MAX_SAMPLES

BUDGET_MB = 60.0  # what llmhrc.dmp.discrete states for a rollout at MAX_SAMPLES


def fitted(duration: float) -> CartesianDMP:
    t = np.linspace(0.0, duration, 500)
    s = t / duration
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    pos = np.stack([0.4 * mj, 0.05 * mj, 0.1 * np.sin(np.pi * mj)], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    return CartesianDMP(n_basis=15).fit_trajectory(PoseTrajectory(t, pos, quat, gripper=0.1 - 0.07 * mj))


def measure(samples: int, repeats: int) -> dict[str, float]:
    duration = MAX_DURATION_S
    dmp = fitted(duration)
    dt = duration / (samples - 1)
    times = []
    for _ in range(repeats):  # timed without tracemalloc, which slows every allocation
        t0 = time.perf_counter()
        out = dmp.rollout(duration=duration, dt=dt)
        times.append(time.perf_counter() - t0)
        assert len(out.times) == samples
    tracemalloc.start()
    dmp.rollout(duration=duration, dt=dt)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"samples": samples, "peak_mb": round(peak / 2**20, 1), "median_s": round(statistics.median(times), 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results/dmp_memory.json"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = [measure(n, args.repeats) for n in (1_000, 10_000, 50_000, MAX_SAMPLES)]
    top = rows[-1]
    doc = {
        "what": "peak memory (tracemalloc) and median time of one CartesianDMP rollout with gripper",
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "max_samples": MAX_SAMPLES,
        "budget_mb": BUDGET_MB,
        "within_budget": top["peak_mb"] <= BUDGET_MB,
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    for r in rows:
        print(f"{r['samples']:>7} samples: peak {r['peak_mb']:6.1f} MB, median {r['median_s'] * 1000:7.1f} ms")
    print(f"budget {BUDGET_MB:g} MB at {MAX_SAMPLES} samples: {'met' if doc['within_budget'] else 'EXCEEDED'}")


if __name__ == "__main__":
    main()
