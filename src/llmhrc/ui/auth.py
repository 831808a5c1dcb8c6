"""The supervisor's token: one shared secret, checked before any request reaches the robot.

Every ``/api/*`` request and the ``/ws`` websocket must carry the token, as
``Authorization: Bearer <token>`` or (for an ``<img>`` or a websocket URL, which cannot set
headers) ``?token=<token>``. The check is an ASGI middleware, so a request without it is refused
before its body is even read: HTTP 401, or websocket close code 4401. The page itself, its static
files and the OpenAPI docs load without one.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any
from urllib.parse import parse_qs

ENV_VAR = "LLMHRC_TOKEN"
WS_CLOSE_UNAUTHORIZED = 4401

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def resolve_token(token: str | None = None) -> str:
    """``token`` if given, else ``LLMHRC_TOKEN``, else a fresh random one (``secrets.token_urlsafe``)."""
    chosen = token or os.environ.get(ENV_VAR) or secrets.token_urlsafe(24)
    if len(chosen) < 8:
        raise ValueError(f"the supervisor token must be at least 8 characters long; got {len(chosen)}")
    return chosen


def token_matches(given: str | None, expected: str) -> bool:
    """Whether ``given`` is the token, compared in constant time."""
    if not given:
        return False
    return secrets.compare_digest(given.encode("utf-8"), expected.encode("utf-8"))


def request_token(scope: Scope) -> str | None:
    """The token a request carries: the ``Authorization: Bearer`` header, else the ``token`` query parameter."""
    for name, value in scope.get("headers", ()):
        if name == b"authorization":
            scheme, _, credentials = value.decode("latin-1").partition(" ")
            if scheme.lower() == "bearer" and credentials.strip():
                return credentials.strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    values = query.get("token")
    return values[0] if values else None


def is_protected(path: str) -> bool:
    """Whether ``path`` needs the token (the API and the websocket)."""
    return path in ("/api", "/ws") or path.startswith(("/api/", "/ws/"))


class TokenMiddleware:
    """Refuse every protected request whose token is missing or wrong, before the app sees it."""

    def __init__(self, app: ASGIApp, token: str) -> None:
        self.app = app
        self.token = token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket") or not is_protected(scope.get("path", "")):
            await self.app(scope, receive, send)
            return
        if token_matches(request_token(scope), self.token):
            await self.app(scope, receive, send)
            return
        if kind == "http":
            await _refuse_http(send)
        else:
            await _refuse_websocket(receive, send)


UNAUTHORIZED_DETAIL = "missing or wrong token: send 'Authorization: Bearer <token>' or add ?token=<token> to the URL"


async def _refuse_http(send: Send) -> None:
    body = json.dumps({"detail": UNAUTHORIZED_DETAIL}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 401,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"www-authenticate", b'Bearer realm="llmhrc"'),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


async def _refuse_websocket(receive: Receive, send: Send) -> None:
    """Accept, then close at once with 4401, so that a browser sees why (a refused handshake reads as 1006)."""
    message = await receive()
    if message["type"] != "websocket.connect":
        return
    await send({"type": "websocket.accept"})
    await send({"type": "websocket.close", "code": WS_CLOSE_UNAUTHORIZED, "reason": "missing or wrong token"})
