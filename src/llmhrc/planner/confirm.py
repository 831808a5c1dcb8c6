"""When unsure, ask: an understood goal that reads far from the command is put to the person first.

Signs that the translation is not what was meant, in the order they are checked: a clause opens
with a verb no skill of this robot does ("break the cup"); the command names a thing this kitchen
does not hold ("the dishwasher"); the goal is about nothing the command names (by label, class
noun or synonym; "everything" and "clean the table" name what stands on it); the goal names a
thing the command does not, or a place it neither names nor implies (``unsaid_objects``); it
leaves out a destination the command gives (``unheeded_places``); heat is asked for and nothing
switched on, or the reverse (``unasked_power``); or its sentence is far from the command's in the
MiniLM space. The threshold is measured on the corpus's held-out split (``bench/planner_goal_bench.py``):
below it lie ≤ 2% of the in-domain commands. No rule doubts a reference goal of the corpus
(``tests/test_corpus.py``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from functools import lru_cache

import numpy as np

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS, Kind, kind_of, kind_of_label
from llmhrc.core.goals import Predicate
from llmhrc.core.scene import class_of_label
from llmhrc.planner.ambiguity import Clarification
from llmhrc.planner.understanding import Understood
from llmhrc.skills.templates import clean_targets

SIMILARITY_MIN = 0.20  # cosine of command and goal sentence; see the module docstring
CONFIRM = "confirm"  # the Clarification's cls of a confirmation question
YES, NO = "yes", "no"
# a command that speaks of everything on the table names each thing on it ("clean the table"; not
# "put cup1 on the table")
WHOLE_TABLE = re.compile(r"\b(?:everything|all)\b|\b(?:clean|clear|tidy|empty)\b.*\btable\b")
DETERMINERS = ("the", "a", "an", "my", "your", "some", "this", "that", "these", "those")
# "after that give me cup2": a demonstrative after these words stands for a clause, not a noun's determiner
NOT_BEFORE_DEMONSTRATIVE = frozenset(["after", "before", "do", "like", "of", "with", "than"])
DEMONSTRATIVES = frozenset(["this", "that", "these", "those"])
# the actions this robot's templates and skills do, in the words people use for them; a clause that
# opens with another verb ("break the cup", "pour water into the bowl") asks for something else
ACTION_VERBS = frozenset(
    [
        "put",
        "place",
        "move",
        "set",
        "stack",
        "pile",
        "lay",
        "rest",
        "carry",
        "transfer",
        "shift",
        "insert",
        "load",
        "unload",
        "deliver",
        "drop",
        "store",
        "stash",
        "open",
        "close",
        "shut",
        "turn",
        "switch",
        "power",
        "start",
        "stop",
        "warm",
        "heat",
        "reheat",
        "microwave",
        "roast",
        "bake",
        "cook",
        "clean",
        "clear",
        "tidy",
        "pick",
        "grab",
        "lift",
        "hold",
        "take",
        "get",
        "hand",
        "give",
        "pass",
        "bring",
        "fetch",
        "remove",
        "pull",
        "push",
        "empty",
        "leave",
        "return",
        "keep",
        "make",
        "go",
        "stick",
        "lower",
        "grasp",
        "stand",
        "run",
        "swing",
    ]
)
# words a clause may open with that are no verb: it then names no action of its own
NOT_VERBS = frozenset(
    [
        "the",
        "a",
        "an",
        "it",
        "me",
        "my",
        "your",
        "this",
        "that",
        "these",
        "those",
        "i",
        "we",
        "you",
        "both",
        "all",
        "everything",
        "please",  # "I'd like the cup, please": a clause of politeness names no action
        "now",
        "for",
        "thanks",
    ]
)
CLAUSE_OPENERS = ("please ", "first ", "then ", "now ", "and ", "also ", "afterwards ", "next ", "finally ",
                  "after that", "can you ", "could you ", "would you ", "will you ", "i want you to ",
                  "i need you to ", "i'd like you to ", "i want ", "i need ", "i'd like ")  # fmt: skip
CLAUSES = re.compile(r"[,;.!?]| and then | then | and afterwards | after that ")
# words that ask for heat, by the appliance that gives it
HEATS: dict[str, tuple[str, ...]] = {
    "microwave": ("warm", "heat", "reheat", "hot"),
    "oven": ("roast", "bake", "cook", "toast"),
}
# a destination a command may leave unsaid, and the words that imply it ("warm up the apple": the microwave)
IMPLIED_PLACES: dict[str, tuple[str, ...]] = {
    "microwave": (*HEATS["microwave"], "microwave"),
    "oven": HEATS["oven"],
    "storage_box": ("clean", "clear", "tidy"),
}
# a command asking for heat, and so for an appliance switched on ("microwave" only as a verb)
HEAT_WORDS = re.compile(
    r"\b(?:" + "|".join(w for words in HEATS.values() for w in words) + r")|\bmicrowave\s+(?:the|it|this|that|my)\b"
)
POWER_WORDS = re.compile(r"\b(?:turn|switch|power|start|run)")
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
        "two",
        "three",
        "stack",
    ]
)


def _words_for(label: str) -> list[str]:
    """What a command may call object ``label``: the label, spaced ("storage box"), its class's nouns."""
    return [label, label.replace("_", " "), *NOUNS.get(class_of_label(label), ())]


def named(command: str, understood: Understood) -> set[str]:
    """The goal's objects the command names."""
    text = command.lower()
    table = WHOLE_TABLE.search(text) is not None
    out: set[str] = set()
    for name in {a for st in understood.stages for p in st for a in p.args}:
        said = any(re.search(rf"\b{re.escape(w)}(?:e?s)?\b", text) for w in _words_for(name))
        if said or (table and kind_of_label(name) == Kind.GRASPABLE):
            out.add(name)
    return out


def unsaid_objects(command: str, understood: Understood) -> list[str]:
    """The goal's objects the command does not name: a thing it does not name (unless it speaks of
    the whole table), or a container or appliance it neither names nor implies (``IMPLIED_PLACES``):
    "place the apple on the table" understood as the apple on the plate, "set down cup3" as cup3
    beside cup1."""
    text = command.lower()
    said = named(command, understood)
    out = []
    for name in dict.fromkeys(a for st in understood.stages for p in st for a in p.args):
        kind = kind_of_label(name)
        if kind is Kind.GRASPABLE and name not in said:
            out.append(name)
        elif kind in (Kind.CONTAINER, Kind.APPLIANCE):
            words = [*_words_for(name), *IMPLIED_PLACES.get(class_of_label(name), ())]
            if not any(re.search(rf"\b{re.escape(w)}", text) for w in words):
                out.append(name)
    return out


def _place_words() -> dict[str, str]:
    """Each word (and label) of a container or appliance → its class."""
    out = {c: c for c in NOUNS if kind_of(c) in (Kind.CONTAINER, Kind.APPLIANCE)}
    out |= {w: c for c in list(out) for w in NOUNS[c]}
    return out


PLACE_WORDS = _place_words()
# a destination the command gives: "into the bowl", "on the plate", "in the microwave" (not "from inside the box")
DESTINATION = re.compile(
    r"\b(?<!from )(?:into|in|onto|on|inside)\s+(?:the\s+|a\s+)?("
    + "|".join(re.escape(w) for w in sorted(PLACE_WORDS, key=len, reverse=True))
    + r")\b"
)


def unheeded_places(command: str, understood: Understood) -> list[str]:
    """The containers and appliances the command puts things into or onto that the goal leaves
    out ("drop cup2 into the bowl" understood as cup2 on the table)."""
    in_goal = {class_of_label(a) for st in understood.stages for p in st for a in p.args}
    out = [PLACE_WORDS[m.group(1)] for m in DESTINATION.finditer(command.lower())]
    return list(dict.fromkeys(c for c in out if c not in in_goal))


def unasked_power(command: str, understood: Understood) -> str | None:
    """Why the goal's appliances being on or not is not what the command asks: it asks for heat
    and nothing is switched on, or something is switched on that it does not ask for."""
    text = command.lower()
    on = [p.args[0] for st in understood.stages for p in st if p.name == "powered"]
    heat = HEAT_WORDS.search(text)
    if heat and not on:
        return f"the command asks to {heat.group(0).split()[0]}, but the goal switches nothing on"
    if on and not heat and not POWER_WORDS.search(text):
        return f"the goal switches the {on[0]} on, which the command does not ask for"
    return None


@lru_cache(maxsize=256)
def similarity(command: str, sentence: str) -> float:
    """Cosine of the two sentences' MiniLM embeddings (remembered: a task's trials share their command)."""
    from llmhrc.planner.embedding import default_embedder

    e = default_embedder().embed([command, sentence])
    return float(np.dot(e[0], e[1]))


def unknown_nouns(command: str, scene: Scene) -> list[str]:
    """Words after a determiner ("the dishwasher") that name nothing this robot knows of."""
    known = set(KNOWN_WORDS) | {w for words in NOUNS.values() for phrase in words for w in phrase.split()}
    known |= {n.lower() for n in scene.names()} | {w for n in scene.names() for w in n.split("_")}
    tokens = re.findall(r"[a-z0-9_]+", command.lower().replace("'s", ""))
    out = []
    for prev, a, b in zip(["", *tokens], tokens, tokens[1:], strict=False):
        word = next((b[: -len(e)] for e in ("es", "s") if b.endswith(e) and b[: -len(e)] in known), b)
        if a in DEMONSTRATIVES and prev in NOT_BEFORE_DEMONSTRATIVE:
            continue
        if a in DETERMINERS and word not in known and not word.isdigit():
            out.append(b)
    return out


def unknown_actions(command: str, scene: Scene, taught: Iterable[str] = ()) -> list[str]:
    """The verbs that open a clause of ``command`` and name no action of this robot ("break the cup").

    ``taught``: the actions of its taught skills (``wipe`` of ``wipe_plate``), which it does too.
    """
    known = ACTION_VERBS | NOT_VERBS | {t.lower() for t in taught} | {n.lower() for n in scene.names()}
    out = []
    for clause in CLAUSES.split(command.lower()):
        c = clause.strip()
        while opener := next((o for o in CLAUSE_OPENERS if c.startswith(o)), None):
            c = c[len(opener) :].strip()
        words = re.findall(r"[a-z0-9_']+", c)
        if words and words[0] not in known and not words[0].isdigit():
            out.append(words[0])
    return out


def gist(understood: Understood, scene: Scene) -> str:
    """The goal's sentence, opened by "the table cleared" when it puts everything "clean the table" takes
    into one container (its sentence lists objects only, far from the command in the MiniLM space)."""
    words = understood.words()
    final = set(understood.goal)
    targets = clean_targets(scene)
    into = {p.args[1] for p in final if p.name == "inside" and p.args[0] in targets}
    if len(targets) > 1 and len(into) == 1 and all(Predicate("inside", (t, *into)) in final for t in targets):
        return f"the table cleared: {words}"
    return words


def doubt(
    command: str, understood: Understood, scene: Scene, threshold: float = SIMILARITY_MIN, taught: Iterable[str] = ()
) -> str | None:
    """Why ``understood`` may not be what ``command`` means, or None when it reads as meant."""
    actions = unknown_actions(command, scene, taught)
    if actions:
        return f"the command asks to {', '.join(actions)}, which none of my skills does"
    strange = unknown_nouns(command, scene)
    if strange:
        return f"the command names {', '.join(strange)}, which I do not see here"
    if not named(command, understood):
        return "the command names none of the objects of this goal"
    unsaid = unsaid_objects(command, understood)
    if unsaid:
        return f"the command does not name the {', '.join(n.replace('_', ' ') for n in unsaid)}"
    left_out = unheeded_places(command, understood)
    if left_out:
        where = ", ".join(c.replace("_", " ") for c in left_out)
        return f"the command puts something in or on the {where}, which the goal leaves out"
    power = unasked_power(command, understood)
    if power is not None:
        return power
    sim = similarity(command, gist(understood, scene))
    if sim < threshold:
        return f"the goal reads far from the command (similarity {sim:.2f} < {threshold:.2f})"
    return None


def confirmation(understood: Understood, why: str) -> Clarification:
    """The question "Did you mean: …?" with yes / no."""
    return Clarification(f"Did you mean: {understood.words()}? ({why})", (YES, NO), CONFIRM, understood)
