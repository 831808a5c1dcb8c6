"""The planner as llmhrc sets it up by default, with each part measured on the held-out split.

Goal mode: the model translates the command into the understood goal (or a refusal) and a
search finds the plan (``bench/results/planner_goal.json``). With the embedded model serving
a LoRA adapter (the shipped one, or your own from ``llmhrc planner train``): zero-shot prompts —
adapters are trained on them. With any other
model (your own GGUF, a remote provider): the three nearest training commands by MiniLM as
solved examples (the earlier skill mode measured 90% vs 16% zero-shot for the plain SmolLM2,
``bench/results/planner_adaptation.json``).
"""

from __future__ import annotations

from pathlib import Path

from llmhrc.planner.backends.base import LLMBackend
from llmhrc.planner.examples import Similarity, retrieval_examples
from llmhrc.planner.planner import MODES, Planner
from llmhrc.skills.learned import LearnedSkill

DEFAULT_MODE = "goal"
ADAPTER_MODE = "goal"  # what the shipped adapter was trained for (bench/results/planner_lora_train.json)
SHOTS_WITHOUT_ADAPTER = 3


def serves_adapter(backend: LLMBackend) -> bool:
    """Whether ``backend`` is the embedded server running a LoRA adapter (the shipped one, or one
    ``llmhrc planner train`` made: both are trained on zero-shot prompts)."""
    from llmhrc.planner.backends.embedded import EmbeddedBackend

    return isinstance(backend, EmbeddedBackend) and backend.server.lora is not None


def default_shots(backend: LLMBackend, mode: str = DEFAULT_MODE) -> int:
    """0 for the adapted embedded model in the mode adapters are trained for (goal), else ``SHOTS_WITHOUT_ADAPTER``."""
    return 0 if serves_adapter(backend) and mode == ADAPTER_MODE else SHOTS_WITHOUT_ADAPTER


def default_second_look(mode: str, shots: int | None, resolved: int) -> bool:
    """Whether a planner gets a second look by default: in goal mode, zero-shot by default
    (``shots`` not given and ``resolved`` to 0) — examples only where its answer is in doubt."""
    return mode == "goal" and shots is None and resolved == 0


def make_planner(
    backend: LLMBackend,
    learned: list[LearnedSkill] | None = None,
    *,
    mode: str = DEFAULT_MODE,
    shots: int | None = None,
    examples: str | Path | None = None,
    similarity: Similarity = "minilm",
    max_tokens: int | None = None,
    second_look: bool | None = None,
) -> Planner:
    """A planner on ``backend`` with the measured defaults; ``shots=None`` picks them per backend.

    ``second_look``: a refusal or a goal to confirm is translated once more with the nearest
    training commands as examples (``Planner.second_look``); None: with the zero-shot default.
    """
    if mode not in MODES:
        raise ValueError(f"planner mode must be one of {', '.join(MODES)}, not {mode!r}")
    n = default_shots(backend, mode) if shots is None else shots
    if second_look is None:
        second_look = default_second_look(mode, shots, n)
    again = SHOTS_WITHOUT_ADAPTER if second_look and mode == "goal" else 0
    return Planner(
        backend,
        list(learned or []),
        max_tokens=max_tokens,
        mode=mode,
        examples=retrieval_examples(examples, n, mode, similarity),
        second_look=retrieval_examples(examples, again, mode, similarity, lazy=True) if again else None,
    )
