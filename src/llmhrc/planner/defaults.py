"""The planner as llmhrc sets it up by default, with each part measured on the held-out split.

Skill mode (the model picks sub-task templates). With the embedded model serving the
shipped LoRA adapter: zero-shot prompts — the adapter was trained on them, and retrieved
examples only distract it (99% vs 91% feasible). With any other model (your own GGUF, a
remote provider): the three nearest training commands by MiniLM as solved examples
(90% vs 16% zero-shot for the plain SmolLM2). See ``bench/results/planner_adaptation.json``.
"""

from __future__ import annotations

from pathlib import Path

from llmhrc.planner.backends.base import LLMBackend
from llmhrc.planner.examples import Similarity, retrieval_examples
from llmhrc.planner.planner import Planner
from llmhrc.skills.learned import LearnedSkill

DEFAULT_MODE = "skills"
SHOTS_WITHOUT_ADAPTER = 3


def serves_shipped_adapter(backend: LLMBackend) -> bool:
    """Whether ``backend`` is the embedded server running the shipped planner adapter."""
    from llmhrc.planner.backends.embedded import EmbeddedBackend, shipped_adapter

    return isinstance(backend, EmbeddedBackend) and backend.server.lora == shipped_adapter()


def default_shots(backend: LLMBackend) -> int:
    """0 for the adapted embedded model, else ``SHOTS_WITHOUT_ADAPTER``."""
    return 0 if serves_shipped_adapter(backend) else SHOTS_WITHOUT_ADAPTER


def make_planner(
    backend: LLMBackend,
    learned: list[LearnedSkill] | None = None,
    *,
    mode: str = DEFAULT_MODE,
    shots: int | None = None,
    examples: str | Path | None = None,
    similarity: Similarity = "minilm",
    max_tokens: int | None = None,
) -> Planner:
    """A planner on ``backend`` with the measured defaults; ``shots=None`` picks them per backend."""
    if mode not in ("skills", "motions"):
        raise ValueError(f"planner mode must be 'skills' or 'motions', not {mode!r}")
    n = default_shots(backend) if shots is None else shots
    return Planner(
        backend,
        list(learned or []),
        max_tokens=max_tokens,
        mode=mode,
        examples=retrieval_examples(examples, n, mode, similarity),
    )
