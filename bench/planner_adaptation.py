"""Adapting the on-board planner, measured on the shipped held-out split: (a)–(d) of issue 5.

(a) retrieval-augmented few-shot (3 nearest training commands by MiniLM) — no adapter;
(b) the LoRA adapter, zero-shot prompts; (c) the adapter with retrieval; (d) the no-LLM
baseline. Each LLM variant in skill mode (templates) and, where an adapter for it exists,
motion mode. Runs ``llmhrc plan-eval`` / ``llmhrc planner baseline`` and collects their
JSON into one file.

    python bench/planner_adaptation.py --out bench/results/planner_adaptation.json \
        [--adapter-c A.gguf] [--adapter-b B.gguf] [--motions-limit 40] [--only a-skills,d-trigram]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

LLMHRC = [sys.executable, "-m", "llmhrc.cli"]
HELDOUT = str(Path(__file__).resolve().parents[1] / "src/llmhrc/planner/data/corpus_heldout.jsonl")


def variants(args: argparse.Namespace) -> dict[str, list[str]]:
    v = {
        "d-trigram": ["planner", "baseline", "--similarity", "trigram"],
        "d-minilm": ["planner", "baseline", "--similarity", "minilm"],
        "a-skills": ["plan-eval", "--mode", "skills", "--shots", "3", "--lora", "none"],
        "a-motions": ["plan-eval", "--mode", "motions", "--shots", "3", "--lora", "none",
                      "--limit", str(args.motions_limit)],
        "zero-shot-skills": ["plan-eval", "--mode", "skills", "--shots", "0", "--lora", "none"],
    }  # fmt: skip
    if args.adapter_b:
        v["b-skills"] = ["plan-eval", "--mode", "skills", "--shots", "0", "--lora", str(args.adapter_b)]
    if args.adapter_c:
        v["c-skills"] = ["plan-eval", "--mode", "skills", "--shots", "3", "--lora", str(args.adapter_c)]
    if args.adapter_c_motions:
        v["c-motions"] = ["plan-eval", "--mode", "motions", "--shots", "3", "--lora", str(args.adapter_c_motions),
                          "--limit", str(args.motions_limit)]  # fmt: skip
    for cmd in v.values():
        if cmd[0] == "plan-eval":
            cmd += ["--commands", HELDOUT]
    v["default-paper-commands"] = ["plan-eval"]  # the shipped 33: the paper's tasks, ambiguity, positions
    return v


def summary(doc: dict) -> dict:
    if "exact" in doc:  # the baseline
        return {"n": doc["n"], "feasibility": doc["feasibility"], "exact": doc["exact"],
                "latency_median_s": doc["latency_median_s"], "method": doc["method"]}  # fmt: skip
    return {k: doc[k] for k in ("n", "executability", "feasibility", "latency_median_s", "latency_p90_s", "provider")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("bench/results/planner_adaptation.json"))
    ap.add_argument("--adapter-b", type=Path, help="LoRA trained on zero-shot prompts")
    ap.add_argument("--adapter-c", type=Path, help="LoRA trained on retrieval prompts (skill mode)")
    ap.add_argument("--adapter-c-motions", type=Path, help="LoRA trained on retrieval prompts (motion mode)")
    ap.add_argument("--motions-limit", type=int, default=40, help="held-out commands for the slow motion mode")
    ap.add_argument("--only", help="comma-separated variant names")
    args = ap.parse_args()
    todo = variants(args)
    if args.only:
        todo = {k: v for k, v in todo.items() if k in args.only.split(",")}
    results = json.loads(args.out.read_text()) if args.out.is_file() else {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, cmd in todo.items():
            out = Path(tmp) / f"{name}.json"
            subprocess.run([*LLMHRC, *cmd, "--out", str(out)], check=True, stdout=subprocess.DEVNULL)
            doc = json.loads(out.read_text())
            results[name] = summary(doc)
            print(name, json.dumps(results[name]), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
