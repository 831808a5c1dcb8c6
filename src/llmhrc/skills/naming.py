"""Names for taught skills: action + target, and the same name again for the same task.

The paper's planner once named a second demonstration of "close the oven"
``close_oven_handle`` although ``close_oven`` existed. Here a name is reduced to its
key — action, object, segment — so ``close_oven_handle`` and ``close_oven`` are the
same skill, while ``open_oven_handle`` (approach) and ``open_oven_handle_ex`` (the
opening motion, the demonstration's second segment) stay two.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

from llmhrc.core.scene import class_of_label

# multi-word verbs first; every phrase maps to one action word
ACTIONS: tuple[tuple[str, str], ...] = (
    ("power on", "power_on"),
    ("turn on", "power_on"),
    ("switch on", "power_on"),
    ("start", "power_on"),
    ("open", "open"),
    ("close", "close"),
    ("shut", "close"),
    ("push", "push"),
    ("press", "push"),
    ("pull", "pull"),
    ("pick up", "pick"),
    ("pick", "pick"),
    ("grab", "pick"),
    ("put", "put"),
    ("place", "put"),
    ("move", "put"),
    ("turn", "turn"),
    ("rotate", "turn"),
    ("wipe", "wipe"),
)
PART_WORDS = ("handle", "knob", "door")
SEGMENT_MARK = "ex"  # the second segment of a demonstration cut in two


def action_of(description: str) -> str:
    """The action word of a sub-task description ("shut the oven" → ``close``)."""
    text = " " + re.sub(r"[^a-z ]+", " ", description.lower()) + " "
    hits = [(text.find(f" {phrase} "), -len(phrase), word) for phrase, word in ACTIONS if f" {phrase} " in text]
    if not hits:
        raise ValueError(f"no action verb in {description!r}: name the skill yourself (action_target)")
    return min(hits)[2]


def skill_key(name: str) -> tuple[str, str, bool]:
    """(action, object, second segment?) of a skill name, e.g. ``open_oven_handle_ex`` → (open, oven, True)."""
    words = name.lower().split("_")
    segment = len(words) > 1 and words[-1] == SEGMENT_MARK
    if segment:
        words = words[:-1]
    action = words[0]
    rest = words[1:]
    if action == "power" and rest[:1] == ["on"]:
        action, rest = "power_on", rest[1:]
    obj = "_".join(w for w in rest if w not in PART_WORDS)
    return action, class_of_label(obj) if obj else "", segment


def match_skill(name: str, existing: Iterable[str]) -> str | None:
    """The library's name for the same skill as ``name``: exact, same key, or a close spelling."""
    existing = list(existing)
    if name in existing:
        return name
    key = skill_key(name)
    same = [e for e in existing if skill_key(e) == key]
    if same:
        return min(same, key=len)
    close = difflib.get_close_matches(name, existing, n=1, cutoff=0.88)
    return close[0] if close and skill_key(close[0])[2] == key[2] else None


def name_skill(description: str, target: str, existing: Iterable[str] = (), segment: int = 0) -> str:
    """The name to save a new demonstration under: the library's if it already has this skill.

    Args:
        description: the sub-task the demonstration was taught for ("open the oven").
        target: the object it was recorded relative to (``oven_handle``).
        existing: the names already in the DMP library.
        segment: 0 for a whole demonstration or its first segment, 1 for the second (``_ex``).
    """
    name = f"{action_of(description)}_{target}" + (f"_{SEGMENT_MARK}" if segment else "")
    return match_skill(name, existing) or name
