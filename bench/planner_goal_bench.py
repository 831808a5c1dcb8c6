"""Goal-mode planner benchmark: understood-goal accuracy, refusals, feasibility, latency, search time.

`python bench/planner_goal_bench.py [--lora FILE] [--threads 2] [--out bench/results/planner_goal.json]`

On the embedded model (the shipped adapter unless --lora) with the default planner:

* the corpus's held-out split (new families, 2–4-stage compositions, phrasings never trained on):
  goal accuracy (the understood goal's end state = the reference's), feasibility for the reference
  goal, executability, in-domain commands wrongly refused;
* the out-of-domain held-out set: refused or asked about, and any that yielded a plan;
* the shipped paper set: feasible zero-shot; the HRC commands say what must be taught, and are
  feasible with the paper's taught skills;
* planning latency (median, p90), and the search alone on every goal and on goals of up to 8 sub-tasks;
* the MiniLM similarity of each held-out command to its reference goal's sentence, which sets the
  confirmation threshold (``planner.confirm.SIMILARITY_MIN``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from llmhrc.core.goals import parse_stages
from llmhrc.evaluation.planning import evaluate_case, load_commands, summarise
from llmhrc.planner.backends import EmbeddedBackend, EmbeddedConfig
from llmhrc.planner.confirm import SIMILARITY_MIN, gist, similarity
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.search import search
from llmhrc.planner.understanding import Understood
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills.paper import paper_skills

DATA = Path(__file__).resolve().parents[1] / "src" / "llmhrc" / "planner" / "data"


def _p(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q * (len(xs) - 1)))] if xs else 0.0


def _search_times(cases, reps: int = 5) -> dict:
    """The search alone: every held-out goal, and long ones (clean the table + warm up: up to 8 sub-tasks)."""
    times, long_times, sizes = [], [], []
    for c in cases:
        if c.refuse or not c.goal:
            continue
        inst = instance(c.task, c.seed)
        stages = c.stages or (c.goal,)
        learned = paper_skills() if c.learned else ()
        for _ in range(reps):
            found = search(stages, inst.scene, learned=learned, open_doors=inst.open_doors, facts=c.start)
            times.append(found.seconds)
        sizes.append(len(found.plan.subtasks))
    for seed in range(20):
        inst = instance("clean_table", 1000 + seed)
        objs = sorted(o.name for o in inst.scene.objects if o.cls in ("cup", "bottle", "apple"))
        stage = [f"inside({o}, storage_box)" for o in objs if o != "apple"]
        stages = parse_stages([stage, ["door_open(microwave)"], ["powered(oven)"]] if "apple" not in objs else [stage])
        for _ in range(reps):
            found = search(stages, inst.scene, facts=())
            long_times.append(found.seconds)
        sizes.append(len(found.plan.subtasks))
    return {
        "n": len(times),
        "median_ms": round(1000 * statistics.median(times), 2),
        "p90_ms": round(1000 * _p(times, 0.9), 2),
        "long_goals_n": len(long_times),
        "long_goals_p90_ms": round(1000 * _p(long_times, 0.9), 2),
        "max_subtasks": max(sizes),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("bench/results/planner_goal.json"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--lora", default=None, help="a LoRA adapter GGUF (default: the shipped one)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N commands of each set")
    args = ap.parse_args()

    sets = {
        "heldout": load_commands(DATA / "corpus_heldout.jsonl"),
        "ood": load_commands(DATA / "ood_heldout.jsonl"),
        "paper": load_commands(DATA / "paper_commands.jsonl"),
    }
    if args.limit:
        sets = {k: v[: args.limit] for k, v in sets.items()}
    config = EmbeddedConfig(threads=args.threads, **({"lora": Path(args.lora)} if args.lora else {}))
    out: dict = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "threads": args.threads,
        "lora": args.lora or "shipped",
    }
    t0 = time.perf_counter()
    with EmbeddedBackend(config) as backend:
        planner = make_planner(backend)
        out["planner"] = {"mode": planner.mode, "confirm": planner.confirm}
        for name, cases in sets.items():
            results = [evaluate_case(planner, c) for c in cases]
            doc = summarise(results, commands=name)
            if name == "paper":
                hrc = [c for c in cases if c.task in ("open_oven", "open_cabinet", "roast_apple")]
                with_skills = [evaluate_case(planner, c) for c in hrc]
                doc["hrc_with_paper_skills"] = summarise(
                    [evaluate_case(make_planner(backend, list(paper_skills())), c) for c in hrc], commands="hrc"
                )
                doc["hrc_without_skills_say_what_to_teach"] = sum(
                    "teach" in r.reason for r in with_skills if not r.feasible
                ) / max(1, sum(not r.feasible for r in with_skills))
            out[name] = doc
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["search"] = _search_times(sets["heldout"])
    sims = [
        similarity(c.command, gist(Understood(c.stages or (c.goal,)), instance(c.task, c.seed).scene))
        for c in sets["heldout"]
        if not c.refuse and c.goal
    ]
    out["confirm_similarity"] = {
        "threshold": SIMILARITY_MIN,
        "heldout_min": round(min(sims), 3),
        "heldout_p02": round(_p(sims, 0.02), 3),
        "heldout_median": round(statistics.median(sims), 3),
        "heldout_below_threshold": sum(s < SIMILARITY_MIN for s in sims) / len(sims),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(_summary(out), indent=1))


def _summary(doc: dict) -> dict:
    """The figures without the per-command results."""
    if not isinstance(doc, dict):
        return doc
    return {k: _summary(v) for k, v in doc.items() if k != "results"}


if __name__ == "__main__":
    main()
