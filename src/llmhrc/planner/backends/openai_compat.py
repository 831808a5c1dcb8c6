"""Any OpenAI-compatible chat server (OpenAI, Ollama, vLLM, llama.cpp's server, LM Studio).

Reached through the official ``openai`` client: temperature 0, one total deadline per completion
(connecting, reading and retries together), bounded retries with exponential backoff on connection
errors, 408/409/429 and 5xx, and the plan's JSON schema sent as structured output.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Any

import openai

from llmhrc.core.config import config_path, setting
from llmhrc.core.jsonsafe import JSONInputError
from llmhrc.core.jsonsafe import loads as json_loads
from llmhrc.planner.backends.base import (
    Completion,
    LLMBackend,
    LLMError,
    LLMResponseError,
    LLMTimeoutError,
    LLMUnavailableError,
    Message,
)

ENV_BASE_URL = "LLMHRC_LLM_BASE_URL"
ENV_MODEL = "LLMHRC_LLM_MODEL"
ENV_API_KEY = "LLMHRC_LLM_API_KEY"
CONNECT_TIMEOUT_S = 10.0  # of the deadline, at most this long to connect
MAX_REPLY_BYTES = 4 * 2**20
RETRY_STATUSES = (408, 409, 429, 500, 502, 503, 504)
RETRY_BASE_S, RETRY_MAX_S = 0.5, 4.0  # exponential backoff between tries


@dataclass(frozen=True)
class OpenAIConfig:
    """Where the server is and how to talk to it.

    Attributes:
        base_url: e.g. ``https://api.openai.com/v1`` or ``http://127.0.0.1:11434/v1`` (Ollama).
        model: the model name the server knows.
        api_key: sent as a bearer token; local servers accept any.
        timeout_s: the whole completion's deadline, retries included.
        max_retries: retries after the first try, with exponential backoff, within the deadline.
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


class _Attempt:
    """One request's progress, shared with the thread that makes it (for the error message on a deadline)."""

    def __init__(self) -> None:
        self.received = 0
        self.cancel = threading.Event()
        self.body: bytes | None = None
        self.error: BaseException | None = None


class OpenAICompatibleBackend(LLMBackend):
    """Chat completions from an OpenAI-compatible server.

    ``timeout_s`` is one total deadline for a completion: connecting, waiting, reading the reply and every
    retry together. A server that trickles its reply a byte at a time is cut off at the deadline as surely
    as a silent one (a per-read timeout alone would wait for ever), and the error says which it was.
    """

    name = "openai-compatible"

    def __init__(self, config: OpenAIConfig) -> None:
        self.config = config
        self._client = openai.OpenAI(
            base_url=config.base_url,
            api_key=config.api_key,
            timeout=config.timeout_s,
            max_retries=0,  # retried here, inside the one deadline
        )

    @property
    def _where(self) -> str:
        return f"{self.config.base_url} (model {self.config.model!r})"

    def complete(
        self, messages: list[Message], schema: dict[str, Any] | None = None, max_tokens: int = 1024
    ) -> Completion:
        kwargs: dict[str, Any] = {
            "model": self.config.model,
            "messages": messages,
            "temperature": 0.0,
            "max_tokens": max_tokens,
        }
        if schema is not None and self.config.structured_output:
            kwargs["response_format"] = {"type": "json_schema", "json_schema": {"name": "plan", "schema": schema}}
        t0 = time.perf_counter()
        deadline = time.monotonic() + self.config.timeout_s
        tries = 0
        while True:
            tries += 1
            try:
                body = self._attempt(kwargs, deadline)
                break
            except (LLMUnavailableError, _RetryableError) as e:
                wait = min(RETRY_BASE_S * 2 ** (tries - 1), RETRY_MAX_S)
                if tries > self.config.max_retries or time.monotonic() + wait >= deadline:
                    raise (e.error if isinstance(e, _RetryableError) else e) from None
                time.sleep(wait)
        return self._completion(body, time.perf_counter() - t0)

    def _attempt(self, kwargs: dict[str, Any], deadline: float) -> bytes:
        """The reply's body, fetched on a helper thread so that the deadline holds whatever the server does."""
        remaining = deadline - time.monotonic()
        attempt = _Attempt()
        worker = threading.Thread(
            target=self._fetch, args=(kwargs, remaining, attempt), name="llmhrc-llm-request", daemon=True
        )
        worker.start()
        worker.join(max(0.0, remaining))
        if worker.is_alive():
            attempt.cancel.set()  # the thread stops at its next chunk or its own read timeout
            raise LLMTimeoutError(self._late(attempt))
        if attempt.error is not None:
            raise attempt.error
        assert attempt.body is not None
        return attempt.body

    def _late(self, attempt: _Attempt) -> str:
        total = f"{self.config.timeout_s:g} s"
        if attempt.received:
            what = f"was still sending its reply ({attempt.received} bytes so far) and did not finish within {total}"
        else:
            what = f"did not answer within {total}"
        return (
            f"the LLM at {self._where} {what} (one deadline for the whole request, retries included): "
            "try a smaller model or a longer timeout_s under [llm]"
        )

    def _fetch(self, kwargs: dict[str, Any], remaining: float, attempt: _Attempt) -> None:
        per_request = openai.Timeout(max(0.05, remaining), connect=max(0.05, min(remaining, CONNECT_TIMEOUT_S)))
        client = self._client.with_options(timeout=per_request)
        try:
            with client.chat.completions.with_streaming_response.create(**kwargs) as response:
                chunks = []
                for chunk in response.iter_bytes():
                    attempt.received += len(chunk)
                    if attempt.cancel.is_set():
                        return
                    if attempt.received > MAX_REPLY_BYTES:
                        raise LLMResponseError(
                            f"the LLM at {self._where} sent a reply of more than {MAX_REPLY_BYTES} bytes; "
                            "a plan is never that long"
                        )
                    chunks.append(chunk)
                attempt.body = b"".join(chunks)
        except openai.APITimeoutError:
            attempt.error = LLMTimeoutError(self._late(attempt))
        except openai.APIConnectionError as e:
            attempt.error = LLMUnavailableError(
                f"cannot reach the LLM at {self._where}: {e.__cause__ or e}; is the server running and the URL right?"
            )
        except openai.APIStatusError as e:
            error = LLMResponseError(f"the LLM at {self._where} answered HTTP {e.status_code}: {_status_body(e)}")
            attempt.error = _RetryableError(error) if e.status_code in RETRY_STATUSES else error
        except (openai.OpenAIError, ValueError) as e:
            attempt.error = LLMResponseError(f"the LLM at {self._where} sent a reply that could not be read: {e}")
        except LLMResponseError as e:
            attempt.error = e
        except Exception as e:  # the HTTP library's own errors while the body streams in (a reset connection)
            attempt.error = LLMUnavailableError(
                f"the connection to the LLM at {self._where} broke while its reply was arriving "
                f"({type(e).__name__}: {e}); is the server still running?"
            )

    def _completion(self, body: bytes, latency: float) -> Completion:
        where = self._where
        try:
            data = json_loads(body, what="the reply")
        except JSONInputError as e:
            raise LLMResponseError(f"the LLM at {where} sent a reply that is not a chat completion: {e}") from None
        if not isinstance(data, dict):
            raise LLMResponseError(f"the LLM at {where} sent a reply that is not a chat completion: {_clip(body)}")
        choices = data.get("choices")
        first = choices[0] if isinstance(choices, list) and choices else None
        message = first.get("message") if isinstance(first, dict) else None
        if not isinstance(message, dict):
            raise LLMResponseError(f"the LLM at {where} sent a completion without choices: {_clip(body)}")
        content = message.get("content") or ""
        if not isinstance(content, str):
            raise LLMResponseError(f"the LLM at {where} sent a message whose content is not text: {_clip(body)}")
        usage = data.get("usage") if isinstance(data.get("usage"), dict) else {}
        tokens = usage.get("completion_tokens")
        model = data.get("model")
        return Completion(
            text=content,
            finish_reason=str(first.get("finish_reason") or "stop"),  # type: ignore[union-attr]
            latency_s=latency,
            model=model if isinstance(model, str) and model else self.config.model,
            completion_tokens=tokens if isinstance(tokens, int) and not isinstance(tokens, bool) else None,
        )

    def close(self) -> None:
        self._client.close()


class _RetryableError(Exception):
    """An answer worth asking again for (HTTP 408, 409, 429 or 5xx), carrying the error to raise if not."""

    def __init__(self, error: LLMError) -> None:
        super().__init__(str(error))
        self.error = error


def _status_body(e: openai.APIStatusError) -> str:
    try:
        return _clip((e.response.text or "").encode()) if e.response is not None else ""
    except Exception:  # a streamed body that was not read, or the connection broke
        return ""


def _clip(body: bytes, limit: int = 300) -> str:
    text = body[:limit].decode("utf-8", "replace")
    return text + ("…" if len(body) > limit else "")
