"""The checks every teleoperation message from the page goes through (the joystick's and the headset's).

A message is one JSON object with known keys; a flag is a JSON boolean; a number is finite and within
its range. Each refusal is a ``TeleopMessageError`` that says which value was wrong and what was
expected.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence

from llmhrc.core import LlmhrcError


class TeleopMessageError(LlmhrcError, ValueError):
    """A teleoperation message that is malformed or out of range."""


def json_object(message: str | bytes | Mapping[str, object], what: str, keys: Sequence[str]) -> Mapping[str, object]:
    """``message`` (JSON text or an already decoded mapping) as a mapping whose keys are all in ``keys``."""
    if isinstance(message, (str, bytes)):
        try:
            data = json.loads(message)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise TeleopMessageError(f"{what} is not JSON ({e}); send an object with keys {tuple(keys)}") from None
    else:
        data = message
    if not isinstance(data, Mapping):
        raise TeleopMessageError(f"a {what} must be a JSON object; got {type(data).__name__}")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise TeleopMessageError(f"unknown key(s) {', '.join(map(str, unknown))} in the {what}; use {tuple(keys)}")
    return data


def flag(data: Mapping[str, object], key: str) -> bool:
    """``data[key]`` as a boolean (absent: false)."""
    v = data.get(key, False)
    if not isinstance(v, bool):
        raise TeleopMessageError(f"{key} must be true or false; got {v!r}")
    return v


def number(v: object, what: str, lo: float, hi: float) -> float:
    """``v`` as a finite float within ``[lo, hi]``; ``what`` names it in the refusal (with its unit)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TeleopMessageError(f"{what} must be a finite number; got {v!r}")
    if not lo <= v <= hi:
        raise TeleopMessageError(f"{what} = {v:g} is outside [{lo:g}, {hi:g}]; send a value within it")
    return float(v)
