"""Planner benchmark: plan latency with the embedded llama-server on this machine's cores.

`python bench/planner_bench.py --out bench/results/planner.json [--threads 2] [--reps 2]`.
One command per paper task, each planned ``reps`` times (the server's prompt cache
warms after the first). Reports the server's start time, per-plan latency (repair
round included) and generation speed; medians and p90, not means.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from llmhrc.core import LlmhrcError
from llmhrc.planner.backends import EmbeddedBackend, EmbeddedConfig
from llmhrc.planner.planner import Planner, PlanResult
from llmhrc.robot.sim.tasks import PAPER_TASKS, TASKS, instance


class _Timed(EmbeddedBackend):
    """The embedded backend, keeping every completion's token count and latency."""

    def __init__(self, config: EmbeddedConfig) -> None:
        super().__init__(config)
        self.completions: list = []

    def complete(self, messages, schema=None, max_tokens=1024):
        c = super().complete(messages, schema, max_tokens)
        self.completions.append(c)
        return c


def _p90(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(0.9 * (len(xs) - 1)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("bench/results/planner.json"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--max-tokens", type=int, default=None)
    args = ap.parse_args()

    backend = _Timed(EmbeddedConfig(threads=args.threads))
    t0 = time.perf_counter()
    backend.start()
    startup = time.perf_counter() - t0
    rows = []
    try:
        planner = Planner(backend, max_tokens=args.max_tokens)
        for task_id in PAPER_TASKS:
            inst = instance(task_id, 0)
            for rep in range(args.reps):
                n0 = len(backend.completions)
                t = time.perf_counter()
                try:
                    out = planner.plan(TASKS[task_id].command, inst.scene, inst.goal, inst.open_doors)
                    status = "feasible" if isinstance(out, PlanResult) and out.verdict.feasible else "valid"
                except LlmhrcError as e:
                    status = f"rejected: {str(e)[:80]}"
                cs = backend.completions[n0:]
                tokens = sum(c.completion_tokens or 0 for c in cs)
                gen_s = sum(c.latency_s for c in cs)
                rows.append(
                    {
                        "task": task_id,
                        "rep": rep,
                        "latency_s": time.perf_counter() - t,
                        "requests": len(cs),
                        "tokens": tokens,
                        "tokens_per_s": tokens / gen_s if gen_s else 0.0,
                        "status": status,
                    }
                )
                print(f"{task_id:16s} rep {rep}: {rows[-1]['latency_s']:6.1f} s, {tokens} tokens, {status}")
    finally:
        backend.close()
    lat = [r["latency_s"] for r in rows]
    result = {
        "model": backend.model_name,
        "threads": args.threads,
        "cpus": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "server_start_s": startup,
        "plan_latency_median_s": statistics.median(lat),
        "plan_latency_p90_s": _p90(lat),
        "tokens_per_s_median": statistics.median(r["tokens_per_s"] for r in rows),
        "per_plan": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "per_plan"}, indent=1))


if __name__ == "__main__":
    main()
