"""LLM backends, one per file behind ``LLMBackend``: any OpenAI-compatible server, the
embedded llama.cpp server, and recorded answers for tests."""

from llmhrc.planner.backends.base import (
    Completion,
    LLMBackend,
    LLMError,
    LLMResponseError,
    LLMTimeoutError,
    LLMUnavailableError,
    Message,
)
from llmhrc.planner.backends.embedded import EmbeddedBackend, EmbeddedConfig, EmbeddedServer
from llmhrc.planner.backends.openai_compat import OpenAICompatibleBackend, OpenAIConfig
from llmhrc.planner.backends.recorded import RecordedServer, Reply


def make_backend(
    base_url: str | None = None, model: str | None = None, api_key: str | None = None, **embedded: object
) -> LLMBackend:
    """The provider the settings choose: a server (flag, environment or ``[llm] base_url``), else the embedded model."""
    from llmhrc.core.config import setting
    from llmhrc.planner.backends.openai_compat import ENV_BASE_URL

    if setting("llm", "base_url", ENV_BASE_URL, base_url):
        return OpenAICompatibleBackend(OpenAIConfig.from_env(base_url, model, api_key))
    return EmbeddedBackend(EmbeddedConfig(**embedded))  # type: ignore[arg-type]


__all__ = [
    "Completion",
    "EmbeddedBackend",
    "EmbeddedConfig",
    "EmbeddedServer",
    "LLMBackend",
    "LLMError",
    "LLMResponseError",
    "LLMTimeoutError",
    "LLMUnavailableError",
    "Message",
    "OpenAICompatibleBackend",
    "OpenAIConfig",
    "RecordedServer",
    "Reply",
    "make_backend",
]
