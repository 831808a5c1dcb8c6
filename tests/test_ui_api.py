"""The web supervisor's HTTP layer: the token gate, the control API, errors, the websocket, the docs.

A fake session stands in for the real one (``tests/test_ui_browser.py`` drives the real one): these
tests check that requests reach the session, or, without the token, that nothing does.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from llmhrc.core import Pose
from llmhrc.dmp import CartesianDMP, PoseTrajectory
from llmhrc.runtime.events import EventBus, EventKind
from llmhrc.runtime.session import PlanEditError, SessionError
from llmhrc.skills.dmp_library import DMPLibrary, StoredSkill
from llmhrc.teleop.devices import parse_message
from llmhrc.ui import create_app
from llmhrc.ui.auth import ENV_VAR, WS_CLOSE_UNAUTHORIZED, resolve_token, token_matches

TOKEN = "test-token-0123456789"
GOOD = {"Authorization": f"Bearer {TOKEN}"}
PLAN = {
    "subtasks": [
        {
            "description": "open the oven",
            "status": "pending",
            "calls": [
                {"text": "move_to_position(oven_handle)", "status": "pending"},
                {"text": "gripper_control(close)", "status": "pending"},
            ],
        }
    ]
}


class FakeSession:
    """Records every call; behaves like ``llmhrc.runtime.session.Session`` as far as the HTTP layer can tell."""

    def __init__(self, library: Path) -> None:
        self.bus = EventBus()
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.state = "review"
        self.frame: bytes | None = None
        self.library = DMPLibrary.open(library)
        self.library.close()  # only its path is used, as the app opens its own connection per request

    def _record(self, name: str, *args: Any) -> None:
        self.calls.append((name, args))

    def submit(self, command: str) -> None:
        self._record("submit", command)
        self.bus.emit(EventKind.RUN_STARTED, command=command)

    def answer(self, choice: str) -> None:
        self._record("answer", choice)

    def approve(self) -> None:
        self._record("approve")
        if self.state != "review":
            raise SessionError("no plan is under review: give a command first")

    def approve_anyway(self) -> None:
        self._record("approve_anyway")

    def skip(self) -> None:
        self._record("skip")

    def edit_plan(self, kind: str, subtask: int, call: int | None, new: str | None) -> dict[str, Any]:
        self._record("edit_plan", kind, subtask, call, new)
        if new is not None and not new.startswith(("dmp_publish(", "move_to_position(")):
            raise PlanEditError(f"{new!r} is not a known motion function call")
        return PLAN

    def pause(self) -> None:
        self._record("pause")

    def resume(self) -> None:
        self._record("resume")

    def stop(self) -> None:
        self._record("stop")

    def estop(self) -> None:
        self._record("estop")

    def reset(self) -> None:
        self._record("reset")

    def teach_start(self, subtask: int | None, demonstrator: str) -> None:
        self._record("teach_start", subtask, demonstrator)

    def teleop(self, message: str | dict[str, Any]) -> None:
        parse_message(message)  # raises TeleopMessageError as the real session does
        self._record("teleop", message)

    def teleop_lost(self, why: str = "the browser disconnected") -> None:
        self._record("teleop_lost", why)

    def teach_stop(self) -> dict[str, Any]:
        self._record("teach_stop")
        return {"skills": ["open_oven_handle"], "segments": [2.5]}

    def teach_save(self, names: dict[str, str] | None = None) -> dict[str, Any]:
        self._record("teach_save", names)
        return {"skills": list((names or {"open_oven_handle": "open_oven_handle"}).values())}

    def teach_discard(self) -> None:
        self._record("teach_discard")

    def status(self) -> dict[str, Any]:
        return {"state": self.state, "command": None, "plan": PLAN, "question": None, "help": None, "teach": None}

    def camera_jpeg(self) -> bytes | None:
        self._record("camera_jpeg")
        return self.frame

    def moved(self) -> list[str]:
        """The names of the session's methods that were called."""
        return [name for name, _ in self.calls]


@pytest.fixture
def session(tmp_path: Path) -> FakeSession:
    return FakeSession(tmp_path / "library.sqlite")


@pytest.fixture
def client(session: FakeSession):
    with TestClient(create_app(session, TOKEN)) as c:
        yield c


# every endpoint that reaches the session: method, path, body, the session method it calls, its arguments
ENDPOINTS: list[tuple[str, str, dict[str, Any] | None, str, tuple[Any, ...]]] = [
    ("POST", "/api/command", {"command": "warm up the apple"}, "submit", ("warm up the apple",)),
    ("POST", "/api/answer", {"choice": "cup2"}, "answer", ("cup2",)),
    ("POST", "/api/approve", None, "approve", ()),
    ("POST", "/api/approve_anyway", None, "approve_anyway", ()),
    ("POST", "/api/skip", None, "skip", ()),
    ("POST", "/api/pause", None, "pause", ()),
    ("POST", "/api/resume", None, "resume", ()),
    ("POST", "/api/stop", None, "stop", ()),
    ("POST", "/api/estop", None, "estop", ()),
    ("POST", "/api/reset", None, "reset", ()),
    (
        "POST",
        "/api/plan",
        {"kind": "replace", "subtask": 0, "call": 0, "new": "dmp_publish(open_oven_handle)"},
        "edit_plan",
        ("replace", 0, 0, "dmp_publish(open_oven_handle)"),
    ),
    ("POST", "/api/plan", {"kind": "delete", "subtask": 0, "call": 1}, "edit_plan", ("delete", 0, 1, None)),
    ("POST", "/api/teach/start", {"subtask": 0, "demonstrator": "browser"}, "teach_start", (0, "browser")),
    ("POST", "/api/teach/teleop", {"vx": 0.05, "gripper": "close"}, "teleop", ({"vx": 0.05, "gripper": "close"},)),
    ("POST", "/api/teach/stop", None, "teach_stop", ()),
    (
        "POST",
        "/api/teach/save",
        {"names": {"open_oven_handle": "pull_oven_handle"}},
        "teach_save",
        ({"open_oven_handle": "pull_oven_handle"},),
    ),
    ("POST", "/api/teach/discard", None, "teach_discard", ()),
    ("GET", "/api/camera.jpg", None, "camera_jpeg", ()),
]
IDS = [f"{e[1]}:{e[2]['kind']}" if e[1] == "/api/plan" else e[1] for e in ENDPOINTS]
READ_ONLY = ["/api/status", "/api/plan", "/api/skills", "/api/skills/open_oven_handle/plot.png"]
REFUSALS = {
    "no token": {},
    "wrong token": {"Authorization": "Bearer not-the-token"},
    "wrong scheme": {"Authorization": f"Basic {TOKEN}"},
}


def _request(client: TestClient, method: str, path: str, body: Any, **kw: Any):
    return client.request(method, path, json=body, **kw)


@pytest.mark.parametrize("refusal", list(REFUSALS))
@pytest.mark.parametrize(("method", "path", "body", "name", "args"), ENDPOINTS, ids=IDS)
def test_a_control_endpoint_without_the_token_is_401_and_nothing_moves(
    client, session, method, path, body, name, args, refusal
):
    res = _request(client, method, path, body, headers=REFUSALS[refusal])
    assert res.status_code == 401, res.text
    assert "token" in res.json()["detail"] and res.headers["www-authenticate"].startswith("Bearer")
    assert session.moved() == []


@pytest.mark.parametrize(("method", "path", "body", "name", "args"), ENDPOINTS, ids=IDS)
def test_a_wrong_token_in_the_query_is_401_too(client, session, method, path, body, name, args):
    res = _request(client, method, path, body, params={"token": TOKEN[:-1] + "x"})
    assert res.status_code == 401 and session.moved() == []


def test_a_request_without_the_token_is_refused_before_its_body_is_read(client, session):
    res = client.post("/api/command", content=b"{not json", headers={"Content-Type": "application/json"})
    assert res.status_code == 401 and session.moved() == []


@pytest.mark.parametrize("path", READ_ONLY)
def test_reading_the_state_needs_the_token_too(client, path):
    assert client.get(path).status_code == 401
    assert client.get(path, params={"token": "nope"}).status_code == 401


@pytest.mark.parametrize(("method", "path", "body", "name", "args"), ENDPOINTS, ids=IDS)
def test_with_the_token_a_control_endpoint_reaches_the_session(client, session, method, path, body, name, args):
    res = _request(client, method, path, body, headers=GOOD)
    assert res.status_code in (200, 204), res.text
    assert session.calls == [(name, args)]


def test_the_token_may_come_in_the_query_for_img_urls(client, session):
    session.frame = b"\xff\xd8fake-jpeg\xff\xd9"
    res = client.get("/api/camera.jpg", params={"token": TOKEN})
    assert res.status_code == 200 and res.headers["content-type"] == "image/jpeg"
    assert res.content == session.frame and res.headers["cache-control"] == "no-store"


def test_the_camera_is_204_before_the_first_frame(client):
    assert client.get("/api/camera.jpg", headers=GOOD).status_code == 204


def test_approve_when_the_state_refuses_is_409_with_the_sessions_message(client, session):
    session.state = "idle"
    res = client.post("/api/approve", headers=GOOD)
    assert res.status_code == 409 and res.json() == {"detail": "no plan is under review: give a command first"}


def test_a_bad_plan_edit_is_400_with_the_sessions_message(client):
    edit = {"kind": "replace", "subtask": 0, "call": 0, "new": "launch_rocket(moon)"}
    res = client.post("/api/plan", json=edit, headers=GOOD)
    assert res.status_code == 400
    assert res.json() == {"detail": "'launch_rocket(moon)' is not a known motion function call"}


def test_a_malformed_plan_edit_is_rejected_before_the_session(client, session):
    res = client.post("/api/plan", json={"kind": "rename", "subtask": -1}, headers=GOOD)
    assert res.status_code == 422 and session.moved() == []


def test_a_teleop_message_over_the_limit_is_400_with_the_parsers_message(client):
    res = client.post("/api/teach/teleop", json={"vx": 3.0}, headers=GOOD)
    assert res.status_code == 400 and "over the limit" in res.json()["detail"]


def test_get_plan_gives_the_state_and_the_plan(client):
    res = client.get("/api/plan", headers=GOOD)
    assert res.json() == {"state": "review", "plan": PLAN}


def test_teach_stop_returns_the_proposal_with_the_suggested_names(client):
    res = client.post("/api/teach/stop", headers=GOOD)
    assert res.json()["skills"] == ["open_oven_handle"]


# --- the websocket --------------------------------------------------------------------------------


def test_the_websocket_without_the_token_is_closed_with_4401_and_nothing_moves(client, session):
    for query in ("", "?token=wrong"):
        with client.websocket_connect(f"/ws{query}") as ws:
            with pytest.raises(WebSocketDisconnect) as closed:
                ws.receive_text()
        assert closed.value.code == WS_CLOSE_UNAUTHORIZED
    assert session.moved() == []


def test_the_websocket_sends_the_history_then_live_events(client, session):
    session.bus.emit(EventKind.MESSAGE, text="before")
    with client.websocket_connect(f"/ws?token={TOKEN}") as ws:
        first = json.loads(ws.receive_text())
        assert first["kind"] == "message" and first["text"] == "before"
        session.bus.emit(EventKind.PAUSED)
        assert json.loads(ws.receive_text())["kind"] == "paused"


def test_teleop_messages_over_the_websocket_reach_the_session(client, session):
    with client.websocket_connect("/ws", headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "teleop", "vx": 0.05, "wz": 0.2}))
        ws.send_text(json.dumps({"type": "teleop", "vx": 9.0}))
        reply = json.loads(ws.receive_text())
        assert reply["kind"] == "error" and "over the limit" in reply["detail"]
        ws.send_text(json.dumps({"type": "launch"}))
        assert "unknown websocket message type" in json.loads(ws.receive_text())["detail"]
    assert session.calls[0] == ("teleop", ({"vx": 0.05, "wz": 0.2},))


def test_a_teleoperating_browser_that_disconnects_ends_the_demonstration(client, session):
    with client.websocket_connect("/ws", headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "ping"}))
        assert json.loads(ws.receive_text()) == {"kind": "pong"}
    assert session.moved() == []  # a watcher that never drove the robot may come and go
    with client.websocket_connect("/ws", headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "teleop", "vz": 0.05}))
        ws.send_text(json.dumps({"type": "ping"}))
        assert json.loads(ws.receive_text()) == {"kind": "pong"}
    deadline = time.monotonic() + 5.0  # the server notices the close on its own time
    while "teleop_lost" not in session.moved() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert session.moved() == ["teleop", "teleop_lost"]


# --- the page, the docs, the library --------------------------------------------------------------


def test_the_page_loads_without_a_token_and_loads_nothing_from_outside(client):
    res = client.get("/")
    assert res.status_code == 200 and "llmhrc supervisor" in res.text
    assert res.headers["content-security-policy"].startswith("default-src 'self'")
    assert res.headers["referrer-policy"] == "no-referrer"
    for asset in ("/static/app.js", "/static/style.css"):
        text = client.get(asset).text
        assert "http://" not in text and "https://" not in text, asset
    links = re.findall(r"""(?:src|href)=["']([^"']+)""", res.text)
    assert links and all(link.startswith(("/", "data:", "#")) and not link.startswith("//") for link in links), links


def test_the_openapi_page_lists_every_endpoint_with_its_request_models(client):
    assert client.get("/docs").status_code == 200
    spec = client.get("/openapi.json").json()
    paths = set(spec["paths"])
    expected = {e[1] for e in ENDPOINTS} | {"/api/approve", "/api/status", "/api/skills"}
    assert expected | {"/api/skills/{name}/plot.png"} <= paths
    schemas = spec["components"]["schemas"]
    assert {"CommandRequest", "PlanEditRequest", "TeachStartRequest", "TeleopRequest", "TeachSaveRequest"} <= set(
        schemas
    )
    assert spec["paths"]["/api/estop"]["post"]["description"].startswith("Emergency stop")
    assert "HTTPBearer" in spec["components"]["securitySchemes"]


def _skill() -> StoredSkill:
    t = np.linspace(0.0, 1.0, 60)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    pos = np.stack([0.2 * s, 0.05 * s, 0.1 * s], axis=1)
    quat = np.tile([0.0, 1.0, 0.0, 0.0], (len(t), 1))
    demo = PoseTrajectory(t, pos, quat, gripper=0.1 - 0.07 * s)
    return StoredSkill(
        name="open_oven_handle",
        description="opens the oven door by its handle",
        target="oven_handle",
        dmp=CartesianDMP(n_basis=15).fit_trajectory(demo),
        demo=demo,
        frame=Pose((1.0, 0.0, 0.4), (1.0, 0.0, 0.0, 0.0)),
        subtask="open the oven",
        sequence=("dmp_publish(open_oven_handle)",),
    )


def test_the_skills_list_and_a_plot_come_from_the_library(client, session):
    assert client.get("/api/skills", headers=GOOD).json() == []
    with DMPLibrary.open(session.library.path) as lib:
        lib.save(_skill())
    (row,) = client.get("/api/skills", headers=GOOD).json()
    assert row["name"] == "open_oven_handle" and row["target"] == "oven_handle"
    assert row["sequence"] == ["dmp_publish(open_oven_handle)"] and row["created"]
    res = client.get("/api/skills/open_oven_handle/plot.png", params={"token": TOKEN})
    assert res.status_code == 200 and res.content.startswith(b"\x89PNG")
    missing = client.get("/api/skills/fly_away/plot.png", headers=GOOD)
    assert missing.status_code == 404 and "no skill 'fly_away'" in missing.json()["detail"]


# --- the token ------------------------------------------------------------------------------------


def test_the_token_comes_from_the_argument_then_the_environment_else_it_is_generated(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "from-the-environment")
    assert resolve_token("given-on-the-command-line") == "given-on-the-command-line"
    assert resolve_token() == "from-the-environment"
    monkeypatch.delenv(ENV_VAR)
    a, b = resolve_token(), resolve_token()
    assert a != b and len(a) >= 30
    with pytest.raises(ValueError, match="at least 8"):
        resolve_token("short")


def test_token_matching_is_exact():
    assert token_matches(TOKEN, TOKEN)
    assert not token_matches(None, TOKEN) and not token_matches("", TOKEN)
    assert not token_matches(TOKEN + "x", TOKEN) and not token_matches("tést", TOKEN)
