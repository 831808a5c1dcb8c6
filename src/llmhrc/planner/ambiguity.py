"""Ambiguity is detected, not left to the model: "the cup" among three cups is a question.

Position and ordinal words resolve through Algorithm 1's labels (``cup1`` is the
leftmost as the robot sees it): "the left cup" → ``cup1``, "the middle cup" → ``cup2``
of three, "the second cup" → ``cup2``, "the right cup" → the last.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS
from llmhrc.planner.prompt import AMBIGUITY_QUESTION

# one-word names of a class ("mug" → cup); phrases like "storage bin" are matched whole by ground_nouns
SYNONYMS = {w: cls for cls, words in NOUNS.items() for w in words if " " not in w and w != cls}
ORDINALS = {"first": 1, "second": 2, "third": 3, "fourth": 4, "1st": 1, "2nd": 2, "3rd": 3}
LEFT = {"left", "leftmost"}
RIGHT = {"right", "rightmost", "last"}
MIDDLE = {"middle", "center", "centre"}


@dataclass(frozen=True)
class Clarification:
    """The question to put to the user, with the labels they may choose from.

    ``cls`` is the ambiguous class, or ``confirm`` for "Did you mean: …?" about ``understood``
    (the goal the command was understood as; yes / no).
    """

    question: str
    choices: tuple[str, ...]
    cls: str
    understood: Any = None


def _index(word: str, n: int) -> int | None:
    if word in LEFT:
        return 1
    if word in RIGHT:
        return n
    if word in MIDDLE:
        return (n + 1) // 2 if n % 2 else None
    k = ORDINALS.get(word)
    return k if k is not None and k <= n else None


def resolve_references(command: str, scene: Scene) -> tuple[str, Clarification | None]:
    """Rewrite resolvable references to labels; or return the question for an ambiguous one.

    Returns (command with "the middle cup" → "cup2" etc., None) or (command, Clarification).
    Plurals ("the cups") and explicit labels ("cup2") are not ambiguous.
    """
    counts = scene.counts()
    tokens = [(m.group(0).lower(), m.start(), m.end()) for m in re.finditer(r"\w+", command)]
    edits: list[tuple[int, int, str]] = []
    for i, (word, _start, end) in enumerate(tokens):
        cls = SYNONYMS.get(word, word)
        n = counts.get(cls, 0)
        if n < 2:
            continue  # unique, absent, a plural ("cups") or a label ("cup2")
        before = tokens[max(0, i - 2) : i]
        hits = [(j, k) for j, (w, _, _) in enumerate(before) if (k := _index(w, n)) is not None]
        if not hits:
            return command, Clarification(AMBIGUITY_QUESTION, tuple(f"{cls}{k}" for k in range(1, n + 1)), cls)
        j, k = hits[-1]
        first = i - len(before) + j
        if first > 0 and tokens[first - 1][0] == "the":
            first -= 1
        edits.append((tokens[first][1], end, f"{cls}{k}"))
    out = command
    for start, end, label in sorted(edits, reverse=True):
        out = out[:start] + label + out[end:]
    return ground_nouns(out, scene), None


def ground_nouns(command: str, scene: Scene) -> str:
    """Name each object the scene holds once by its label: "the mug" → "the cup", "storage bin" → "storage_box".

    Plurals ("the cups") and classes with several instances are left alone (a label or
    the ambiguity question decides those); the longest phrase wins ("microwave oven").
    """
    phrases = sorted(
        ((w, o.name) for o in scene.objects if len(scene.of_class(o.cls)) == 1 for w in NOUNS.get(o.cls, ())),
        key=lambda p: len(p[0]),
        reverse=True,
    )
    taken: list[tuple[int, int, str]] = []
    for phrase, name in phrases:
        for m in re.finditer(rf"\b{re.escape(phrase)}\b(?![\w-])", command, flags=re.IGNORECASE):
            if not any(a < m.end() and m.start() < b for a, b, _ in taken):
                taken.append((m.start(), m.end(), name))
    out = command
    for start, end, name in sorted(taken, reverse=True):
        out = out[:start] + name + out[end:]
    return out


def with_choice(command: str, clarification: Clarification, choice: str) -> str:
    """The command with the ambiguous noun replaced by the label the user chose ("the cup" → "cup2")."""
    if choice not in clarification.choices:
        raise ValueError(f"{choice!r} is not one of {', '.join(clarification.choices)}")
    words = [clarification.cls, *(w for w, c in SYNONYMS.items() if c == clarification.cls)]
    pattern = r"\b(?:the\s+)?(?:" + "|".join(map(re.escape, words)) + r")\b"
    out, n = re.subn(pattern, choice, command, count=1, flags=re.IGNORECASE)
    return out if n else f"{command} ({choice})"


def missing_objects(command: str, scene: Scene, known_classes: list[str]) -> list[str]:
    """Object classes (or their synonyms) the command names that the scene does not hold."""
    counts = scene.counts()
    words = re.findall(r"[a-z_]+", command.lower())
    text = " ".join(words)
    out = []
    for cls in known_classes:
        names = [cls.replace("_", " "), *(w for w, c in SYNONYMS.items() if c == cls)]
        said = any(re.search(rf"\b{re.escape(n)}s?\b", text) for n in names)
        if said and counts.get(cls, 0) == 0 and cls not in out:
            out.append(cls)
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
