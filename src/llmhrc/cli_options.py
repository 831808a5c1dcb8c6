"""Bounds every ``llmhrc`` verb applies to its numbers, in one place, so that bad input is refused up front.

A seed is 0 … 2³²−1 (numpy's range; one scene each); a count of trials, scenes, images or examples at most
:data:`COUNT_MAX`, so that a typo of a few zeros is an error rather than days of work; floats must be finite.
"""

from __future__ import annotations

import math

import typer

from llmhrc.core.scene import SEED_MAX

__all__ = ["COUNT_MAX", "SEED_MAX", "SHOTS_MAX", "THREADS_MAX", "TOKENS_MAX", "WORKERS_MAX", "finite"]
COUNT_MAX = 100_000
THREADS_MAX = 256
WORKERS_MAX = 256
TOKENS_MAX = 32_768
SHOTS_MAX = 64


def finite(value: float | None) -> float | None:
    """A Typer callback: refuse NaN and infinities, which pass ``min``/``max`` checks unnoticed."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"must be a finite number, not {value}")
    return value
