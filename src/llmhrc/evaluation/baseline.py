"""The no-LLM baseline, the bar any on-board model must clear: retrieval + string rules.

Take the skill calls of the most similar training command (character-trigram cosine),
keep their shape (which templates, in which order) and fill their arguments with the
objects the new command names, in the order it names them (labels first, then class
nouns and synonyms; a destination keeps the neighbour's when the command names none).
"""

from __future__ import annotations

import json
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from llmhrc.core import Scene
from llmhrc.evaluation.corpus import NOUNS
from llmhrc.skills.templates import TEMPLATES, SkillCall

_CALL = re.compile(r"^(\w+)\((.*)\)$")


def parse_skill_call(text: str) -> SkillCall:
    m = _CALL.match(text.strip())
    if not m:
        raise ValueError(f"not a skill call: {text!r}")
    return SkillCall(m.group(1), tuple(a.strip() for a in m.group(2).split(",") if a.strip()))


def _trigrams(text: str) -> Counter[str]:
    t = f"  {text.lower()}  "
    return Counter(t[i : i + 3] for i in range(len(t) - 2))


@dataclass
class RetrievalBaseline:
    """Nearest training example's skills, refilled with the new command's objects."""

    commands: list[str]
    skills: list[list[SkillCall]]
    learned: list[bool] | None = None  # the example planned with the paper's taught skills
    origins: list[tuple[str, int]] | None = None  # (task, seed) of each example's scene

    @staticmethod
    def from_file(path: str | Path) -> RetrievalBaseline:
        cmds, skills, learned, origins = [], [], [], []
        for line in Path(path).read_text().splitlines():
            if line.strip():
                d = json.loads(line)
                cmds.append(d["resolved"])
                skills.append([parse_skill_call(s) for s in d["skills"]])
                learned.append(bool(d.get("learned")))
                origins.append((d["task"], int(d["seed"])))
        return RetrievalBaseline(cmds, skills, learned, origins)

    def __post_init__(self) -> None:
        vocab: dict[str, int] = {}
        grams = [_trigrams(c) for c in self.commands]
        for g in grams:
            for k in g:
                vocab.setdefault(k, len(vocab))
        self._vocab = vocab
        m = np.zeros((len(grams), len(vocab)), dtype=np.float32)
        for i, g in enumerate(grams):
            for k, v in g.items():
                m[i, vocab[k]] = v
        self._matrix = m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-9)

    def nearest(self, command: str, k: int = 1) -> list[int]:
        """Indices of the ``k`` training commands most like ``command``, best first."""
        v = np.zeros(len(self._vocab), dtype=np.float32)
        for g, n in _trigrams(command).items():
            if g in self._vocab:
                v[self._vocab[g]] = n
        sims = self._matrix @ (v / max(float(np.linalg.norm(v)), 1e-9))
        return [int(i) for i in np.argsort(-sims, kind="stable")[:k]]

    def examples(self, command: str, k: int = 3, mode: str = "skills") -> list[tuple[str, str]]:
        """(command, answer) of the ``k`` nearest training commands, for few-shot prompts.

        The answer is in ``mode``'s format: skill calls, or their expansion into motion calls.
        """
        from llmhrc.evaluation.planning import paper_skills
        from llmhrc.planner.schema import plan_to_json
        from llmhrc.planner.skill_mode import skills_to_json
        from llmhrc.robot.sim.tasks import instance
        from llmhrc.skills.templates import expand

        out = []
        for i in self.nearest(command, k):
            if mode == "skills":
                answer = skills_to_json(self.skills[i])
            else:
                taught = paper_skills() if self.learned and self.learned[i] else ()
                scene = instance(*self.origins[i]).scene if self.origins else None
                answer = plan_to_json(expand(self.skills[i], taught, scene))
            out.append((self.commands[i], json.dumps(answer, separators=(",", ":"))))
        return out

    def plan(self, command: str, scene: Scene) -> list[SkillCall]:
        """Skill calls for a resolved ``command`` in ``scene``."""
        shape = self.skills[self.nearest(command)[0]]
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


def mentioned(command: str, scene: Scene) -> list[str]:
    """Scene names the command refers to, in the order it says them (longest phrase wins an overlap)."""
    text = command.lower()
    phrases = [(n, n) for n in scene.names()]
    phrases += [(w, o.name) for o in scene.objects if len(scene.of_class(o.cls)) == 1 for w in NOUNS.get(o.cls, ())]
    hits: list[tuple[int, str]] = []
    taken: list[tuple[int, int]] = []
    for phrase, name in sorted(phrases, key=lambda p: len(p[0]), reverse=True):
        for m in re.finditer(rf"\b{re.escape(phrase)}\b", text):
            if not any(a < m.end() and m.start() < b for a, b in taken):
                hits.append((m.start(), name))
                taken.append((m.start(), m.end()))
    return [n for _, n in sorted(hits)]


def score_baseline(baseline: RetrievalBaseline, heldout: str | Path) -> dict:
    """Exact skill-call match and feasibility of the baseline on each held-out example."""
    import time

    from llmhrc.core.goals import parse_goal
    from llmhrc.evaluation.planning import paper_skills
    from llmhrc.planner.feasibility import check
    from llmhrc.robot.sim.tasks import instance
    from llmhrc.skills.templates import expand

    learned = paper_skills()
    rows = []
    for line in Path(heldout).read_text().splitlines():
        if not line.strip():
            continue
        d = json.loads(line)
        inst = instance(d["task"], d["seed"])
        t0 = time.perf_counter()
        calls = baseline.plan(d["resolved"], inst.scene)
        latency = time.perf_counter() - t0
        try:
            plan = expand(calls, learned if d.get("learned") else (), inst.scene)
            ok = check(plan, inst.scene, parse_goal(d["goal"]), open_doors=inst.open_doors, learned=learned).feasible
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
        "method": "retrieval (char-trigram cosine) + string rules, no language model",
        "n": len(rows),
        "exact": sum(r["exact"] for r in rows) / n,
        "feasibility": sum(r["feasible"] for r in rows) / n,
        "latency_median_s": float(np.median([r["latency_s"] for r in rows])) if rows else 0.0,
        "per_family": per,
        "results": rows,
    }
