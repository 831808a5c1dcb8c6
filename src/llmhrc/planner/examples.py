"""Solved example commands and their nearest neighbours, for few-shot prompts and the baseline.

An example bank holds training commands (already grounded: labels, not "the mug") with
their skill calls. ``nearest`` ranks them by cosine similarity of sentence embeddings
(all-MiniLM-L6-v2, see ``embedding``) or, with no model at all, of character trigrams.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from llmhrc.core import Scene
from llmhrc.core.jsonsafe import read_jsonl
from llmhrc.core.paths import data_home
from llmhrc.skills.templates import SkillCall

Similarity = Literal["minilm", "trigram"]
SIMILARITIES: tuple[str, ...] = ("minilm", "trigram")
_CALL = re.compile(r"^(\w+)\((.*)\)$")


def parse_skill_call(text: str) -> SkillCall:
    """``"put(cup1, plate)"`` → ``SkillCall("put", ("cup1", "plate"))``."""
    m = _CALL.match(text.strip())
    if not m:
        raise ValueError(f"not a skill call: {text!r}")
    return SkillCall(m.group(1), tuple(a.strip() for a in m.group(2).split(",") if a.strip()))


def shipped_examples() -> Path:
    """The training split shipped with the package (commands and skill calls, no plans)."""
    from importlib import resources

    return Path(str(resources.files("llmhrc.planner") / "data" / "corpus_train.jsonl"))


def _trigrams(text: str) -> Counter[str]:
    t = f"  {text.lower()}  "
    return Counter(t[i : i + 3] for i in range(len(t) - 2))


@dataclass
class ExampleBank:
    """Training commands with their skill calls; ``nearest`` finds the most similar ones."""

    commands: list[str]
    skills: list[list[SkillCall]]
    learned: list[bool] | None = None  # the example planned with the paper's taught skills
    objects: list[list[str]] | None = None  # the labels of each example's scene, in its order
    similarity: Similarity = "minilm"
    goals: list[str] | None = None  # goal mode's answer of each example (its stages, or its refusal)
    _matrix: np.ndarray = field(init=False, repr=False)

    @staticmethod
    def from_file(path: str | Path, similarity: Similarity = "minilm") -> ExampleBank:
        """Read a corpus JSON-lines file (``llmhrc planner corpus`` writes them)."""
        cmds, skills, learned, objects, goals = read_examples(path)
        return ExampleBank(cmds, skills, learned, objects, similarity, goals)

    def __post_init__(self) -> None:
        if self.similarity not in SIMILARITIES:
            raise ValueError(f"similarity must be one of {', '.join(SIMILARITIES)}, not {self.similarity!r}")
        if self.similarity == "minilm":
            self._matrix = _cached_embeddings(self.commands)
            return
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

    def _query(self, command: str) -> np.ndarray:
        if self.similarity == "minilm":
            from llmhrc.planner.embedding import default_embedder

            return default_embedder().embed([command])[0]
        v = np.zeros(len(self._vocab), dtype=np.float32)
        for g, n in _trigrams(command).items():
            if g in self._vocab:
                v[self._vocab[g]] = n
        return v / max(float(np.linalg.norm(v)), 1e-9)

    def nearest(self, command: str, k: int = 1) -> list[int]:
        """Indices of the ``k`` training commands most like ``command``, best first."""
        sims = self._matrix @ self._query(command)
        return [int(i) for i in np.argsort(-sims, kind="stable")[:k]]

    def examples(self, command: str, k: int = 3, mode: str = "skills") -> list[tuple[str, str]]:
        """(command, answer) of the ``k`` nearest training commands, for few-shot prompts.

        The answer is in ``mode``'s format: skill calls, or their expansion into motion calls.
        """
        from llmhrc.planner.schema import plan_to_json
        from llmhrc.planner.skill_mode import skills_to_json
        from llmhrc.skills.paper import paper_skills
        from llmhrc.skills.templates import expand

        out = []
        ranked = self.nearest(command, len(self.commands))
        if mode == "goal":
            return [(self.commands[i], self.goals[i]) for i in ranked[:k]] if self.goals else []
        for i in [i for i in ranked if self.skills[i]][:k]:
            if mode == "skills":
                answer = skills_to_json(self.skills[i])
            else:
                taught = paper_skills() if self.learned and self.learned[i] else ()
                scene = Scene.of_labels(self.objects[i]) if self.objects else None
                answer = plan_to_json(expand(self.skills[i], taught, scene))
            out.append((self.commands[i], json.dumps(answer, separators=(",", ":"))))
        return out


def _cached_embeddings(commands: list[str]) -> np.ndarray:
    """MiniLM embeddings of ``commands``, computed once and kept under the data folder."""
    from llmhrc.planner.embedding import default_embedder

    key = hashlib.sha256("\n".join(commands).encode()).hexdigest()[:16]
    path = data_home() / "cache" / f"minilm-{key}.npy"
    if path.is_file():
        try:
            m = np.load(path)
            if m.shape[0] == len(commands):
                return m
        except (OSError, ValueError):
            pass  # a torn cache file: recompute it
    m = default_embedder().embed(commands)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, m)
    tmp.replace(path)
    return m


def read_examples(
    path: str | Path,
) -> tuple[list[str], list[list[SkillCall]], list[bool], list[list[str]], list[str]]:
    """Commands, skill calls, taught-skill flags, scene labels and goal-mode answers of a corpus file,
    or a ValueError. A refusal row has no skill calls."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no example file at {path}; make one with `llmhrc planner corpus`")
    cmds, skills, learned, objects, goals = [], [], [], [], []
    for n, d in read_jsonl(path, what="the example file"):
        try:
            if not isinstance(d["resolved"], str) or not isinstance(d["skills"], list):
                raise TypeError("'resolved' must be text and 'skills' a list")
            cmds.append(d["resolved"])
            skills.append([parse_skill_call(s) for s in d["skills"]])
            learned.append(bool(d.get("learned")))
            objects.append(row_objects(d))
            goals.append(goal_answer(d))
        except (ValueError, KeyError, TypeError, OverflowError) as e:
            raise ValueError(f"{path}:{n} is not a corpus example ({e}); regenerate it") from None
    return cmds, skills, learned, objects, goals


def row_objects(row: dict) -> list[str]:
    """A corpus row's scene labels (``objects``), or a ValueError saying the file predates them."""
    names = row.get("objects")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise ValueError("'objects' must list the scene's labels (files from before it: regenerate them)")
    return names


def goal_answer(row: dict) -> str:
    """Goal mode's answer for a corpus row: ``{"goal": stages}`` or ``{"refuse": kind, "about": …}``."""
    if row.get("refusal"):
        r = row["refusal"]
        return json.dumps({"refuse": str(r["kind"]), "about": str(r.get("about", ""))}, separators=(",", ":"))
    stages = row.get("stages") or [row.get("goal", [])]
    if not isinstance(stages, list):
        raise TypeError("'stages' must be a list of lists of facts")
    return json.dumps({"goal": stages}, separators=(",", ":"))


def retrieval_examples(
    path: str | Path | None = None,
    shots: int = 3,
    mode: str = "skills",
    similarity: Similarity = "minilm",
    lazy: bool = False,
) -> Callable[[str], list[tuple[str, str]]] | None:
    """``Planner.examples`` for retrieval-augmented few-shot: the ``shots`` nearest solved commands.

    ``path`` defaults to the training split shipped with the package; ``shots=0`` gives None (zero-shot).
    ``lazy``: read the file and embed it on the first command (a second look that is seldom needed).
    """
    if shots <= 0:
        if path is not None:
            read_examples(path)  # a broken file given on purpose is an error, even when zero-shot leaves it unused
        return None
    if lazy:  # the bank (its MiniLM embeddings: a minute the first time) only when first asked
        from functools import cache

        first = cache(lambda: ExampleBank.from_file(path or shipped_examples(), similarity))
        return lambda command: first().examples(command, shots, mode)
    bank = ExampleBank.from_file(path or shipped_examples(), similarity)
    return lambda command: bank.examples(command, shots, mode)
