"""Text from people and files checked once: commands, names and descriptions."""

from __future__ import annotations

import unicodedata

from llmhrc.core.errors import LlmhrcError

MAX_COMMAND_LENGTH = 1000  # characters of one command


class CommandError(LlmhrcError, ValueError):
    """A command that cannot be planned as given (empty, too long, or not plain text)."""


def bad_character(text: str, allow_whitespace: bool = False) -> str | None:
    """The first control character or lone surrogate in ``text`` (tabs and newlines allowed if asked), or None."""
    for c in text:
        if allow_whitespace and c in "\t\n\r":
            continue
        if unicodedata.category(c) in ("Cc", "Cs"):
            return c
    return None


def _shown(c: str) -> str:
    return f"U+{ord(c):04X}"


def command_text(command: object) -> str:
    """``command`` with runs of white space made one space, or a :class:`CommandError` that says what to fix."""
    if not isinstance(command, str):
        raise CommandError(f"a command must be text; got {type(command).__name__}")
    if len(command) > MAX_COMMAND_LENGTH:
        raise CommandError(f"the command is {len(command)} characters long; at most {MAX_COMMAND_LENGTH} are accepted")
    bad = bad_character(command, allow_whitespace=True)
    if bad is not None:
        kind = "an unpaired surrogate" if unicodedata.category(bad) == "Cs" else "a control character"
        raise CommandError(f"the command contains {kind} ({_shown(bad)}): type it as plain text")
    text = " ".join(command.split())
    if not text:
        raise CommandError("the command is empty: say what the robot should do")
    if not any(c.isalnum() for c in text):
        raise CommandError(f"the command {text[:40]!r} has no words: say what the robot should do")
    return text
