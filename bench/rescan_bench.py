"""Rescan benchmark: what tiling a sub-task's rescans costs and buys, measured trial by trial.

`python bench/rescan_bench.py [--seeds 3 8 13] [--out bench/results/rescan.json]`. Each Table I
trial runs three times back to back, one per way of detecting in the scans after the command's
first (``Detector.for_rescan``): ``tiled`` (the whole frame and all nine tiles, as the first scan),
``untiled`` (the whole frame only) and ``focus`` (the whole frame and the tiles that take in the
sub-task's objects, the default). Back to back, a machine whose speed drifts slows the three alike:
the medians of the per-trial ratios are what to quote. Embedded LLM, YOLO, skills taught once.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from llmhrc.evaluation.runner import shared_llm, teach_library, teach_needed
from llmhrc.evaluation.trials import TrialSettings, TrialSpec, run_trial
from llmhrc.perception.detectors.yolo import YoloOnnxDetector
from llmhrc.planner.defaults import DEFAULT_MODE, default_second_look
from llmhrc.robot.sim.tasks import TASKS

FOCUS = YoloOnnxDetector.for_rescan
VARIANTS = {
    "tiled": lambda self, where=(): self,
    "untiled": lambda self, where=(): FOCUS(self, ()),
    "focus": FOCUS,
}
TABLE_ONE = ("put_stack", "open_microwave", "open_oven", "open_cabinet", "clean_table", "warm_up_apple", "roast_apple")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 8, 13])
    ap.add_argument("--out", type=Path, default=Path("bench/results/rescan.json"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        library = Path(tmp) / "taught.sqlite"
        teach_library(library, teach_needed(TABLE_ONE))
        with shared_llm() as (endpoint, shots, _name):
            settings = TrialSettings(
                llm=endpoint,
                library=str(library),
                shots=shots,
                second_look=default_second_look(DEFAULT_MODE, None, shots),
            )
            for seed in args.seeds:
                for task in TABLE_ONE:
                    spec = TrialSpec(task, seed, hrc=TASKS[task].needs_hrc, settings=settings)
                    for name, fn in VARIANTS.items():
                        YoloOnnxDetector.for_rescan = fn  # type: ignore[method-assign]
                        rec = run_trial(spec)
                        rows.append({"task": task, "seed": seed, "variant": name, "success": rec.success,
                                     "wall_s": rec.wall_s, "execute_s": rec.execute_s})  # fmt: skip
                        print(rows[-1], flush=True)
    YoloOnnxDetector.for_rescan = FOCUS  # type: ignore[method-assign]
    trials = {(r["task"], r["seed"]) for r in rows}
    by = {(r["task"], r["seed"], r["variant"]): r for r in rows}
    summary = {}
    for name in VARIANTS:
        mine = [by[(t, s, name)] for t, s in sorted(trials)]
        summary[name] = {
            "successes": f"{sum(r['success'] for r in mine)} of {len(mine)}",
            "wall_s_sum": round(sum(r["wall_s"] for r in mine), 1),
            "wall_ratio_to_tiled_median": round(
                statistics.median(by[(t, s, name)]["wall_s"] / by[(t, s, "tiled")]["wall_s"] for t, s in trials), 3
            ),
            "execute_ratio_to_tiled_median": round(
                statistics.median(by[(t, s, name)]["execute_s"] / by[(t, s, "tiled")]["execute_s"] for t, s in trials),
                3,
            ),
        }
    result = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "seeds": args.seeds,
        "variants": summary,
        "trials": rows,
        "bench_wall_s": round(time.perf_counter() - t0, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
