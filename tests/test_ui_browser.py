"""The web supervisor in a real browser, on the real session: command, review, edit, run, pause, resume, success.

Headless Debian Chromium driven by Playwright (never a browser download; flags from STACK.md)
against uvicorn on a free loopback port, serving a real ``Session``: the simulated HSR, the
embedded planner (llama-server) and a temporary DMP library. ``LLMHRC_SCREENSHOT=1`` also writes
the final screen to ``docs/screenshot.png``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e .[dev])")
CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.is_file():
    pytest.skip("no /usr/bin/chromium: install Debian's chromium (apt-get install chromium)", allow_module_level=True)

from conftest import uvicorn_thread  # noqa: E402
from llmhrc.runtime.session import Session  # noqa: E402
from llmhrc.runtime.setup import SessionConfig  # noqa: E402
from llmhrc.ui import create_app  # noqa: E402

expect = sync_api.expect
TOKEN = "browser-test-token-0123"
COMMAND = "warm up the apple"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "screenshot.png"
PLAN_TIMEOUT_MS = 120_000  # the embedded planner starts llama-server on the first command
RUN_TIMEOUT_MS = 240_000
DETECTOR = "yolo"  # the default: real detection, as a person would run it


@contextlib.contextmanager
def _serve(task: str, root: Path, planner: Any = None) -> Iterator[tuple[str, Session]]:
    """A real session on ``task`` behind a real uvicorn server in a thread; its URL and the session."""
    config = SessionConfig(
        task=task,
        seed=0,
        detector=DETECTOR,
        library=root / "library.sqlite",
        runs_dir=root / "runs",
        realtime=0.0,
        demonstrator="browser",
    )
    session = Session(config, planner=planner)
    try:
        with uvicorn_thread(create_app(session, TOKEN)) as url:
            yield url, session
    finally:
        session.close()


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Session]]:
    """The warm-up-apple kitchen, served."""
    with _serve("warm_up_apple", tmp_path_factory.mktemp("served")) as out:
        yield out


class Tab:
    """A browser page and the script errors, CSP violations and failed loads it reported."""

    def __init__(self, page: Any) -> None:
        self.page = page
        self.errors: list[str] = []
        page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        page.on("console", lambda m: self.errors.append(f"console: {m.text}") if m.type == "error" else None)


def _wait_until(page: Any, expression: str, timeout_s: float = 30.0) -> None:
    """Poll a JavaScript expression until it is true (``wait_for_function`` would need the CSP's 'unsafe-eval')."""
    deadline = time.monotonic() + timeout_s
    while not page.evaluate(expression):
        assert time.monotonic() < deadline, f"still false after {timeout_s:.0f} s: {expression}"
        time.sleep(0.1)


def _sim_time(session: Session) -> float:
    return float(session.status().sim_time)


def test_a_person_commands_reviews_pauses_and_sees_the_task_succeed(served, tab, tmp_path):
    url, session = served
    page = tab.page
    state = page.locator("#state")
    page.goto(f"{url}/?token={TOKEN}")
    expect(page.locator("#conn")).to_have_text("live")
    assert "token=" not in page.url  # the page takes the token out of the address bar
    _wait_until(page, "document.getElementById('camera').naturalWidth > 0")

    page.fill("#chat-input", COMMAND)
    page.press("#chat-input", "Enter")
    expect(page.locator(".msg-user").first).to_contain_text(COMMAND, timeout=10_000)
    expect(state).to_have_attribute("data-state", "review", timeout=PLAN_TIMEOUT_MS)
    subtasks = page.locator("#plan-tree .subtask")
    assert subtasks.count() >= 2
    expect(page.locator("#plan-tree .call .badge").first).to_have_text("pending")
    assert "microwave" in page.locator("#plan-tree").inner_text()

    # a plan edit through the tree (Fig. 5's Replace), here one that keeps the plan as it was
    call = page.locator("#plan-tree .call").last
    text = call.locator("code").inner_text()
    call.get_by_role("button", name="replace this call").click()
    page.fill(".replace-input", text)
    page.press(".replace-input", "Enter")
    expect(page.locator(".msg-plan").last).to_contain_text("Plan edited")

    page.click("#btn-approve")
    expect(state).to_have_attribute("data-state", "running", timeout=10_000)
    page.click("#btn-pause")
    expect(state).to_have_attribute("data-state", "paused")
    expect(page.locator("#btn-resume")).to_be_enabled()
    # the control step under way when the pause came finishes first (slow on a loaded machine)
    assert session.control.wait_held(30.0), "the robot did not hold after the pause"
    held = _sim_time(session)
    time.sleep(1.0)
    assert _sim_time(session) == held, "the simulation ran on while paused"
    expect(page.locator("#sim-time")).to_have_text(f"t = {held:.1f} s")
    page.screenshot(path=str(tmp_path / "paused.png"))

    page.click("#btn-resume")
    expect(state).not_to_have_attribute("data-state", "paused")
    expect(state).to_have_attribute("data-state", "done", timeout=RUN_TIMEOUT_MS)
    assert _sim_time(session) > held
    expect(page.locator(".msg-ok").last).to_contain_text("Success")
    badges = page.locator("#plan-tree .subtask-head .badge")
    assert badges.all_inner_texts() and {b.lower() for b in badges.all_inner_texts()} == {"ok"}
    page.screenshot(path=str(tmp_path / "done.png"), full_page=True)
    if os.environ.get("LLMHRC_SCREENSHOT") == "1":
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(tmp_path / "done.png", SCREENSHOT)

    page.click("#btn-estop")
    expect(state).to_have_attribute("data-state", "estopped")
    expect(page.locator("#banner")).to_contain_text("Emergency stop")
    expect(page.locator("#chat-input")).to_be_disabled()
    page.click("#btn-reset")
    expect(state).to_have_attribute("data-state", "review")
    expect(page.locator("#chat-input")).to_be_enabled()

    page.click("#tab-skills")
    expect(page.locator("#skills")).to_contain_text("No skills taught yet")
    assert not tab.errors, tab.errors


def test_the_page_without_the_token_asks_for_it_and_nothing_moves(served, tab):
    url, session = served
    page = tab.page
    before = session.status()
    page.goto(f"{url}/")
    expect(page.locator("#token-dialog")).to_be_visible()
    page.fill("#token-input", "not-the-token")
    page.click("#token-form button")
    expect(page.locator("#banner")).to_contain_text("token is missing or wrong")
    expect(page.locator("#token-dialog")).to_be_visible()  # asked again
    page.click("#btn-estop", force=True)  # behind the dialog: a click that gets through must still do nothing
    time.sleep(0.5)
    after = session.status()
    assert (after.state, after.run, after.sim_time) == (before.state, before.run, before.sim_time)
    assert all("401" in e or "Unauthorized" in e for e in tab.errors), tab.errors


def _approve_until_help(page: Any, url: str, command: str) -> Any:
    """Open the page, send ``command``, approve its plan and wait until the run needs help; the
    state badge's locator."""
    state = page.locator("#state")
    page.goto(f"{url}/?token={TOKEN}")
    expect(page.locator("#conn")).to_have_text("live")
    page.fill("#chat-input", command)
    page.press("#chat-input", "Enter")
    expect(state).to_have_attribute("data-state", "review", timeout=PLAN_TIMEOUT_MS)
    page.click("#btn-approve")
    expect(state).to_have_attribute("data-state", "needs_help", timeout=RUN_TIMEOUT_MS)
    return state


def test_a_person_teaches_a_step_the_robot_cannot_do_and_the_skills_appear_in_the_library(tab, tmp_path):
    page = tab.page
    with _serve("open_oven", tmp_path / "served") as (url, session):
        state = _approve_until_help(page, url, "open the oven")
        expect(page.locator("#help-text")).to_contain_text("basic library cannot")
        expect(page.locator("#teach")).to_be_visible()

        # the person drives the hand with the keyboard: teleop messages go over the websocket
        page.click("#help-bar [data-option=teach]")
        expect(state).to_have_attribute("data-state", "teaching", timeout=20_000)
        expect(page.locator("#teach-live")).to_be_visible()
        page.locator("#stick-move").focus()  # keys go to the page, not to a text field
        z0 = session.robot.end_effector_pose().position[2]
        page.keyboard.down("r")  # up
        time.sleep(1.0)
        page.screenshot(path=str(tmp_path / "teaching.png"))
        page.keyboard.up("r")
        expect(page.locator("#teleop-out")).to_have_text("still")
        assert session.robot.end_effector_pose().position[2] > z0 + 0.02, "the hand did not rise"
        page.click("#btn-teach-discard-live")
        expect(state).to_have_attribute("data-state", "needs_help", timeout=30_000)
        expect(page.locator(".msg-info").last).to_contain_text("discarded")

        # then the scripted demonstrator shows the robot how, and the person saves what it learned
        page.select_option("#teach-demonstrator", "scripted")
        page.click("#help-bar [data-option=teach]")
        expect(state).to_have_attribute("data-state", "teach_review", timeout=RUN_TIMEOUT_MS)
        names = page.locator("#teach-names input")
        expect(names).to_have_count(2)
        assert [n.input_value() for n in names.all()] == ["open_oven_handle", "open_oven_handle_ex"]
        expect(page.locator("#teach-segments")).to_contain_text("dmp_publish(open_oven_handle)")
        page.screenshot(path=str(tmp_path / "teach_review.png"))
        page.click("#btn-teach-save")
        expect(state).to_have_attribute("data-state", "done", timeout=RUN_TIMEOUT_MS)
        expect(page.locator(".msg-teach").last).to_contain_text("open_oven_handle")
        expect(page.locator(".msg-ok").last).to_contain_text("Success")
        expect(page.locator("#plan-tree")).to_contain_text("dmp_publish(open_oven_handle_ex)")

        page.click("#tab-skills")
        cards = page.locator("#skills .skill")
        expect(cards).to_have_count(2)
        expect(cards.first).to_contain_text("oven_handle")
        expect(cards.first).to_contain_text("dmp_publish(open_oven_handle)")
        _wait_until(
            page, "[...document.querySelectorAll('#skills img')].every((i) => i.complete && i.naturalWidth > 0)"
        )
        page.screenshot(path=str(tmp_path / "skills.png"), full_page=True)
    assert not tab.errors, tab.errors


def test_the_planners_question_is_answered_with_a_choice_button(tab, tmp_path):
    page = tab.page
    state = page.locator("#state")
    with _serve("put_stack", tmp_path / "served") as (url, _session):  # three cups on the table
        page.goto(f"{url}/?token={TOKEN}")
        page.fill("#chat-input", "put the cup on the plate")
        page.press("#chat-input", "Enter")
        expect(state).to_have_attribute("data-state", "question", timeout=PLAN_TIMEOUT_MS)
        choices = page.locator("#choices button")
        expect(choices).to_have_text(["cup1", "cup2", "cup3"])
        expect(page.locator(".msg-question").last).to_contain_text("cup1")
        choices.last.click()
        expect(state).to_have_attribute("data-state", "review", timeout=PLAN_TIMEOUT_MS)
        expect(page.locator("#choices")).to_be_hidden()
        expect(page.locator("#plan-tree")).to_contain_text("move_to_position(cup3)")
    assert not tab.errors, tab.errors


def test_the_api_docs_render_under_their_csp(served, tab):
    url, _session = served
    page = tab.page
    page.goto(f"{url}/docs")
    expect(page.locator(".opblock").first).to_be_visible(timeout=30_000)
    assert page.locator(".opblock").count() >= 20
    assert page.evaluate("localStorage.length") == 0  # the token is never persisted
    assert not tab.errors, tab.errors  # a CSP violation is a console error


def test_a_plan_the_feasibility_check_rejects_shows_why_and_runs_only_on_run_anyway(tab, tmp_path):
    import json as _json

    from llmhrc.planner.backends import RecordedServer, Reply
    from llmhrc.planner.defaults import make_planner

    page = tab.page
    state = page.locator("#state")
    put = _json.dumps({"skills": [{"template": "put", "object": "apple", "destination": "microwave"}]})
    with RecordedServer([Reply(put)]) as srv:
        planner = make_planner(srv.backend(), mode="skills", shots=0)
        with _serve("warm_up_apple", tmp_path / "served", planner) as (url, session):
            page.goto(f"{url}/?token={TOKEN}")
            page.fill("#chat-input", "put the apple in the microwave")
            page.press("#chat-input", "Enter")
            expect(state).to_have_attribute("data-state", "review", timeout=PLAN_TIMEOUT_MS)
            expect(page.locator("#review-text")).to_contain_text("door is closed")
            expect(page.locator("#btn-approve")).to_be_disabled()
            expect(page.locator("#btn-run-anyway")).to_be_visible()
            time.sleep(0.5)
            assert session.status().state == "review" and not any(
                e.kind.value == "step_started" for e in session.bus.history()
            )
            page.click("#btn-run-anyway")
            expect(state).not_to_have_attribute("data-state", "review", timeout=30_000)
            _wait_until(page, "document.getElementById('state').dataset.state !== 'running'", 240)
            assert any(e.kind.value == "step_started" for e in session.bus.history())
    assert not tab.errors, tab.errors


def test_the_supervisor_shows_the_understood_goal_before_the_plan_and_a_refusal_with_its_reason(tab, tmp_path):
    import json as _json

    from llmhrc.planner.backends import RecordedServer, Reply
    from llmhrc.planner.defaults import make_planner

    page = tab.page
    state = page.locator("#state")
    goal = _json.dumps({"goal": [["inside(apple, microwave)"], ["door_closed(microwave)"]]})
    refusal = _json.dumps({"refuse": "no_skill", "about": "cut"})
    with RecordedServer([Reply(goal), Reply(refusal)]) as srv:
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        with _serve("warm_up_apple", tmp_path / "served", planner) as (url, session):
            page.goto(f"{url}/?token={TOKEN}")
            page.fill("#chat-input", "put the apple in the microwave and shut the door")
            page.press("#chat-input", "Enter")
            expect(state).to_have_attribute("data-state", "review", timeout=PLAN_TIMEOUT_MS)
            expect(page.locator("#understood-words")).to_have_text(
                "I understood: first the apple in the microwave, then the microwave's door closed"
            )
            expect(page.locator("#understood-goal")).to_contain_text("inside(apple, microwave)  →  door_closed")
            expect(page.locator(".msg-plan").first).to_contain_text("I understood:")
            assert page.locator("#plan-tree .subtask").count() == 3

            page.fill("#chat-input", "cut the apple in half")
            page.press("#chat-input", "Enter")
            expect(state).to_have_attribute("data-state", "refused", timeout=PLAN_TIMEOUT_MS)
            expect(page.locator(".msg-fail").last).to_contain_text("no skill of this robot does 'cut'")
            expect(page.locator("#understood")).to_have_class("understood refused")
            expect(page.locator("#understood-goal")).to_contain_text("I can: put an object on or into another")
            assert not any(e.kind.value == "step_started" for e in session.bus.history())
    assert not tab.errors, tab.errors
