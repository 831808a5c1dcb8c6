"""Any OpenAI-compatible chat server (OpenAI, Ollama, vLLM, llama.cpp's server, LM Studio).

Reached through the official ``openai`` client: temperature 0, a timeout per request,
bounded retries with exponential backoff (the client's own, on connection errors,
408/409/429 and 5xx), and the plan's JSON schema sent as structured output.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

import openai

from llmhrc.core.config import config_path, setting
from llmhrc.planner.backends.base import (
    Completion,
    LLMBackend,
    LLMResponseError,
    LLMTimeoutError,
    LLMUnavailableError,
    Message,
)

ENV_BASE_URL = "LLMHRC_LLM_BASE_URL"
ENV_MODEL = "LLMHRC_LLM_MODEL"
ENV_API_KEY = "LLMHRC_LLM_API_KEY"


@dataclass(frozen=True)
class OpenAIConfig:
    """Where the server is and how to talk to it.

    Attributes:
        base_url: e.g. ``https://api.openai.com/v1`` or ``http://127.0.0.1:11434/v1`` (Ollama).
        model: the model name the server knows.
        api_key: sent as a bearer token; local servers accept any.
        timeout_s: per request.
        max_retries: retries after the first try, with exponential backoff.
        structured_output: send the JSON schema as ``response_format`` (turn off for
            servers that reject it; the answer is then validated all the same).
    """

    base_url: str
    model: str
    api_key: str = "not-needed"
    timeout_s: float = 120.0
    max_retries: int = 2
    structured_output: bool = True

    @staticmethod
    def from_env(base_url: str | None = None, model: str | None = None, api_key: str | None = None) -> OpenAIConfig:
        """Flags first, then ``LLMHRC_LLM_BASE_URL`` / ``_MODEL`` / ``_API_KEY``, then ``[llm]`` of the config file."""
        url = setting("llm", "base_url", ENV_BASE_URL, base_url)
        if not url:
            raise LLMUnavailableError(
                f"no LLM server given: pass --base-url, set {ENV_BASE_URL}, or base_url under [llm] in {config_path()}"
            )
        key = setting("llm", "api_key", ENV_API_KEY, api_key) or os.environ.get("OPENAI_API_KEY") or "not-needed"
        timeout = setting("llm", "timeout_s")
        return OpenAIConfig(
            base_url=str(url),
            model=str(setting("llm", "model", ENV_MODEL, model) or "default"),
            api_key=str(key),
            timeout_s=float(timeout) if timeout is not None else 120.0,
        )


class OpenAICompatibleBackend(LLMBackend):
    """Chat completions from an OpenAI-compatible server."""

    name = "openai-compatible"

    def __init__(self, config: OpenAIConfig) -> None:
        self.config = config
        self._client = openai.OpenAI(
            base_url=config.base_url,
            api_key=config.api_key,
            timeout=config.timeout_s,
            max_retries=config.max_retries,
        )

    def complete(
        self, messages: list[Message], schema: dict[str, Any] | None = None, max_tokens: int = 1024
    ) -> Completion:
        kwargs: dict[str, Any] = {}
        if schema is not None and self.config.structured_output:
            kwargs["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": "plan", "schema": schema},
            }
        where = f"{self.config.base_url} (model {self.config.model!r})"
        t0 = time.perf_counter()
        try:
            r = self._client.chat.completions.create(
                model=self.config.model,
                messages=messages,  # type: ignore[arg-type]
                temperature=0.0,
                max_tokens=max_tokens,
                **kwargs,
            )
        except openai.APITimeoutError:
            raise LLMTimeoutError(
                f"the LLM at {where} did not answer within {self.config.timeout_s:g} s "
                f"({self.config.max_retries} retries): try a smaller model or a longer timeout"
            ) from None
        except openai.APIConnectionError as e:
            raise LLMUnavailableError(
                f"cannot reach the LLM at {where}: {e.__cause__ or e}; is the server running and the URL right?"
            ) from None
        except openai.APIStatusError as e:
            body = (e.response.text or "")[:300] if e.response is not None else ""
            raise LLMResponseError(f"the LLM at {where} answered HTTP {e.status_code}: {body}") from None
        except (openai.OpenAIError, ValueError) as e:  # a body that is not JSON, or not a completion
            raise LLMResponseError(f"the LLM at {where} sent a reply that is not a chat completion: {e}") from None
        latency = time.perf_counter() - t0
        choices = getattr(r, "choices", None)
        if not choices or getattr(choices[0], "message", None) is None:
            raise LLMResponseError(f"the LLM at {where} sent a completion without choices: {str(r)[:300]}")
        c = choices[0]
        usage = getattr(r, "usage", None)
        return Completion(
            text=c.message.content or "",
            finish_reason=c.finish_reason or "stop",
            latency_s=latency,
            model=getattr(r, "model", "") or self.config.model,
            completion_tokens=getattr(usage, "completion_tokens", None),
        )

    def close(self) -> None:
        self._client.close()
