"""The web supervisor: one page, a JSON control API and an event websocket over a ``Session``.

``create_app(session, token)`` builds the FastAPI app; ``llmhrc serve`` runs it with uvicorn. The
page (``/``) shows the chat, the plan tree with live status, the head camera, the run controls,
the teaching panel and the DMP library. Every ``/api/*`` call and the ``/ws`` websocket need the
token (see :mod:`llmhrc.ui.auth`, which also checks the Host and the Origin). The head camera is a
plain ``<img>`` that the page reloads from ``GET /api/camera.jpg?token=…`` a few times a second,
each request issued when the last frame has arrived, so a slow link never queues frames.

Whatever a client sends, the server answers with a 4xx that says what was wrong and never echoes
more than :data:`MAX_ECHO` characters of it: bodies over :data:`MAX_BODY_BYTES` are refused unread
(413), validation errors carry no copy of the input, replies are ASCII-escaped JSON (so a lone
surrogate cannot break their encoding), and every websocket frame is parsed inside a guard that
answers an error and keeps the connection (and a demonstration) going.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hashlib
import json
import logging
import shutil
import tempfile
import threading
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any, Literal, Protocol

from fastapi import APIRouter, Depends, FastAPI, Request, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.security import HTTPBearer
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, field_validator
from starlette.concurrency import run_in_threadpool

from llmhrc.core.errors import LlmhrcError
from llmhrc.core.jsonsafe import JSONInputError
from llmhrc.core.jsonsafe import loads as json_loads
from llmhrc.core.text import MAX_COMMAND_LENGTH, command_text
from llmhrc.runtime.events import Event, EventBus
from llmhrc.runtime.session_views import SessionStatus
from llmhrc.runtime.stereo_view import StereoView
from llmhrc.ui.auth import LOCAL_HOSTS, TokenMiddleware, send_http_error

STATIC = Path(__file__).parent / "static"
PAGE_HEADERS = {
    # nothing from outside: the page runs offline, and a token in the URL never leaks in a Referer
    "Content-Security-Policy": (
        "default-src 'self'; img-src 'self' data: blob:; connect-src 'self'; style-src 'self'; "
        "script-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
    ),
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-cache",
    "X-Content-Type-Options": "nosniff",
}
DOCS_HEADERS = {
    # Swagger UI from the package's own files; its styles set inline, so style-src allows that, scripts not
    "Content-Security-Policy": (
        "default-src 'self'; img-src 'self' data:; connect-src 'self'; style-src 'self' 'unsafe-inline'; "
        "script-src 'self'; object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    ),
    "Referrer-Policy": "no-referrer",
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Cache-Control": "no-cache",
}
NO_STORE = {"Cache-Control": "no-store"}
log = logging.getLogger("llmhrc.ui")
WS_QUEUE_LIMIT = 10_000  # events waiting for one websocket client
MAX_BODY_BYTES = 64 * 1024  # of one request; the largest real one (a plan edit) is well under 1 kB
MAX_WS_MESSAGE_BYTES = 16 * 1024
MAX_ECHO = 200  # characters of a client's input that an error may quote
MAX_ERRORS = 10  # validation errors reported per request


class SupervisedSession(Protocol):
    """What the supervisor needs of a session (``llmhrc.runtime.session.Session`` has it all)."""

    bus: EventBus

    def submit(self, command: str) -> None: ...
    def answer(self, choice: str) -> None: ...
    def approve(self) -> None: ...
    def approve_anyway(self) -> None: ...
    def skip(self) -> None: ...
    def edit_plan(self, kind: str, subtask: int, call: int | None, new: str | None) -> dict[str, Any]: ...
    def pause(self) -> None: ...
    def resume(self) -> None: ...
    def stop(self) -> None: ...
    def estop(self) -> None: ...
    def reset(self) -> None: ...
    def teach_start(self, subtask: int | None, demonstrator: str) -> None: ...
    def teleop(self, message: str | dict[str, Any]) -> None: ...
    def teleop_lost(self, why: str = ...) -> None: ...
    def vr(self, message: str | dict[str, Any]) -> dict[str, Any]: ...
    def teach_stop(self) -> dict[str, Any]: ...
    def teach_save(self, names: dict[str, str] | None = None, replace: bool = False) -> dict[str, Any]: ...
    def teach_discard(self) -> None: ...
    def status(self) -> SessionStatus: ...
    def camera_jpeg(self) -> bytes | None: ...
    def taught_skills(self) -> list[Any]: ...

    @property
    def stereo(self) -> StereoView: ...


# --- request bodies -------------------------------------------------------------------------------


class CommandRequest(BaseModel):
    """A natural-language command for the robot."""

    command: str = Field(min_length=1, max_length=MAX_COMMAND_LENGTH, examples=["warm up the apple"])

    @field_validator("command")
    @classmethod
    def _plain_text(cls, value: str) -> str:
        return command_text(value)


class AnswerRequest(BaseModel):
    """The answer to the planner's question: one of its choices."""

    choice: str = Field(min_length=1, max_length=200, examples=["cup2"])


class PlanEditRequest(BaseModel):
    """One edit of the plan under review (the paper's Replace / Delete, Fig. 5).

    ``replace`` swaps motion call ``call`` of sub-task ``subtask`` for ``new``; ``delete`` removes that call;
    ``insert`` puts ``new`` before call ``call`` (null: at the end). Indices start at 0.
    """

    kind: Literal["replace", "delete", "insert"] = Field(examples=["replace"])
    subtask: int = Field(ge=0, examples=[0])
    call: int | None = Field(default=None, ge=0, examples=[1])
    new: str | None = Field(default=None, max_length=500, examples=["dmp_publish(open_oven_handle)"])


class TeachStartRequest(BaseModel):
    """Start teaching: the robot is driven by a person (``browser``) or by the scripted demonstrator."""

    subtask: int | None = Field(default=None, ge=0, description="the sub-task to teach; null: the one that needs help")
    demonstrator: Literal["browser", "scripted"] = "browser"


class TeleopRequest(BaseModel):
    """One teleoperation message (``llmhrc.teleop.devices.parse_message`` checks ranges).

    Velocities are in the robot's base frame unless ``frame`` is ``world``; they hold until the next
    message, and the hand stops when none has come for half a second.
    """

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"vx": 0.05, "wz": 0.2}]})

    vx: float = Field(default=0.0, description="m/s, forward")
    vy: float = Field(default=0.0, description="m/s, left")
    vz: float = Field(default=0.0, description="m/s, up")
    wx: float = Field(default=0.0, description="rad/s, roll")
    wy: float = Field(default=0.0, description="rad/s, pitch")
    wz: float = Field(default=0.0, description="rad/s, yaw")
    gripper: Literal["open", "close", "close_low"] | float | None = Field(
        default=None, description="open, close, close_low, a width in metres, or null: no change"
    )
    mark: bool = Field(default=False, description="a segment boundary of the demonstration")
    done: bool = Field(default=False, description="the demonstration is finished")
    frame: Literal["base", "world"] = "base"


class TeachSaveRequest(BaseModel):
    """Save the proposed skills, optionally renamed: ``{"suggested_name": "chosen_name"}``.

    A chosen name that another skill of the library already has is refused (409) unless ``replace``.
    """

    names: dict[str, str] | None = Field(
        default=None, max_length=16, examples=[{"open_oven_handle": "open_oven_handle"}]
    )
    replace: bool = Field(default=False, description="overwrite library skills that already have a chosen name")


# --- errors ---------------------------------------------------------------------------------------


@functools.cache
def _bad_request_errors() -> tuple[type[Exception], ...]:
    """Errors that mean "this request can never work as sent" (the rest of LlmhrcError: "not now")."""
    from llmhrc.runtime.session import PlanEditError  # imported late: it brings in the simulator

    return (ValueError, PlanEditError)


def _error_status(exc: Exception) -> int:
    """404 for an unknown skill; 400 for a bad edit or a bad teleop message (ValueErrors); 409 for a request
    that the session's state refuses now (``SessionError``: approve with no plan, pause when not running)."""
    if isinstance(exc, KeyError) and isinstance(exc, LlmhrcError):
        return 404
    if isinstance(exc, _bad_request_errors()):
        return 400
    return 409


def _message(exc: Exception) -> str:
    text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
    return str(text) or type(exc).__name__


class SafeJSONResponse(JSONResponse):
    """JSON with every non-ASCII character escaped: text from a client (a lone surrogate) cannot break it."""

    def render(self, content: Any) -> bytes:
        return json.dumps(content, ensure_ascii=True, allow_nan=False, separators=(",", ":"), default=str).encode()


async def _session_error(request: Request, exc: Exception) -> JSONResponse:
    return SafeJSONResponse({"detail": _message(exc)}, status_code=_error_status(exc))


def _clip(text: str, limit: int = MAX_ECHO) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    """422 that says where and what, never a copy of the input (10 MB in must not be 10 MB out)."""
    errors = exc.errors() if isinstance(exc, RequestValidationError) else []
    detail = [
        {
            "loc": [str(part)[:60] for part in e.get("loc", ())][:8],
            "msg": _clip(str(e.get("msg", ""))),
            "type": str(e.get("type", ""))[:60],
        }
        for e in errors[:MAX_ERRORS]
    ]
    if len(errors) > MAX_ERRORS:
        detail.append({"loc": [], "msg": f"and {len(errors) - MAX_ERRORS} more errors", "type": "truncated"})
    return SafeJSONResponse({"detail": detail}, status_code=422)


async def _unexpected_error(request: Request, exc: Exception) -> JSONResponse:
    """A bug must still answer in JSON, without a traceback or the input (the server logs it)."""
    log.exception("unexpected error in %s %s", request.method, request.url.path)
    return SafeJSONResponse(
        {"detail": f"internal error ({type(exc).__name__}); the server log has the details"}, status_code=500
    )


class BodyLimitMiddleware:
    """Refuse a request body over ``limit`` bytes with 413, declared or streamed, before the app reads it."""

    def __init__(self, app: Any, limit: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = next((v for k, v in scope.get("headers", ()) if k == b"content-length"), None)
        if declared is not None and (not declared.isdigit() or int(declared) > self.limit):
            await self._refuse(send)
            return
        seen = 0
        too_big = False

        async def counted() -> Any:
            nonlocal seen, too_big
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    too_big = True
                    return {"type": "http.disconnect"}
            return message

        started = False

        async def tracked(message: Any) -> None:
            nonlocal started
            if too_big and not started:
                return  # the app saw a disconnect; the 413 goes out instead
            started = started or message["type"] == "http.response.start"
            await send(message)

        await self.app(scope, counted, tracked)
        if too_big and not started:
            await self._refuse(send)

    async def _refuse(self, send: Any) -> None:
        await send_http_error(send, 413, f"the request body is larger than {self.limit} bytes")


# --- the app --------------------------------------------------------------------------------------


NO_TELEMETRY = {"tracing": False, "metrics": False, "logs": False, "operation_spans": False, "auto_configure": False}


def create_app(session: SupervisedSession, token: str, *, hosts: Any = LOCAL_HOSTS) -> FastAPI:
    """The supervisor for ``session``; every API call and the websocket need ``token``.

    ``hosts``: the Host names it answers to (``llmhrc.ui.auth.allowed_hosts`` makes them for an address).
    """
    plots = _PlotCache()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        yield
        plots.close()

    app = FastAPI(
        # no OpenTelemetry spans, metrics or exporters, whatever the environment says: nothing leaves the machine
        telemetry=NO_TELEMETRY,
        title="llmhrc supervisor",
        version=_version(),
        summary="Command, watch and teach the robot: the JSON API behind the web page.",
        description=(
            "Every `/api/*` call needs the token: `Authorization: Bearer <token>` (the Authorize button). Only "
            "the image routes (`/api/camera.jpg`, `/api/skills/{name}/plot.png`) and the websocket also take "
            "`?token=<token>` in the URL. Events stream over the websocket `/ws?token=<token>`: first the "
            "bus history, then live, one JSON object per message (`Event.to_dict()`); send "
            '`{"type": "teleop", "vx": 0.05, ...}` over it to drive the robot while teaching. Requests that '
            "change state must come from this server's own page (or from no browser page at all)."
        ),
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
        default_response_class=SafeJSONResponse,
    )
    app.add_middleware(TokenMiddleware, token=token, hosts=hosts)
    app.add_middleware(BodyLimitMiddleware)  # outermost: an oversized body is refused before anything else
    app.add_exception_handler(LlmhrcError, _session_error)
    app.add_exception_handler(ValueError, _session_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(Exception, _unexpected_error)
    app.include_router(_api(session, plots))
    _add_page(app)
    _add_docs(app)
    _add_websocket(app, session)
    return app


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("llmhrc")
    except PackageNotFoundError:
        return "0"


def _api(session: SupervisedSession, plots: _PlotCache) -> APIRouter:
    # the scheme only documents the header in /docs; TokenMiddleware has checked it before any route runs
    api = APIRouter(prefix="/api", dependencies=[Depends(HTTPBearer(auto_error=False))])

    @api.post("/command", tags=["run"])
    def command(body: CommandRequest) -> dict[str, Any]:
        """Give the robot a command: perceive and plan in the background; a question or the plan comes as an event."""
        session.submit(body.command)
        return session.status().to_json()

    @api.post("/answer", tags=["run"])
    def answer(body: AnswerRequest) -> dict[str, Any]:
        """Answer the planner's question with one of its choices."""
        session.answer(body.choice)
        return session.status().to_json()

    @api.post("/approve", tags=["run"])
    def approve() -> dict[str, Any]:
        """Run the plan under review; after a failed step, run it again from that step (retry)."""
        session.approve()
        return session.status().to_json()

    @api.post("/approve_anyway", tags=["run"])
    def approve_anyway() -> dict[str, Any]:
        """Run a sub-task that the feasibility check doubts with the basic library all the same."""
        session.approve_anyway()
        return session.status().to_json()

    @api.post("/skip", tags=["run"])
    def skip() -> dict[str, Any]:
        """Go on after the failed step, leaving it undone."""
        session.skip()
        return session.status().to_json()

    for verb, summary, doc in (
        ("pause", "Pause", "Pause the run (or a demonstration): the robot holds where it is, mid-motion included."),
        ("resume", "Resume", "Resume a paused run or demonstration."),
        ("stop", "Stop", "Controlled stop: the run ends and the robot holds; a new command may follow."),
        ("estop", "Emergency stop", "Emergency stop: actuation is cut at once; every motion is refused until reset."),
        ("reset", "Reset", "Clear a stop or an e-stop, so that the robot may move again."),
    ):
        api.add_api_route(
            f"/{verb}", _control(session, verb), methods=["POST"], tags=["control"], summary=summary, description=doc
        )

    @api.get("/plan", tags=["plan"])
    def plan() -> dict[str, Any]:
        """The current plan with each sub-task's and call's status (pending, running, ok, failed)."""
        st = session.status().to_json()
        return {"state": st["state"], "plan": st["plan"]}

    @api.post("/plan", tags=["plan"])
    def edit_plan(body: PlanEditRequest) -> dict[str, Any]:
        """Replace or delete a step of the plan; returns the edited plan. A bad edit is a 400 that says why."""
        return session.edit_plan(body.kind, body.subtask, body.call, body.new)

    @api.post("/teach/start", tags=["teach"])
    def teach_start(body: TeachStartRequest | None = None) -> dict[str, Any]:
        """Start recording a demonstration of a sub-task."""
        body = body or TeachStartRequest()
        session.teach_start(body.subtask, body.demonstrator)
        return session.status().to_json()

    @api.post("/teach/teleop", tags=["teach"])
    def teach_teleop(body: TeleopRequest) -> dict[str, str]:
        """One teleoperation message, for clients without a websocket."""
        session.teleop(body.model_dump(exclude_unset=True))
        return {"detail": "ok"}

    @api.post("/teach/stop", tags=["teach"])
    def teach_stop() -> dict[str, Any]:
        """Stop recording; returns the proposal (suggested skill names, segments) to save or discard."""
        return session.teach_stop()

    @api.post("/teach/save", tags=["teach"])
    def teach_save(body: TeachSaveRequest | None = None) -> dict[str, Any]:
        """Save the proposed skills in the DMP library (optionally renamed) and update the sub-task's sequence.

        Every name is checked before anything is written: a bad name is 400, two segments of one name or a
        name another skill already has (without ``replace``) 409; the demonstration is kept either way.
        """
        body = body or TeachSaveRequest()
        return session.teach_save(body.names, body.replace)

    @api.post("/teach/discard", tags=["teach"])
    def teach_discard() -> dict[str, Any]:
        """Throw the demonstration away."""
        session.teach_discard()
        return session.status().to_json()

    @api.get("/status", tags=["run"])
    def status() -> dict[str, Any]:
        """The session's state, command, plan, question, help request and teaching proposal."""
        return session.status().to_json()

    @api.get("/skills", tags=["skills"])
    def skills() -> list[dict[str, Any]]:
        """The DMP library's skills: name, target, description, effects, created, the sub-task's sequence."""
        return [_skill_summary(s) for s in _library_skills(session)]

    @api.get(
        "/skills/{name}/plot.png",
        tags=["skills"],
        response_class=FileResponse,
        responses={200: {"content": {"image/png": {}}}, 404: {"description": "no such skill"}},
    )
    def skill_plot(name: str) -> FileResponse:
        """The skill's demonstration against its DMP rollout (x, y, z, gripper over time)."""
        skill = _library_skill(session, name)
        return FileResponse(plots.path_for(skill), media_type="image/png", headers=NO_STORE)

    @api.get(
        "/camera.jpg",
        tags=["run"],
        response_class=Response,
        responses={200: {"content": {"image/jpeg": {}}}, 204: {"description": "no frame yet"}},
    )
    def camera() -> Response:
        """The latest head-camera frame with the detections drawn (204 before the first frame)."""
        jpeg = session.camera_jpeg()
        if jpeg is None:
            return Response(status_code=204, headers=NO_STORE)
        return Response(jpeg, media_type="image/jpeg", headers=NO_STORE)

    @api.get(
        "/stereo.jpg",
        tags=["teach"],
        response_class=Response,
        responses={200: {"content": {"image/jpeg": {}}}, 204: {"description": "no frame yet"}},
    )
    def stereo() -> Response:
        """The robot's eyes for VR: left | right side by side (the head camera twice on a robot without a
        stereo pair). The pair renders only while a headset sends VR messages; ``X-Frame`` numbers it."""
        out = session.stereo.jpeg()
        if out is None:
            return Response(status_code=204, headers=NO_STORE)
        headers = {**NO_STORE, "X-Frame": str(out[0]), "X-Stereo": "1" if session.stereo.stereo else "0"}
        return Response(out[1], media_type="image/jpeg", headers=headers)

    return api


def _control(session: SupervisedSession, verb: str) -> Callable[[], Any]:
    async def control() -> dict[str, Any]:
        # on the event loop, not in the thread pool: a stop must not queue behind slow requests
        getattr(session, verb)()
        return (await run_in_threadpool(session.status)).to_json()

    control.__name__ = verb
    return control


# --- the skills of the library ----------------------------------------------------------------------


def _library_skills(session: SupervisedSession) -> list[Any]:
    return session.taught_skills()  # the session's snapshot: no file is opened, no DMP decoded again


def _library_skill(session: SupervisedSession, name: str) -> Any:
    from llmhrc.skills.dmp_library import UnknownSkillError

    skills = _library_skills(session)
    for skill in skills:
        if skill.name == name:
            return skill
    raise UnknownSkillError(name, [s.name for s in skills], getattr(getattr(session, "library", None), "path", ""))


def _skill_summary(skill: Any) -> dict[str, Any]:
    return {
        "name": skill.name,
        "target": skill.target,
        "description": skill.description,
        "effects": [str(p) for p in skill.effects],
        "grasps": skill.grasps,
        "created": skill.created,
        "subtask": skill.subtask,
        "sequence": list(skill.sequence),
        "samples": skill.samples,
        "duration_s": round(float(skill.demo.times[-1] - skill.demo.times[0]), 3),
    }


class _PlotCache:
    """PNG plots of skills, drawn once per taught version (name + creation time) into a private folder."""

    def __init__(self) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="llmhrc-ui-plots-"))
        self._lock = threading.Lock()

    def path_for(self, skill: Any) -> Path:
        from llmhrc.skills.plot import plot_skill

        key = hashlib.sha256(f"{skill.name}\0{skill.created}\0{skill.samples}".encode()).hexdigest()[:16]
        dest = self.folder / f"{skill.name}-{key}.png"
        with self._lock:
            if not dest.is_file():
                tmp = dest.with_suffix(".tmp.png")
                plot_skill(skill, tmp)
                tmp.replace(dest)
        return dest

    def close(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


# --- the page, the docs and the websocket -----------------------------------------------------------


def _add_page(app: FastAPI) -> None:
    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html", headers=PAGE_HEADERS)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")


def _add_docs(app: FastAPI) -> None:
    """Swagger UI at /docs from the ``swagger-ui-bundle-v2`` package's files (offline), under a strict CSP."""
    from swagger_ui_bundle import swagger_ui_path  # type: ignore[import-not-found]

    app.mount("/docs-assets", StaticFiles(directory=str(swagger_ui_path)), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def docs() -> FileResponse:
        return FileResponse(STATIC / "docs.html", media_type="text/html", headers=DOCS_HEADERS)


def _add_websocket(app: FastAPI, session: SupervisedSession) -> None:
    @app.websocket("/ws")
    async def events(ws: WebSocket) -> None:
        """The bus history, then every event live; ``{"type": "teleop", ...}`` messages drive the robot.

        A connection that drove the robot and then drops ends the demonstration (``teleop_lost``): the hand
        stops and nothing is saved.
        """
        await ws.accept()
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[Event] = asyncio.Queue()

        def put(ev: Event) -> None:
            if queue.qsize() < WS_QUEUE_LIMIT:  # a client that stopped reading misses events; the robot never waits
                queue.put_nowait(ev)

        def on_event(ev: Event) -> None:  # on the producer's thread
            loop.call_soon_threadsafe(put, ev)

        unsubscribe = session.bus.subscribe(on_event)
        sender = asyncio.create_task(_send_events(ws, session.bus.history(), queue))
        drove = False
        try:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    break
                reply, teleop = await _guarded(session, message)
                drove |= teleop
                if reply is not None:
                    await ws.send_text(json.dumps(reply))
        except (RuntimeError, OSError):  # the connection went away mid-send
            pass
        finally:
            unsubscribe()
            if drove:  # called right here, not awaited: the task may be being cancelled (a server shutdown)
                with contextlib.suppress(LlmhrcError):
                    session.teleop_lost("the browser that was teleoperating disconnected")
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender


async def _send_events(ws: WebSocket, history: list[Event], queue: asyncio.Queue[Event]) -> None:
    # subscribed before the history was read: the queue may repeat its last events, which are skipped
    seen = {id(ev) for ev in history}
    for ev in history:
        await ws.send_text(_event_json(ev))
    while True:
        ev = await queue.get()
        if id(ev) in seen:
            seen.discard(id(ev))
            continue
        await ws.send_text(_event_json(ev))


def _event_json(ev: Event) -> str:
    return json.dumps(ev.to_dict(), default=str)


async def _guarded(session: SupervisedSession, message: Any) -> tuple[dict[str, Any] | None, bool]:
    """One frame, whatever it holds: the reply (an error for anything malformed) and whether it drove the robot.

    Nothing a client sends ends the connection or a demonstration: a bad frame gets an error reply.
    """
    text = message.get("text")
    if text is None:
        return _ws_error('send text frames of JSON, e.g. {"type": "ping"}; binary frames are not read'), False
    if len(text) > MAX_WS_MESSAGE_BYTES:
        return _ws_error(f"a websocket message may be at most {MAX_WS_MESSAGE_BYTES} characters"), False
    try:
        return await _handle_message(session, text)
    except Exception as e:  # a bug must not end the connection (and the demonstration with it)
        log.exception("websocket message failed")
        return _ws_error(f"the message could not be handled ({type(e).__name__}); it was ignored"), False


async def _handle_message(session: SupervisedSession, text: str) -> tuple[dict[str, Any] | None, bool]:
    """Act on one message from the page; returns the reply for it (or None) and whether it drove the robot."""
    try:
        data = json_loads(text, what="the message", max_depth=4)
    except JSONInputError as e:
        return _ws_error(f'{_clip(str(e))}; send JSON, e.g. {{"type": "teleop", "vx": 0.05}}'), False
    if not isinstance(data, dict) or "type" not in data:
        return _ws_error('a websocket message must be an object with a "type" (teleop or ping)'), False
    kind = data.pop("type")
    if kind == "ping":
        return {"kind": "pong"}, False
    if kind == "vr":
        try:
            out = await run_in_threadpool(session.vr, data)
        except (LlmhrcError, ValueError) as e:
            log.info("refused a VR message: %s", _clip(_message(e)))
            return _ws_error(_clip(_message(e))), False
        return None, bool(out["driving"])
    if kind != "teleop":
        return _ws_error(f"unknown websocket message type {_clip(repr(kind), 60)}; use teleop, vr or ping"), False
    try:
        await run_in_threadpool(session.teleop, data)
    except (LlmhrcError, ValueError) as e:
        return _ws_error(_clip(_message(e))), False
    return None, True


def _ws_error(detail: str) -> dict[str, Any]:
    return {"kind": "error", "detail": detail}
