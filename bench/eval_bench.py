"""Task-suite benchmark: the whole `llmhrc eval` on this machine, timed.

`python bench/eval_bench.py [--trials 23] [--workers 2] [--mode goal] [--out bench/results/eval.json]`.
Runs what `llmhrc eval --mode M --trials N --workers W` runs (goal mode by default, as
`llmhrc eval`): the paper's
seven tasks × N seeds, plus Table II's basic-library trials (teaching, one embedded llama-server,
YOLO perception), and writes the wall time, the rates of both tables and the per-trial times
per task, the trials that took a second look and the perception misses. The acceptance target is
the paper's 161 trials (N = 23) in ≤ 12 min on 2 cores with ≥ 97% success and no perception miss; with
a smaller N the JSON also holds the full run's time extrapolated from the measured per-trial times.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from llmhrc.evaluation.metrics import by_group, failure_counts, table_one, table_two
from llmhrc.evaluation.paper import PAPER_TABLE_I_TOTAL, row_label
from llmhrc.evaluation.report import write_report
from llmhrc.evaluation.runner import EvalConfig, evaluate
from llmhrc.evaluation.trials import TrialSettings
from llmhrc.planner.defaults import DEFAULT_MODE

TARGET_S = 12 * 60.0  # issue 20: Table I (161 trials) in at most 12 minutes on 2 cores
SUCCESS_TARGET = 0.97  # and at least 157 of its 161 trials succeed
FULL_TRIALS = 23


def _paper(p) -> dict | None:
    if p is None:
        return None
    return {"n": p.trials, "executability": p.executability, "feasibility": p.feasibility, "success": p.success}


def _rows(rows) -> list[dict]:
    return [
        {
            "row": r.label,
            "n": r.n,
            "executability": round(r.rates.executability, 4),
            "feasibility": round(r.rates.feasibility, 4),
            "success": round(r.rates.success_rate, 4),
            "paper": _paper(r.paper),
        }
        for r in rows
    ]


def _task_needs_hrc(task: str) -> bool:
    from llmhrc.robot.sim.tasks import TASKS

    return TASKS[task].needs_hrc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=FULL_TRIALS)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--detector", default="yolo")
    ap.add_argument("--threads", type=int, default=1, help="llama-server threads")
    ap.add_argument("--mode", default=DEFAULT_MODE, help="the planner's mode, as `llmhrc eval --mode`")
    ap.add_argument("--out", type=Path, default=Path("bench/results/eval.json"))
    ap.add_argument("--report", type=Path, default=Path("out/eval_bench"), help="folder for report.md etc.")
    args = ap.parse_args()

    settings = TrialSettings(detector=args.detector, mode=args.mode)
    config = EvalConfig(trials=args.trials, workers=args.workers, settings=settings)
    done = [0]
    t0 = time.perf_counter()

    def tick(rec) -> None:
        done[0] += 1
        print(f"[{time.perf_counter() - t0:6.0f} s] {done[0]:3d} {rec.task} seed {rec.seed}: "
              f"{'ok' if rec.success else rec.failure} ({rec.wall_s:.1f} s)", flush=True)  # fmt: skip

    result = evaluate(
        config,
        provider={"threads": args.threads},
        keep_library=args.report / "taught.sqlite",
        on_record=tick,
        say=lambda m: print(m, flush=True),
    )
    write_report(result.records, args.report, result.meta)
    recs = result.records
    per_task = {}
    for (task, hrc), rs in by_group(recs).items():
        ws = [r.wall_s for r in rs]
        per_task[row_label(task, hrc)] = {
            "n": len(rs),
            "wall_s_median": round(statistics.median(ws), 2),
            "wall_s_max": round(max(ws), 2),
            "wall_s_sum": round(sum(ws), 1),
        }
    trial_s = sum(r.wall_s for r in recs)
    # the run's fixed cost (teaching, server and pool start, the last straggler) and its per-trial part;
    # a full run has 23 trials of each Table I row and the same Table II basic-library trials
    fixed_s = max(0.0, result.wall_s - trial_s / max(args.workers, 1))
    full_trial_s = 0.0
    for (task, hrc), rs in by_group(recs).items():
        in_table_one = hrc == _task_needs_hrc(task)  # else a Table II basic-library trial
        scale = FULL_TRIALS / args.trials if in_table_one else 1.0
        full_trial_s += sum(r.wall_s for r in rs) * scale
    extrapolated = fixed_s + full_trial_s / max(args.workers, 1)
    if args.trials == FULL_TRIALS:
        extrapolated = result.wall_s
    one = [r for r in recs if r.hrc == _task_needs_hrc(r.task)]  # Table I's trials
    doc = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "trials_per_task": args.trials,
        "workers": args.workers,
        "detector": args.detector,
        "trials": len(recs),
        "wall_s": round(result.wall_s, 1),
        "trial_wall_s_sum": round(trial_s, 1),
        "fixed_s_estimate": round(fixed_s, 1),
        "extrapolated_wall_s_for_23_trials": round(extrapolated, 1),
        "target_s": TARGET_S,
        "meets_target": extrapolated <= TARGET_S,
        "success_target": SUCCESS_TARGET,
        "table_one_success": round(sum(r.success for r in one) / max(len(one), 1), 4),
        "table_one_successes": f"{sum(r.success for r in one)} of {len(one)}",
        "perception_misses": [f"{r.task} seed {r.seed}: {r.detail}" for r in recs if r.failure == "perception miss"],
        "looked_again": [f"{r.task} seed {r.seed}: {r.looked_again}" for r in recs if r.looked_again],
        "perceive_s_median": round(statistics.median(r.perceive_s for r in recs), 2) if recs else 0.0,
        "paper_total": {"n": PAPER_TABLE_I_TOTAL.trials, "success": PAPER_TABLE_I_TOTAL.success},
        "table_one": _rows(table_one(recs)),
        "table_two": _rows(table_two(recs)),
        "failures": dict(failure_counts(recs)),
        "per_task": per_task,
        "meta": {k: str(v) for k, v in result.meta.items()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    keys = ("trials", "wall_s", "extrapolated_wall_s_for_23_trials", "meets_target", "table_one_successes")
    print(json.dumps({k: doc[k] for k in keys}))


if __name__ == "__main__":
    main()
