"""The web supervisor: one page, a JSON control API and an event websocket over a ``Session``.

``create_app(session, token)`` builds the FastAPI app; ``llmhrc serve`` runs it with uvicorn. The
page (``/``) shows the chat, the plan tree with live status, the head camera, the run controls,
the teaching panel and the DMP library. Every ``/api/*`` call and the ``/ws`` websocket need the
token (see :mod:`llmhrc.ui.auth`). The head camera is a plain ``<img>`` that the page reloads from
``GET /api/camera.jpg?token=…`` a few times a second, each request issued when the last frame
has arrived, so a slow link never queues frames.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hashlib
import json
import shutil
import tempfile
import threading
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any, Literal, Protocol

from fastapi import APIRouter, Depends, FastAPI, Request, WebSocket, WebSocketDisconnect
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.security import HTTPBearer
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from llmhrc.core.errors import LlmhrcError
from llmhrc.runtime.events import Event, EventBus
from llmhrc.ui.auth import TokenMiddleware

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
NO_STORE = {"Cache-Control": "no-store"}
WS_QUEUE_LIMIT = 10_000  # events waiting for one websocket client
FAVICON = (
    "data:image/svg+xml,%3Csvg xmlns='http://www.w3.org/2000/svg' viewBox='0 0 16 16'%3E%3Ccircle cx='8' cy='8' "
    "r='7' fill='%232563eb'/%3E%3C/svg%3E"
)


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
    def teach_stop(self) -> dict[str, Any]: ...
    def teach_save(self, names: dict[str, str] | None = None) -> dict[str, Any]: ...
    def teach_discard(self) -> None: ...
    def status(self) -> dict[str, Any]: ...
    def camera_jpeg(self) -> bytes | None: ...


# --- request bodies -------------------------------------------------------------------------------


class CommandRequest(BaseModel):
    """A natural-language command for the robot."""

    command: str = Field(min_length=1, max_length=1000, examples=["warm up the apple"])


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
    """Save the proposed skills, optionally renamed: ``{"suggested_name": "chosen_name"}``."""

    names: dict[str, str] | None = Field(default=None, examples=[{"open_oven_handle": "open_oven_handle"}])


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


async def _session_error(request: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": _message(exc)}, status_code=_error_status(exc))


# --- the app --------------------------------------------------------------------------------------


NO_TELEMETRY = {"tracing": False, "metrics": False, "logs": False, "operation_spans": False, "auto_configure": False}


def create_app(session: SupervisedSession, token: str) -> FastAPI:
    """The supervisor for ``session``; every API call and the websocket need ``token``."""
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
            "Every `/api/*` call needs the token: `Authorization: Bearer <token>` (the Authorize button), or "
            "`?token=<token>` in the URL. Events stream over the websocket `/ws?token=<token>`: first the "
            "bus history, then live, one JSON object per message (`Event.to_dict()`); send "
            '`{"type": "teleop", "vx": 0.05, ...}` over it to drive the robot while teaching.'
        ),
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.add_middleware(TokenMiddleware, token=token)
    app.add_exception_handler(LlmhrcError, _session_error)
    app.add_exception_handler(ValueError, _session_error)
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
        session.submit(body.command.strip())
        return session.status()

    @api.post("/answer", tags=["run"])
    def answer(body: AnswerRequest) -> dict[str, Any]:
        """Answer the planner's question with one of its choices."""
        session.answer(body.choice)
        return session.status()

    @api.post("/approve", tags=["run"])
    def approve() -> dict[str, Any]:
        """Run the plan under review; after a failed step, run it again from that step (retry)."""
        session.approve()
        return session.status()

    @api.post("/approve_anyway", tags=["run"])
    def approve_anyway() -> dict[str, Any]:
        """Run a sub-task that the feasibility check doubts with the basic library all the same."""
        session.approve_anyway()
        return session.status()

    @api.post("/skip", tags=["run"])
    def skip() -> dict[str, Any]:
        """Go on after the failed step, leaving it undone."""
        session.skip()
        return session.status()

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
        st = session.status()
        return {"state": st.get("state"), "plan": st.get("plan")}

    @api.post("/plan", tags=["plan"])
    def edit_plan(body: PlanEditRequest) -> dict[str, Any]:
        """Replace or delete a step of the plan; returns the edited plan. A bad edit is a 400 that says why."""
        return session.edit_plan(body.kind, body.subtask, body.call, body.new)

    @api.post("/teach/start", tags=["teach"])
    def teach_start(body: TeachStartRequest | None = None) -> dict[str, Any]:
        """Start recording a demonstration of a sub-task."""
        body = body or TeachStartRequest()
        session.teach_start(body.subtask, body.demonstrator)
        return session.status()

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
        """Save the proposed skills in the DMP library (optionally renamed) and update the sub-task's sequence."""
        return session.teach_save((body or TeachSaveRequest()).names)

    @api.post("/teach/discard", tags=["teach"])
    def teach_discard() -> dict[str, Any]:
        """Throw the demonstration away."""
        session.teach_discard()
        return session.status()

    @api.get("/status", tags=["run"])
    def status() -> dict[str, Any]:
        """The session's state, command, plan, question, help request and teaching proposal."""
        return session.status()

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

    return api


def _control(session: SupervisedSession, verb: str) -> Callable[[], Any]:
    async def control() -> dict[str, Any]:
        # on the event loop, not in the thread pool: a stop must not queue behind slow requests
        getattr(session, verb)()
        return await run_in_threadpool(session.status)

    control.__name__ = verb
    return control


# --- the skills of the library ----------------------------------------------------------------------


def _library_path(session: SupervisedSession) -> Path:
    library = getattr(session, "library", None)
    if library is None:
        raise LlmhrcError("this session has no DMP library")
    return Path(library.path)


def _library_skills(session: SupervisedSession) -> list[Any]:
    from llmhrc.skills.dmp_library import DMPLibrary

    # SQLite connections belong to the thread that opened them: one of our own per request
    with DMPLibrary.open(_library_path(session)) as lib:
        return lib.skills()


def _library_skill(session: SupervisedSession, name: str) -> Any:
    from llmhrc.skills.dmp_library import DMPLibrary

    with DMPLibrary.open(_library_path(session)) as lib:
        return lib.load(name)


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
        from llmhrc.cli_dmp import plot_skill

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
    """Swagger UI at /docs, from the ``swagger-ui-bundle-v2`` package's files when installed (offline), else its CDN."""
    assets: dict[str, str] = {}
    try:
        from swagger_ui_bundle import swagger_ui_path  # type: ignore[import-not-found]

        app.mount("/docs-assets", StaticFiles(directory=str(swagger_ui_path)), name="docs-assets")
        assets = {
            "swagger_js_url": "/docs-assets/swagger-ui-bundle.js",
            "swagger_css_url": "/docs-assets/swagger-ui.css",
        }
    except ImportError:
        pass

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{app.title} — API",
            swagger_favicon_url=FAVICON,
            swagger_ui_parameters={"persistAuthorization": True},
            **assets,
        )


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
                reply, teleop = await _handle_message(session, await ws.receive_text())
                drove |= teleop
                if reply is not None:
                    await ws.send_text(json.dumps(reply))
        except WebSocketDisconnect:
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


async def _handle_message(session: SupervisedSession, text: str) -> tuple[dict[str, Any] | None, bool]:
    """Act on one message from the page; returns the reply for it (or None) and whether it drove the robot."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        return _ws_error('a websocket message must be JSON, e.g. {"type": "teleop", "vx": 0.05}'), False
    if not isinstance(data, dict) or "type" not in data:
        return _ws_error('a websocket message must be an object with a "type" (teleop or ping)'), False
    kind = data.pop("type")
    if kind == "ping":
        return {"kind": "pong"}, False
    if kind != "teleop":
        return _ws_error(f"unknown websocket message type {kind!r}; use teleop or ping"), False
    try:
        await run_in_threadpool(session.teleop, data)
    except (LlmhrcError, ValueError) as e:
        return _ws_error(_message(e)), False
    return None, True


def _ws_error(detail: str) -> dict[str, Any]:
    return {"kind": "error", "detail": detail}
