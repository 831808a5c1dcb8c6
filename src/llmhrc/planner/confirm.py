"""When unsure, ask: an understood goal that reads far from the command is put to the person first.

Three signs that the translation is not what was meant: the command names a thing this kitchen
does not hold ("the dishwasher"), the goal is about nothing the command names (by label, class
noun or synonym; "the table" and "everything" name what stands on it), or its sentence is far
from the command's in the MiniLM space. The threshold is
measured on the corpus's held-out split (``bench/planner_goal_bench.py``): below it lie
≤ 2% of the in-domain commands.
"""

from __future__ import annotations

import itertools
import re

import numpy as np

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS, Kind, kind_of_label
from llmhrc.core.scene import class_of_label
from llmhrc.planner.ambiguity import Clarification
from llmhrc.planner.understanding import Understood

SIMILARITY_MIN = 0.20  # cosine of command and goal sentence; see the module docstring
CONFIRM = "confirm"  # the Clarification's cls of a confirmation question
YES, NO = "yes", "no"
TABLE_WORDS = ("table", "everything", "all")
DETERMINERS = ("the", "a", "an", "my", "your", "some", "this", "that", "these", "those")
# words that may follow a determiner in a command this kitchen can take: parts, places, adjectives
KNOWN_WORDS = frozenset(
    [
        "table",
        "door",
        "doors",
        "knob",
        "handle",
        "top",
        "side",
        "inside",
        "middle",
        "left",
        "right",
        "leftmost",
        "rightmost",
        "first",
        "second",
        "third",
        "last",
        "other",
        "same",
        "red",
        "green",
        "blue",
        "small",
        "big",
        "empty",
        "person",
        "robot",
        "hand",
        "front",
        "back",
        "way",
        "one",
        "ones",
    ]
)


def named(command: str, understood: Understood, scene: Scene) -> set[str]:
    """The goal's objects the command names."""
    text = command.lower()
    table = any(re.search(rf"\b{w}\b", text) for w in TABLE_WORDS)
    out: set[str] = set()
    for name in {a for st in understood.stages for p in st for a in p.args}:
        words = [name, name.replace("_", " "), *NOUNS.get(class_of_label(name), ())]
        said = any(re.search(rf"\b{re.escape(w)}(?:e?s)?\b", text) for w in words)
        if said or (table and kind_of_label(name) == Kind.GRASPABLE):
            out.add(name)
    return out


def similarity(command: str, sentence: str) -> float:
    """Cosine of the two sentences' MiniLM embeddings."""
    from llmhrc.planner.embedding import default_embedder

    e = default_embedder().embed([command, sentence])
    return float(np.dot(e[0], e[1]))


def unknown_nouns(command: str, scene: Scene) -> list[str]:
    """Words after a determiner ("the dishwasher") that name nothing this robot knows of."""
    known = set(KNOWN_WORDS) | {w for words in NOUNS.values() for phrase in words for w in phrase.split()}
    known |= {n.lower() for n in scene.names()} | {w for n in scene.names() for w in n.split("_")}
    tokens = re.findall(r"[a-z0-9_]+", command.lower().replace("'s", ""))
    out = []
    for a, b in itertools.pairwise(tokens):
        word = b[:-1] if b.endswith("s") and b[:-1] in known else b
        if a in DETERMINERS and word not in known and not word.isdigit():
            out.append(b)
    return out


def doubt(command: str, understood: Understood, scene: Scene, threshold: float = SIMILARITY_MIN) -> str | None:
    """Why ``understood`` may not be what ``command`` means, or None when it reads as meant."""
    strange = unknown_nouns(command, scene)
    if strange:
        return f"the command names {', '.join(strange)}, which I do not see here"
    if not named(command, understood, scene):
        return "the command names none of the objects of this goal"
    sim = similarity(command, understood.words())
    if sim < threshold:
        return f"the goal reads far from the command (similarity {sim:.2f} < {threshold:.2f})"
    return None


def confirmation(understood: Understood, why: str) -> Clarification:
    """The question "Did you mean: …?" with yes / no."""
    return Clarification(f"Did you mean: {understood.words()}? ({why})", (YES, NO), CONFIRM, understood)
