"""How many objects of each class a command needs, and where the scene falls short of it.

"stack the cups" needs two cups, "put the two bottles in the box" two bottles, "put cup2 on the
plate" two cups (Algorithm 1's second from the left). A scene with fewer is *short*: the robot
looks again (``runtime.look_again``), and if it still sees fewer the planner says so ("I see one
cup; the command needs two") instead of planning with what it has.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS
from llmhrc.planner.plurals import said_in_plural

COUNT_WORDS = {"two": 2, "both": 2, "pair": 2, "three": 3, "four": 4, "five": 5, "2": 2, "3": 3, "4": 4, "5": 5}
COUNTS = "|".join(COUNT_WORDS)
NUMBER_NAMES = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine")


def _number(n: int) -> str:
    return NUMBER_NAMES[n] if 0 <= n < len(NUMBER_NAMES) else str(n)


@dataclass(frozen=True)
class Shortfall:
    """The command needs ``needed`` objects of ``cls`` and the scene holds ``seen``; ``why`` says what
    in the command needs them ("says cups", "names cup2", "says two cups")."""

    cls: str
    needed: int
    seen: int
    why: str

    def message(self) -> str:
        """ "I see one cup; the command needs two" (the class as the catalogue words it)."""
        noun = NOUNS.get(self.cls, (self.cls.replace("_", " "),))[0]
        seen = f"I see {_number(self.seen)} {noun if self.seen == 1 else _plural(noun)}"
        return f"{seen}; the command needs {_number(self.needed)} ({self.why})"


def _plural(noun: str) -> str:
    return noun + ("es" if noun.endswith(("s", "sh", "ch", "x")) else "s")


def needed_counts(command: str) -> dict[str, tuple[int, str]]:
    """Class → (how many of it the command needs at least, why), for each class it names."""
    text = command.lower()
    out: dict[str, tuple[int, str]] = {}

    def need(cls: str, n: int, why: str) -> None:
        if n > out.get(cls, (0, ""))[0]:
            out[cls] = (n, why)

    # a mention needs one; the longest phrase wins an overlap ("microwave oven" is no oven)
    phrases = sorted(((w, c) for c, words in NOUNS.items() for w in words), key=lambda p: -len(p[0]))
    taken: list[tuple[int, int]] = []
    for w, cls in phrases:
        for m in re.finditer(rf"\b{re.escape(w)}(?:s|es)?\b", text):
            if not any(a < m.end() and m.start() < b for a, b in taken):
                taken.append(m.span())
                need(cls, 1, f"it says {m.group(0)}")
    for cls, words in NOUNS.items():
        for m in re.finditer(rf"\b{re.escape(cls)}(\d+)\b", text):
            need(cls, int(m.group(1)), f"it names {m.group(0)}")
        singles = [w for w in words if " " not in w]
        for w in singles:
            pattern = rf"\b(?:a\s+)?({COUNTS})\s+(?:of\s+)?(?:the\s+)?(?:[a-z]+\s+)?{re.escape(w)}(?:s|es)?\b"
            for m in re.finditer(pattern, text):
                need(cls, COUNT_WORDS[m.group(1)], f"it says {m.group(0).strip()}")
        if said_in_plural(command, cls):
            plural = next(
                m.group(0) for w in singles if (m := re.search(rf"\b{re.escape(w)}(?:s|es)\b", text)) is not None
            )
            need(cls, 2, f"it says {plural}")
    return out


def shortfalls(command: str, scene: Scene) -> list[Shortfall]:
    """Each class the command needs more of than ``scene`` holds, one it names but the scene lacks
    altogether included (``seen`` 0)."""
    counts = scene.counts()
    return [
        Shortfall(cls, n, counts.get(cls, 0), why)
        for cls, (n, why) in sorted(needed_counts(command).items())
        if counts.get(cls, 0) < n
    ]
