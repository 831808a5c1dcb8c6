"""The supervisor's guard: one shared token, checked before any request reaches the robot.

Every ``/api/*`` request and the ``/ws`` websocket must carry the token as
``Authorization: Bearer <token>``. Only where a browser cannot send a header may it come as
``?token=<token>``: the websocket and the ``<img>`` routes (:data:`QUERY_TOKEN_PATHS`), so a URL that
leaks grants no control. The check is an ASGI middleware, so a refused request never has its body
read: HTTP 401, or websocket close code 4401.

Beyond the token:

* **Host allow-list.** A request whose ``Host`` is not a name this server answers to (the localhost
  names, the ``--host`` address, this machine's name, ``--allow-host``) is refused with 421: a web
  page that rebinds its DNS name to 127.0.0.1 cannot reach the API.
* **Same origin.** A websocket handshake, and every request that changes state (not GET/HEAD/OPTIONS),
  that a browser sends from another page (its ``Origin`` differs from this server's, or
  ``Sec-Fetch-Site`` says ``cross-site``) is refused with 403 (close code 4403).
* **Failed attempts slowed per client.** After :data:`FREE_FAILURES` refused tokens within
  :data:`FAILURE_WINDOW_S`, each further refusal from that address waits longer (up to
  :data:`MAX_DELAY_S`); past :data:`LOCKOUT_FAILURES` the client gets 429 until the window passes.

The page itself, its static files and the OpenAPI docs load without the token (they hold nothing
secret); the docs are still host-checked.
"""

from __future__ import annotations

import asyncio
import json
import os
import secrets
import socket
import string
import time
from collections import deque
from collections.abc import Awaitable, Callable, Iterable, MutableMapping
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from llmhrc.core.config import config_path, setting

ENV_VAR = "LLMHRC_TOKEN"
MIN_TOKEN_LENGTH = 16
MAX_TOKEN_LENGTH = 256
TOKEN_CHARACTERS = frozenset(string.ascii_letters + string.digits + string.punctuation)
WS_CLOSE_UNAUTHORIZED = 4401
WS_CLOSE_FORBIDDEN = 4403
# where a browser cannot send a header: a websocket URL and <img> sources
QUERY_TOKEN_PATHS = ("/ws", "/api/camera.jpg")
QUERY_TOKEN_SUFFIXES = ("/plot.png",)  # /api/skills/{name}/plot.png
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
LOCAL_HOSTS = ("localhost", "127.0.0.1", "::1")
FREE_FAILURES = 5
LOCKOUT_FAILURES = 50
FAILURE_WINDOW_S = 60.0
MAX_DELAY_S = 2.0

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


class TokenError(ValueError):
    """A token that may not guard the supervisor (too short, or not plain printable characters)."""


def check_token(token: str, source: str = "the token") -> str:
    """``token`` if it is usable: 16 to 256 printable ASCII characters, no white space."""
    if len(token) < MIN_TOKEN_LENGTH:
        raise TokenError(
            f"{source} must be at least {MIN_TOKEN_LENGTH} characters long; got {len(token)}: leave it out and "
            "llmhrc makes a random one"
        )
    if len(token) > MAX_TOKEN_LENGTH:
        raise TokenError(f"{source} may be at most {MAX_TOKEN_LENGTH} characters long; got {len(token)}")
    if not set(token) <= TOKEN_CHARACTERS:
        raise TokenError(f"{source} may hold only printable ASCII characters, without spaces or other white space")
    return token


def read_token_file(path: Path) -> str:
    """The token kept in ``path`` (one line; a trailing newline is ignored)."""
    try:
        text = path.expanduser().read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise TokenError(f"cannot read the token file {path}: {getattr(e, 'strerror', None) or e}") from None
    return check_token(text.rstrip("\r\n"), f"the token in {path}")


def resolve_token(token: str | None = None, token_file: Path | None = None) -> str:
    """``token`` if given, else the one in ``token_file``, else ``LLMHRC_TOKEN``, else ``[ui] token`` of the
    config file, else a fresh random one."""
    if token is not None:
        return check_token(token, "--token")
    if token_file is not None:
        return read_token_file(token_file)
    env = os.environ.get(ENV_VAR)
    if env is not None:
        return check_token(env, ENV_VAR)
    configured = setting("ui", "token")
    if configured is not None:
        return check_token(str(configured), f"[ui] token in {config_path()}")
    return secrets.token_urlsafe(24)


def token_matches(given: str | None, expected: str) -> bool:
    """Whether ``given`` is the token, compared in constant time."""
    if not given:
        return False
    return secrets.compare_digest(given.encode("utf-8", "replace"), expected.encode("utf-8"))


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return bytes(value).decode("latin-1")
    return None


def query_token_allowed(path: str) -> bool:
    """Whether a request to ``path`` may carry the token in its URL (it cannot send a header)."""
    return path in QUERY_TOKEN_PATHS or (path.startswith("/api/skills/") and path.endswith(QUERY_TOKEN_SUFFIXES))


def request_token(scope: Scope) -> str | None:
    """The token a request carries: the ``Authorization: Bearer`` header, else ``?token=`` where that is allowed."""
    value = _header(scope, b"authorization")
    if value is not None:
        scheme, _, credentials = value.partition(" ")
        if scheme.lower() == "bearer" and credentials.strip():
            return credentials.strip()
    if not query_token_allowed(scope.get("path", "")):
        return None
    query = parse_qs(bytes(scope.get("query_string", b"")).decode("latin-1"))
    values = query.get("token")
    return values[0] if values else None


def is_protected(path: str) -> bool:
    """Whether ``path`` needs the token (the API and the websocket)."""
    return path in ("/api", "/ws") or path.startswith(("/api/", "/ws/"))


def allowed_hosts(host: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """The host names a server listening on ``host`` answers to (lower case, no port, IPv6 unbracketed)."""
    names = set(LOCAL_HOSTS) | {h.strip().lower().strip("[]") for h in extra if h.strip()}
    if host not in ("0.0.0.0", "::", ""):
        names.add(host.lower().strip("[]"))
    else:  # every interface: this machine's own names too
        name = socket.gethostname().lower()
        names |= {name, socket.getfqdn(name).lower()}
    return frozenset(names)


def _host_name(host_header: str) -> str:
    """``example.com:8765`` → ``example.com``; ``[::1]:8765`` → ``::1``."""
    value = host_header.strip().lower()
    if value.startswith("["):
        return value[1 : value.find("]")] if "]" in value else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def _same_origin(scope: Scope) -> bool:
    """Whether the request comes from this server's own pages (or from no browser page at all)."""
    site = _header(scope, b"sec-fetch-site")
    if site is not None and site.lower() == "cross-site":
        return False
    origin = _header(scope, b"origin")
    if origin is None:
        return True  # not sent by a browser on another page (curl, Python, the page's own GETs)
    host = _header(scope, b"host") or ""
    parts = urlsplit(origin)
    return bool(parts.scheme in ("http", "https") and parts.netloc.lower() == host.strip().lower())


class _Failures:
    """Refused tokens per client address within a sliding window."""

    def __init__(self) -> None:
        self._by_client: dict[str, deque[float]] = {}

    def count(self, client: str, now: float) -> int:
        times = self._by_client.get(client)
        if not times:
            return 0
        while times and now - times[0] > FAILURE_WINDOW_S:
            times.popleft()
        if not times:
            del self._by_client[client]
            return 0
        return len(times)

    def add(self, client: str, now: float) -> int:
        if len(self._by_client) > 10_000:  # a flood of addresses: forget the oldest rather than grow
            self._by_client.pop(next(iter(self._by_client)))
        times = self._by_client.setdefault(client, deque(maxlen=LOCKOUT_FAILURES + 1))
        times.append(now)
        return self.count(client, now)

    def clear(self, client: str) -> None:
        self._by_client.pop(client, None)


class TokenMiddleware:
    """Refuse every protected request whose host, origin or token is wrong, before the app sees it."""

    def __init__(self, app: ASGIApp, token: str, hosts: Iterable[str] = LOCAL_HOSTS) -> None:
        self.app = app
        self.token = token
        self.hosts = frozenset(h.lower() for h in hosts)
        self.failures = _Failures()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        if _host_name(_header(scope, b"host") or "") not in self.hosts:
            await _refuse(kind, receive, send, 421, WS_CLOSE_FORBIDDEN, HOST_DETAIL)
            return
        path = scope.get("path", "")
        if not is_protected(path):
            await self.app(scope, receive, send)
            return
        changes_state = kind == "websocket" or scope.get("method", "GET") not in SAFE_METHODS
        if changes_state and not _same_origin(scope):
            await _refuse(kind, receive, send, 403, WS_CLOSE_FORBIDDEN, ORIGIN_DETAIL)
            return
        client = (scope.get("client") or ("?", 0))[0]
        now = time.monotonic()
        if self.failures.count(client, now) >= LOCKOUT_FAILURES:
            await _refuse(kind, receive, send, 429, WS_CLOSE_UNAUTHORIZED, LOCKED_DETAIL)
            return
        if token_matches(request_token(scope), self.token):
            self.failures.clear(client)
            await self.app(scope, receive, send)
            return
        failed = self.failures.add(client, now)
        if failed > FREE_FAILURES:
            await asyncio.sleep(min(MAX_DELAY_S, 0.1 * 2 ** (failed - FREE_FAILURES - 1)))
        await _refuse(kind, receive, send, 401, WS_CLOSE_UNAUTHORIZED, UNAUTHORIZED_DETAIL)


UNAUTHORIZED_DETAIL = (
    "missing or wrong token: send 'Authorization: Bearer <token>' (a websocket or an image URL may add "
    "?token=<token> instead)"
)
HOST_DETAIL = (
    "this server does not answer to that Host name: open it by the address `llmhrc serve` printed, or start it "
    "with --allow-host NAME"
)
ORIGIN_DETAIL = "refused: the request came from another site's page; use the supervisor's own page"
LOCKED_DETAIL = "too many wrong tokens from this address: wait a minute, then use the right one"


async def send_http_error(send: Send, status: int, detail: str, headers: Iterable[tuple[bytes, bytes]] = ()) -> None:
    """Answer an HTTP request with ``{"detail": detail}`` and ``status``, straight from an ASGI middleware."""
    body = json.dumps({"detail": detail}).encode()
    head = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *headers]
    await send({"type": "http.response.start", "status": status, "headers": head})
    await send({"type": "http.response.body", "body": body})


async def _refuse(kind: str, receive: Receive, send: Send, status: int, ws_code: int, detail: str) -> None:
    if kind == "http":
        extra = {401: [(b"www-authenticate", b'Bearer realm="llmhrc"')],
                 429: [(b"retry-after", str(int(FAILURE_WINDOW_S)).encode())]}  # fmt: skip
        await send_http_error(send, status, detail, extra.get(status, ()))
        return
    # accept, then close at once with the code, so that a browser sees why (a refused handshake reads as 1006)
    message = await receive()
    if message["type"] != "websocket.connect":
        return
    await send({"type": "websocket.accept"})
    await send({"type": "websocket.close", "code": ws_code, "reason": detail[:120]})
