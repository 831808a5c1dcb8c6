"""The no-LLM baseline, the bar any on-board model must clear: retrieval + string rules.

Take the skill calls of the most similar training command (character-trigram or MiniLM cosine),
keep their shape (which templates, in which order) and fill their arguments with the
objects the new command names, in the order it names them (labels first, then class
nouns and synonyms; a destination keeps the neighbour's when the command names none).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from llmhrc.core import Scene
from llmhrc.core.jsonsafe import read_jsonl
from llmhrc.planner.ambiguity import mentioned
from llmhrc.planner.examples import ExampleBank, Similarity
from llmhrc.skills.templates import TEMPLATES, SkillCall


@dataclass
class RetrievalBaseline:
    """Nearest training example's skills, refilled with the new command's objects."""

    bank: ExampleBank

    @staticmethod
    def from_file(path: str | Path, similarity: Similarity = "trigram") -> RetrievalBaseline:
        return RetrievalBaseline(ExampleBank.from_file(path, similarity))

    def plan(self, command: str, scene: Scene) -> list[SkillCall]:
        """Skill calls for a resolved ``command`` in ``scene``."""
        shape = self.bank.skills[self.bank.nearest(command)[0]]
        named = mentioned(command, scene)
        out: list[SkillCall] = []
        k = 0
        for c in shape:
            t = TEMPLATES[c.name]
            args = list(c.args)
            for i in range(len(t.params)):
                if k < len(named):
                    args[i] = named[k]
                    k += 1
            out.append(SkillCall(c.name, tuple(args)))
        return out


def score_baseline(baseline: RetrievalBaseline, heldout: str | Path) -> dict:
    """Exact skill-call match and feasibility of the baseline on each held-out example."""
    import time

    from llmhrc.core.goals import parse_goal
    from llmhrc.planner.feasibility import check
    from llmhrc.robot.sim.tasks import TASKS, instance
    from llmhrc.skills.paper import paper_skills
    from llmhrc.skills.templates import expand

    learned = paper_skills()
    rows = []
    for n, d in read_jsonl(heldout, what="the held-out split"):
        missing = [k for k in ("task", "seed", "resolved", "command", "family", "skills", "goal") if k not in d]
        if missing or d.get("task") not in TASKS:
            why = f"lacks {', '.join(missing)}" if missing else f"names no known task ({str(d.get('task'))[:40]})"
            raise ValueError(f"{heldout} line {n} is not a corpus example: it {why}; regenerate it")
        inst = instance(d["task"], d["seed"])
        t0 = time.perf_counter()
        calls = baseline.plan(d["resolved"], inst.scene)
        latency = time.perf_counter() - t0
        try:
            plan = expand(calls, learned if d.get("learned") else (), inst.scene)
            start = parse_goal(d.get("start") or [])
            goal = parse_goal(d["goal"])
            ok = check(plan, inst.scene, goal, open_doors=inst.open_doors, learned=learned, facts=start).feasible
        except (KeyError, ValueError):
            ok = False
        exact = [str(c) for c in calls] == d["skills"]
        rows.append({"command": d["command"], "family": d["family"], "exact": exact, "feasible": ok,
                     "latency_s": latency, "skills": [str(c) for c in calls], "want": d["skills"]})  # fmt: skip
    per: dict[str, dict] = {}
    for fam in sorted({r["family"] for r in rows}):
        rs = [r for r in rows if r["family"] == fam]
        per[fam] = {"n": len(rs), "exact": sum(r["exact"] for r in rs) / len(rs),
                    "feasibility": sum(r["feasible"] for r in rs) / len(rs)}  # fmt: skip
    n = max(len(rows), 1)
    return {
        "method": f"retrieval ({baseline.bank.similarity} cosine) + string rules, no language model",
        "n": len(rows),
        "exact": sum(r["exact"] for r in rows) / n,
        "feasibility": sum(r["feasible"] for r in rows) / n,
        "latency_median_s": float(np.median([r["latency_s"] for r in rows])) if rows else 0.0,
        "per_family": per,
        "results": rows,
    }
