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
from llmhrc.runtime.session import PlanEditError
from llmhrc.runtime.setup import SessionError
from llmhrc.runtime.stereo_view import StereoView
from llmhrc.skills.dmp_library import DMPLibrary, StoredSkill
from llmhrc.teleop.devices import parse_message
from llmhrc.teleop.vr import parse_vr_message
from llmhrc.ui import create_app
from llmhrc.ui.auth import ENV_VAR, WS_CLOSE_UNAUTHORIZED, resolve_token, token_matches

TOKEN = "test-token-0123456789"
BASE = "http://127.0.0.1:8765"
WS = "ws://127.0.0.1:8765/ws"  # the test client's websocket URLs default to host "testserver", which is refused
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


class _Status(dict):
    """The fake's status: its JSON as the app serves it (``Session.status().to_json()``)."""

    def to_json(self) -> dict[str, Any]:
        return dict(self)


class FakeSession:
    """Records every call; behaves like ``llmhrc.runtime.session.Session`` as far as the HTTP layer can tell."""

    def __init__(self, library: Path) -> None:
        self.bus = EventBus()
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.state = "review"
        self.frame: bytes | None = None
        self.stereo = StereoView(object(), lambda: None)  # a robot without a stereo pair, no frame yet
        self.library = DMPLibrary.open(library)
        self.library.close()  # the fake reads it afresh on each request (the Session keeps a snapshot)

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

    def vr(self, message: str | dict[str, Any]) -> dict[str, Any]:
        parse_vr_message(message)  # raises TeleopMessageError as the real session does
        self._record("vr", message)
        return {"driving": self.state == "teaching", "frame": 0}

    def teach_stop(self) -> dict[str, Any]:
        self._record("teach_stop")
        return {"skills": ["open_oven_handle"], "segments": [2.5]}

    def teach_save(self, names: dict[str, str] | None = None, replace: bool = False) -> dict[str, Any]:
        self._record("teach_save", names)
        return {"skills": list((names or {"open_oven_handle": "open_oven_handle"}).values())}

    def teach_discard(self) -> None:
        self._record("teach_discard")

    def status(self) -> _Status:
        return _Status(
            {"state": self.state, "command": None, "plan": PLAN, "question": None, "help": None, "teach": None}
        )

    def camera_jpeg(self) -> bytes | None:
        self._record("camera_jpeg")
        return self.frame

    def taught_skills(self) -> list[StoredSkill]:
        with DMPLibrary.open(self.library.path, readonly=True) as lib:
            return lib.skills()

    def moved(self) -> list[str]:
        """The names of the session's methods that were called."""
        return [name for name, _ in self.calls]


@pytest.fixture
def session(tmp_path: Path) -> FakeSession:
    return FakeSession(tmp_path / "library.sqlite")


@pytest.fixture
def client(session: FakeSession):
    with TestClient(create_app(session, TOKEN), base_url=BASE) as c:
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


def test_a_teleop_message_out_of_range_is_400_with_the_parsers_message(client):
    res = client.post("/api/teach/teleop", json={"vx": 3.0}, headers=GOOD)
    assert res.status_code == 400 and "is outside" in res.json()["detail"]


def test_get_plan_gives_the_state_and_the_plan(client):
    res = client.get("/api/plan", headers=GOOD)
    assert res.json() == {"state": "review", "plan": PLAN}


def test_teach_stop_returns_the_proposal_with_the_suggested_names(client):
    res = client.post("/api/teach/stop", headers=GOOD)
    assert res.json()["skills"] == ["open_oven_handle"]


# --- the websocket --------------------------------------------------------------------------------


def test_the_websocket_without_the_token_is_closed_with_4401_and_nothing_moves(client, session):
    for query in ("", "?token=wrong"):
        with client.websocket_connect(f"{WS}{query}") as ws:
            with pytest.raises(WebSocketDisconnect) as closed:
                ws.receive_text()
        assert closed.value.code == WS_CLOSE_UNAUTHORIZED
    assert session.moved() == []


def test_the_websocket_sends_the_history_then_live_events(client, session):
    session.bus.emit(EventKind.MESSAGE, text="before")
    with client.websocket_connect(f"{WS}?token={TOKEN}") as ws:
        first = json.loads(ws.receive_text())
        assert first["kind"] == "message" and first["text"] == "before"
        session.bus.emit(EventKind.PAUSED)
        assert json.loads(ws.receive_text())["kind"] == "paused"


def test_teleop_messages_over_the_websocket_reach_the_session(client, session):
    with client.websocket_connect(WS, headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "teleop", "vx": 0.05, "wz": 0.2}))
        ws.send_text(json.dumps({"type": "teleop", "vx": 9.0}))
        reply = json.loads(ws.receive_text())
        assert reply["kind"] == "error" and "is outside" in reply["detail"]
        ws.send_text(json.dumps({"type": "launch"}))
        assert "unknown websocket message type" in json.loads(ws.receive_text())["detail"]
    assert session.calls[0] == ("teleop", ({"vx": 0.05, "wz": 0.2},))


def test_vr_messages_over_the_websocket_reach_the_session_and_bad_ones_are_refused_and_logged(client, session, caplog):
    session.state = "teaching"
    with caplog.at_level("INFO", logger="llmhrc.ui"), client.websocket_connect(WS, headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "vr", "active": True, "tracked": True, "head": [30, -20]}))
        ws.send_text(json.dumps({"type": "vr", "active": True, "hand": [0, 9, 0]}))
        reply = json.loads(ws.receive_text())
        assert reply["kind"] == "error" and "hand[1] (metres) = 9 is outside" in reply["detail"]
    assert session.calls[0] == ("vr", ({"active": True, "tracked": True, "head": [30, -20]},))
    assert [c for c in session.calls if c[0] == "vr"] == session.calls[:1]  # the bad one never reached it
    assert "refused a VR message" in caplog.text
    deadline = time.monotonic() + 5.0  # it drove: its close ends the demonstration, as for the joystick
    while "teleop_lost" not in session.moved() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert "teleop_lost" in session.moved()


def test_the_stereo_route_needs_the_token_and_shows_the_head_camera_until_the_pair_renders(client, session):
    assert client.get("/api/stereo.jpg").status_code == 401
    assert client.get("/api/stereo.jpg", headers=GOOD).status_code == 204  # no frame at all yet
    session.stereo = StereoView(object(), lambda: np.full((48, 64, 3), 200, np.uint8))
    r = client.get("/api/stereo.jpg", headers=GOOD)
    assert r.status_code == 200 and r.content[:2] == b"\xff\xd8"
    assert r.headers["x-frame"] == "0" and r.headers["x-stereo"] == "0"


def test_a_teleoperating_browser_that_disconnects_ends_the_demonstration(client, session):
    with client.websocket_connect(WS, headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "ping"}))
        assert json.loads(ws.receive_text()) == {"kind": "pong"}
    assert session.moved() == []  # a watcher that never drove the robot may come and go
    with client.websocket_connect(WS, headers=GOOD) as ws:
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
    with pytest.raises(ValueError, match="at least 16"):
        resolve_token("short")


def test_token_matching_is_exact():
    assert token_matches(TOKEN, TOKEN)
    assert not token_matches(None, TOKEN) and not token_matches("", TOKEN)
    assert not token_matches(TOKEN + "x", TOKEN) and not token_matches("tést", TOKEN)


# --- issue 15: malformed websocket frames (item 7) ----------------------------------------------------


@pytest.mark.parametrize(
    ("send", "expected"),
    [
        (lambda ws: ws.send_bytes(b"\x00\x01binary"), "binary frames are not read"),
        (lambda ws: ws.send_text("[" * 10_000), "nests too deeply"),
        (lambda ws: ws.send_text('{"type": "teleop", "vx": [[[[[1]]]]]}'), "nests too deeply"),
        (lambda ws: ws.send_text('{"type": "teleop", "vx": ' + "9" * 5000 + "}"), "too long"),
        (lambda ws: ws.send_text('{"type": "teleop", "vx": NaN}'), "NaN is not a number"),
        (lambda ws: ws.send_text("x" * 20_000), "at most 16384 characters"),
        (lambda ws: ws.send_text('{"type": ["a", {"b": 1}]}'), "unknown websocket message type"),
        (lambda ws: ws.send_text('{"type": "teleop", "vx": "fast"}'), ""),
        (lambda ws: ws.send_text('{"type": "teleop", "gripper": {"a": 1}}'), ""),
    ],
)
def test_a_malformed_frame_gets_an_error_reply_and_the_connection_and_teaching_go_on(client, session, send, expected):
    with client.websocket_connect(WS, headers=GOOD) as ws:
        ws.send_text(json.dumps({"type": "teleop", "vx": 0.05}))  # this connection is teaching
        send(ws)
        reply = json.loads(ws.receive_text())
        assert reply["kind"] == "error" and expected in reply["detail"], reply
        assert len(reply["detail"]) < 400
        ws.send_text(json.dumps({"type": "ping"}))
        assert json.loads(ws.receive_text()) == {"kind": "pong"}
        ws.send_text(json.dumps({"type": "teleop", "vz": 0.02}))
        ws.send_text(json.dumps({"type": "ping"}))
        assert json.loads(ws.receive_text()) == {"kind": "pong"}
    assert [n for n in session.moved() if n != "teleop_lost"] == ["teleop", "teleop"]


# --- issue 15: API details (item 10) -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "message"),
    [
        ("\x01\x02\x03", "control character (U+0001)"),
        ("warm up\x00 the apple", "control character (U+0000)"),
        ("   \t  ", "empty"),
        ("?!…", "has no words"),
    ],
)
def test_a_command_that_is_not_plain_text_is_refused_before_the_session(client, session, command, message):
    res = client.post("/api/command", json={"command": command}, headers=GOOD)
    assert res.status_code == 422 and message in res.text, res.text
    assert session.moved() == []


def test_a_lone_surrogate_is_refused_with_a_message_not_a_codec_error(client, session):
    body = b'{"command": "warm up \\ud800 the apple"}'
    res = client.post("/api/command", content=body, headers={**GOOD, "Content-Type": "application/json"})
    assert res.status_code == 422 and "valid string" in res.text and "unicode" in res.text, res.text
    assert "codec" not in res.text and "surrogates not allowed" not in res.text
    assert session.moved() == []


def test_a_422_never_echoes_the_input(client, session):
    huge = {"kind": "replace", "subtask": "x" * 50_000, "call": 0}
    res = client.post("/api/plan", json=huge, headers=GOOD)
    assert res.status_code == 422 and len(res.content) < 1024 and "xxxx" not in res.text
    res = client.post("/api/command", json={"command": "a" * 1001}, headers=GOOD)
    assert res.status_code == 422 and len(res.content) < 1024 and "aaaa" not in res.text


def test_an_oversized_body_is_413_before_it_is_read(client, session):
    res = client.post(
        "/api/command", content=b"{" + b" " * (1 << 20) + b"}", headers={**GOOD, "Content-Type": "application/json"}
    )
    assert res.status_code == 413 and len(res.content) < 200
    assert session.moved() == []


def test_teach_save_takes_a_replace_flag_and_bounds_its_names(client, session):
    res = client.post("/api/teach/save", json={"names": {"a": "b"}, "replace": True}, headers=GOOD)
    assert res.status_code == 200 and session.calls[-1] == ("teach_save", ({"a": "b"},))
    many = {f"n{i}": f"m{i}" for i in range(17)}
    assert client.post("/api/teach/save", json={"names": many}, headers=GOOD).status_code == 422


# --- issue 15: auth hardening (item 11) ----------------------------------------------------------------


@pytest.mark.parametrize("bad", [" " * 8, " " * 20, "short-token", "with spaces in it ok", "tab\there-0123456789"])
def test_a_weak_or_blank_token_is_refused(monkeypatch, bad):
    with pytest.raises(ValueError):
        resolve_token(bad)
    monkeypatch.setenv(ENV_VAR, bad)
    with pytest.raises(ValueError):
        resolve_token()


def test_the_token_may_come_from_a_file(tmp_path):
    f = tmp_path / "token"
    f.write_text("file-token-0123456789abc\n")
    assert resolve_token(None, f) == "file-token-0123456789abc"
    f.write_text("short\n")
    with pytest.raises(ValueError, match="at least 16"):
        resolve_token(None, f)
    with pytest.raises(ValueError, match="cannot read the token file"):
        resolve_token(None, tmp_path / "missing")


@pytest.mark.parametrize(("method", "path", "body", "name", "args"), ENDPOINTS, ids=IDS)
def test_the_token_in_the_query_opens_only_the_image_routes(client, session, method, path, body, name, args):
    res = _request(client, method, path, body, params={"token": TOKEN})
    if path == "/api/camera.jpg":
        assert res.status_code in (200, 204)
    else:
        assert res.status_code == 401 and session.moved() == []


def test_the_token_in_the_query_opens_the_skill_plot_route(client, session):
    with DMPLibrary.open(session.library.path) as lib:
        lib.save(_skill())
    assert client.get("/api/skills/open_oven_handle/plot.png", params={"token": TOKEN}).status_code == 200
    assert client.get("/api/skills", params={"token": TOKEN}).status_code == 401
    assert client.get("/api/status", params={"token": TOKEN}).status_code == 401


@pytest.mark.parametrize("verb", ["pause", "estop", "command"])
def test_a_post_from_another_sites_page_is_refused_even_with_the_token(client, session, verb):
    body = {"command": "warm up the apple"} if verb == "command" else None
    for headers in ({"Origin": "http://evil.example"}, {"Origin": "null"}, {"Sec-Fetch-Site": "cross-site"}):
        res = client.post(f"/api/{verb}", json=body, headers={**GOOD, **headers})
        assert res.status_code == 403 and "another site" in res.json()["detail"]
    assert session.moved() == []
    ok = client.post(f"/api/{verb}", json=body, headers={**GOOD, "Origin": BASE})
    assert ok.status_code == 200 and len(session.moved()) == 1


def test_a_websocket_from_another_sites_page_is_closed(client, session):
    with client.websocket_connect(WS, headers={**GOOD, "Origin": "http://evil.example"}) as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_text()
    assert closed.value.code == 4403
    with client.websocket_connect(WS, headers={**GOOD, "Origin": BASE}) as ws:
        ws.send_text(json.dumps({"type": "ping"}))
        assert json.loads(ws.receive_text()) == {"kind": "pong"}


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8765", "127.0.0.1.nip.io", "attacker.localhost.evil"])
def test_a_request_for_another_host_name_is_refused(session, host):
    with TestClient(create_app(session, TOKEN), base_url=f"http://{host}") as c:
        for path in ("/api/status", "/api/pause", "/", "/docs"):
            res = c.post(path, headers=GOOD) if path == "/api/pause" else c.get(path, headers=GOOD)
            assert res.status_code == 421, (path, res.status_code)
    assert session.moved() == []


def test_the_allowed_hosts_are_the_local_names_the_listen_address_and_extra_names():
    from llmhrc.ui.auth import allowed_hosts

    assert {"localhost", "127.0.0.1", "::1"} <= allowed_hosts("127.0.0.1")
    assert "192.168.1.7" in allowed_hosts("192.168.1.7") and "robot.lan" in allowed_hosts("::", ["robot.lan"])
    with TestClient(
        create_app(FakeSession.__new__(FakeSession), TOKEN, hosts=allowed_hosts("::1")), base_url="http://[::1]:8765"
    ) as c:
        assert c.get("/").status_code == 200


def test_failed_tokens_are_slowed_then_locked_out_per_client(session):
    from llmhrc.ui import auth

    with TestClient(create_app(session, TOKEN), base_url=BASE) as c:
        times = []
        for _ in range(auth.FREE_FAILURES + 3):
            t0 = time.monotonic()
            assert c.get("/api/status", headers={"Authorization": "Bearer wrong-token-0123456789"}).status_code == 401
            times.append(time.monotonic() - t0)
        free = sorted(times[: auth.FREE_FAILURES])[auth.FREE_FAILURES // 2]  # the median of the unslowed ones
        assert times[-1] >= 0.35 and times[-1] > 2 * free
        assert c.get("/api/status", headers=GOOD).status_code == 200  # the right token still works, and resets
        app_mw = c.app.middleware_stack
        while not isinstance(app_mw, auth.TokenMiddleware):
            app_mw = app_mw.app
        for _ in range(auth.LOCKOUT_FAILURES):
            app_mw.failures.add("testclient", time.monotonic())
        res = c.get("/api/status", headers=GOOD)
        assert res.status_code == 429 and res.headers["retry-after"] == "60"


def test_the_docs_have_a_strict_csp_and_do_not_persist_the_token(client):
    res = client.get("/docs")
    assert res.status_code == 200
    csp = res.headers["content-security-policy"]
    assert "frame-ancestors 'none'" in csp and "script-src 'self'" in csp and "unsafe-eval" not in csp
    assert "<script>" not in res.text  # no inline script: the CSP allows none
    init = client.get("/static/docs.js").text
    assert "persistAuthorization: false" in init and "localStorage" not in init.replace(
        "never written to localStorage", ""
    )
    assert client.get("/docs-assets/swagger-ui-bundle.js").status_code == 200


def test_a_refused_save_is_400_for_a_bad_name_and_409_for_a_clash(client, session, monkeypatch):
    from llmhrc.runtime.session import TeachSaveError

    def bad_name(names=None, replace=False):
        raise TeachSaveError("invalid skill name '../../etc/passwd': use lower-case letters")

    monkeypatch.setattr(session, "teach_save", bad_name)
    res = client.post("/api/teach/save", json={"names": {"a": "../../etc/passwd"}}, headers=GOOD)
    assert res.status_code == 400 and "invalid skill name" in res.json()["detail"]

    def clash(names=None, replace=False):
        raise SessionError("the DMP library already has a skill 'pull_oven_handle': choose another name")

    monkeypatch.setattr(session, "teach_save", clash)
    res = client.post("/api/teach/save", json={"names": {"a": "pull_oven_handle"}}, headers=GOOD)
    assert res.status_code == 409 and "already has" in res.json()["detail"]
