"""The contract every LLM backend keeps: chat messages and an output constraint in, text out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

from llmhrc.core import LlmhrcError

Message = dict[str, str]  # {"role": "system" | "user" | "assistant", "content": …}


class LLMError(LlmhrcError):
    """The language model could not be asked, or its reply could not be read."""


class LLMUnavailableError(LLMError):
    """No server answers at the configured address (not started, crashed, wrong URL)."""


class LLMTimeoutError(LLMError):
    """The server did not answer in time, after the allowed retries."""


class LLMResponseError(LLMError):
    """The server answered with an HTTP error or a reply that is not a chat completion."""


@dataclass(frozen=True)
class Completion:
    """One answer.

    Attributes:
        text: what the model wrote.
        finish_reason: ``stop`` when it finished; ``length`` when ``max_tokens`` cut it off.
        latency_s: wall time of the request, retries included.
        model: the model the server says answered.
        completion_tokens: tokens generated, when the server reports them.
    """

    text: str
    finish_reason: str
    latency_s: float
    model: str = ""
    completion_tokens: int | None = None


class LLMBackend(ABC):
    """A language model behind a chat interface.

    Backends are context managers: ``with backend: …`` releases servers and
    connections on exit, also on error.
    """

    name: str = "llm"

    @abstractmethod
    def complete(
        self, messages: list[Message], schema: dict[str, Any] | None = None, max_tokens: int = 1024
    ) -> Completion:
        """Ask for one answer at temperature 0.

        Args:
            messages: the conversation so far.
            schema: a JSON schema the answer must follow (structured output), or None.
            max_tokens: the most tokens to generate.

        Raises:
            LLMUnavailableError, LLMTimeoutError, LLMResponseError: with what to do.
        """

    def close(self) -> None:  # noqa: B027 - optional for backends that hold nothing
        """Release what the backend holds; calling it twice is harmless."""

    def __enter__(self) -> LLMBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
