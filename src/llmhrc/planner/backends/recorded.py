"""Recorded answers served over real HTTP on loopback, for tests and reproducible demos.

``RecordedServer`` speaks the OpenAI chat-completions protocol and answers each request
with the next canned ``Reply`` — good ones, broken JSON, truncated answers
(``finish_reason=length``), HTTP errors, bodies that are not JSON, slow answers — so
tests exercise the real ``openai`` client and the planner's error handling. It keeps
every request it received, so a test can read what the planner sent.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from llmhrc.planner.backends.openai_compat import OpenAICompatibleBackend, OpenAIConfig


@dataclass(frozen=True)
class Reply:
    """One canned answer.

    Attributes:
        content: the assistant's text.
        finish_reason: ``stop`` or ``length``.
        status: HTTP status; anything but 200 sends ``content`` as an error body.
        delay_s: wait this long before answering (to provoke timeouts).
        raw_body: send these bytes instead of a completion (e.g. broken JSON).
    """

    content: str = ""
    finish_reason: str = "stop"
    status: int = 200
    delay_s: float = 0.0
    raw_body: str | None = None

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Reply:
        return Reply(**{k: d[k] for k in ("content", "finish_reason", "status", "delay_s", "raw_body") if k in d})


class RecordedServer:
    """An OpenAI-compatible HTTP server on 127.0.0.1 that plays back ``replies`` in order.

    When the replies run out, the last one repeats.
    """

    def __init__(self, replies: list[Reply]) -> None:
        if not replies:
            raise ValueError("a recorded server needs at least one reply")
        self.replies = list(replies)
        self.requests: list[dict[str, Any]] = []
        self._next = 0
        self._lock = threading.Lock()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    @staticmethod
    def from_file(path: str | Path) -> RecordedServer:
        """Replies from a JSON-lines file, one ``Reply`` object per line."""
        lines = Path(path).read_text().splitlines()
        return RecordedServer([Reply.from_dict(json.loads(x)) for x in lines if x.strip()])

    @property
    def base_url(self) -> str:
        assert self._httpd is not None, "start() the server first"
        return f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"

    def _take(self, request: dict[str, Any]) -> Reply:
        with self._lock:
            self.requests.append(request)
            r = self.replies[min(self._next, len(self.replies) - 1)]
            self._next += 1
            return r

    def start(self) -> RecordedServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def _send(self, status: int, body: bytes) -> None:
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:
                self._send(
                    200, json.dumps({"object": "list", "data": [{"id": "recorded", "object": "model"}]}).encode()
                )

            def do_POST(self) -> None:
                n = int(self.headers.get("Content-Length") or 0)
                try:
                    req = json.loads(self.rfile.read(n) or b"{}")
                except json.JSONDecodeError:
                    req = {}
                r = server._take(req)
                if r.delay_s:
                    time.sleep(r.delay_s)
                if r.raw_body is not None:
                    body = r.raw_body.encode()
                elif r.status != 200:
                    body = json.dumps({"error": {"message": r.content or "error", "code": r.status}}).encode()
                else:
                    body = json.dumps(
                        {
                            "id": f"rec-{len(server.requests)}",
                            "object": "chat.completion",
                            "created": int(time.time()),
                            "model": req.get("model", "recorded"),
                            "choices": [
                                {
                                    "index": 0,
                                    "message": {"role": "assistant", "content": r.content},
                                    "finish_reason": r.finish_reason,
                                }
                            ],
                            "usage": {
                                "prompt_tokens": 0,
                                "completion_tokens": len(r.content.split()),
                                "total_tokens": 0,
                            },
                        }
                    ).encode()
                with contextlib.suppress(BrokenPipeError, ConnectionResetError):  # the client gave up
                    self._send(r.status, body)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None

    def backend(self, timeout_s: float = 10.0, max_retries: int = 0) -> OpenAICompatibleBackend:
        """The real OpenAI-compatible client pointed at this server."""
        return OpenAICompatibleBackend(
            OpenAIConfig(self.base_url, "recorded", timeout_s=timeout_s, max_retries=max_retries)
        )

    def __enter__(self) -> RecordedServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
