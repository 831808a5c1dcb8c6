"""A command of several steps, cut into commands of one step each, where each can stand alone.

"first put bottle2 on the plate, after that stash the apple in the bowl, then give me bottle1" is
three requests in a row. A small model translates a one-step command far better than a long one (it
swaps objects between the steps of a long one), so the planner translates each step by itself and
joins the goals as stages, in order. A step that leans on another for its meaning ("… and put the
apple in there", "… then close the door", "… and cup1 too") cannot stand alone: such a command is
not cut, and is translated whole, as is every command of one step.
"""

from __future__ import annotations

import re

from llmhrc.core.catalog import APPLIANCES, NOUNS
from llmhrc.planner.confirm import ACTION_VERBS

MAX_CLAUSES = 4  # one per stage (understanding.MAX_STAGES)

# what says "and next": a sentence's end, "then", "after that", "afterwards"; or ", and" / "and"
# before a verb this robot knows ("… on the plate and stack the cups"; not "the cup and bottle1")
_VERBS = "|".join(sorted(ACTION_VERBS, key=len, reverse=True))
_SEQUENCE = re.compile(
    r"\s*(?:[.;!?]\s+(?:and\s+)?(?:then\s+|after that\s*,?\s*|afterwards\s*,?\s*)?"
    r"|,?\s+(?:and\s+)?then\s+|,?\s+(?:and\s+)?after that\s*,?\s+|,?\s+(?:and\s+)?afterwards\s*,?\s+"
    rf"|,?\s+and\s+(?=(?:{_VERBS})\b))",
    re.IGNORECASE,
)
_FIRST = re.compile(rf"\b(?:first|firstly)\s+(?=(?:{_VERBS})\b)", re.IGNORECASE)  # not "the first cup"
# words by which a step points at another step's thing instead of naming it
_ANAPHORA = frozenset(["it", "its", "there", "them", "they", "too", "also", "other", "same", "one", "ones"])
_APPLIANCE_WORDS = tuple(w for a in APPLIANCES for w in NOUNS.get(a, (a,)))
_TRAILING = frozenset(["in", "inside", "into", "out", "on", "onto", "back"])  # "put cup2 inside"


def split_clauses(command: str) -> list[str]:
    """The steps of ``command``, each a command of its own; ``[command]`` where it has one step or
    a step cannot stand alone."""
    parts = [p.strip(" ,") for p in _SEQUENCE.split(command.strip().rstrip(".!?")) if p and p.strip(" ,")]
    if len(parts) < 2 or len(parts) > MAX_CLAUSES:
        return [command]
    parts = [_FIRST.sub("", p, count=1).strip() if k == 0 else p for k, p in enumerate(parts)]
    if not all(_stands_alone(p) for p in parts):
        return [command]
    return parts


def _stands_alone(clause: str) -> bool:
    words = re.findall(r"[a-z']+", clause.lower())
    if not words or words[-1] in _TRAILING or _ANAPHORA.intersection(words):
        return False
    text = " ".join(words)
    # "the door" of which appliance: the other step says
    return not ("door" in words and not any(re.search(rf"\b{w}\b", text) for w in _APPLIANCE_WORDS))
