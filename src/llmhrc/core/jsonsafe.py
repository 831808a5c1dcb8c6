"""JSON from outside (files, websocket frames, LLM replies) read with bounds, never a crash.

``json.loads`` on hostile text raises errors that are not ``JSONDecodeError``: ``RecursionError``
for arrays nested 100,000 deep, ``ValueError`` for an integer of more than 4,300 digits, and it
accepts ``NaN`` and ``Infinity``. :func:`loads` turns every one of these into a
:class:`JSONInputError` (a ``ValueError``) that says what was wrong, and also refuses text over a
size limit and nesting deeper than :data:`MAX_DEPTH`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from llmhrc.core.errors import LlmhrcError

MAX_DEPTH = 64  # no llmhrc document nests deeper than about 6
MAX_NUMBER_DIGITS = 400  # a float64 prints in at most ~25 characters; more is an attack or a bug


class JSONInputError(LlmhrcError, ValueError):
    """Text that is not JSON within the bounds llmhrc reads."""


def _constant(name: str) -> Any:
    raise JSONInputError(f"{name} is not a number JSON allows: give a finite number")


def _number(text: str) -> Any:
    if len(text) > MAX_NUMBER_DIGITS:
        raise JSONInputError(f"a number of {len(text)} characters is too long (at most {MAX_NUMBER_DIGITS})")
    return int(text)


def _float(text: str) -> float:
    if len(text) > MAX_NUMBER_DIGITS:
        raise JSONInputError(f"a number of {len(text)} characters is too long (at most {MAX_NUMBER_DIGITS})")
    value = float(text)
    if value in (float("inf"), float("-inf")):
        raise JSONInputError(f"{text[:40]} is out of the range of a float: give a finite number")
    return value


def depth(value: Any) -> int:
    """How deeply ``value`` nests lists and dicts (a scalar: 0), without recursion."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict):
            items: Any = item.values()
        elif isinstance(item, list):
            items = item
        else:
            deepest = max(deepest, level)
            continue
        deepest = max(deepest, level + 1)
        stack.extend((child, level + 1) for child in items)
    return deepest


def loads(
    text: str | bytes, *, what: str = "the input", max_bytes: int | None = None, max_depth: int = MAX_DEPTH
) -> Any:
    """``text`` parsed as JSON, or a :class:`JSONInputError` naming ``what`` and the problem."""
    size = len(text)
    if max_bytes is not None and size > max_bytes:
        raise JSONInputError(f"{what} is {size} bytes; the most accepted is {max_bytes}")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            raise JSONInputError(f"{what} is not UTF-8 text ({e.reason} at byte {e.start})") from None
    try:
        value = json.loads(text, parse_constant=_constant, parse_int=_number, parse_float=_float)
    except JSONInputError as e:
        raise JSONInputError(f"{what}: {e}") from None
    except json.JSONDecodeError as e:
        raise JSONInputError(f"{what} is not valid JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    except RecursionError:
        raise JSONInputError(f"{what} nests too deeply (at most {max_depth} levels)") from None
    except ValueError as e:
        raise JSONInputError(f"{what} is not usable JSON: {e}") from None
    if depth(value) > max_depth:
        raise JSONInputError(f"{what} nests too deeply (at most {max_depth} levels)")
    return value


MAX_FILE_BYTES = 256 * 2**20  # a JSON-lines file of commands or examples; the shipped corpus is ~1 MB


def read_jsonl(path: str | Path, *, what: str = "the file") -> list[tuple[int, dict[str, Any]]]:
    """The objects of a JSON-lines file with their line numbers (blank lines skipped).

    Any problem is a :class:`JSONInputError` naming the file and the line: not readable, not UTF-8, a line
    that is not JSON within :func:`loads`' bounds or not an object, or no object at all.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise JSONInputError(f"{what} {p} is a folder; give a .jsonl file")
        if p.stat().st_size > MAX_FILE_BYTES:
            raise JSONInputError(f"{what} {p} is larger than {MAX_FILE_BYTES} bytes")
        data = p.read_bytes()
    except OSError as e:
        raise JSONInputError(f"cannot read {what} {p}: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise JSONInputError(f"{what} {p} is not UTF-8 text ({e.reason} at byte {e.start})") from None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        row = loads(line, what=f"{p} line {n}")
        if not isinstance(row, dict):
            raise JSONInputError(f"{p} line {n} is not a JSON object")
        rows.append((n, row))
    if not rows:
        raise JSONInputError(f"{what} {p} holds no lines of JSON: give one object per line")
    return rows
