"""What the Session refuses so that nothing runs that should not, and nothing taught is lost.

Issue 15, items 2, 3 and 10: ``--yes`` never runs a plan the feasibility check rejects; saving a
demonstration checks every name first and loses nothing when one is bad; discarding with nothing to
discard answers at once. The planner talks to a recorded OpenAI-compatible server over real HTTP; the
robot, perception and the DMP library are real.
"""

from __future__ import annotations

import json
import time

import pytest
from typer.testing import CliRunner

from llmhrc.cli import app
from llmhrc.core import Plan
from llmhrc.planner.backends import RecordedServer, Reply
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.schema import plan_to_json
from llmhrc.robot.sim.tasks import instance
from llmhrc.runtime.events import EventKind
from llmhrc.runtime.session import Session, TeachSaveError
from llmhrc.runtime.setup import SessionConfig, SessionError
from llmhrc.skills.dmp_library import DMPLibrary
from llmhrc.skills.templates import paper_plan


def _no_open_answer() -> str:
    """The apple put into the microwave with its door still shut: a plan the feasibility check rejects."""
    inst = instance("warm_up_apple", 0)
    plan = paper_plan("warm_up_apple", inst.scene)
    return json.dumps(plan_to_json(Plan(plan.subtasks[1:])))


def _answer(task_id: str) -> str:
    inst = instance(task_id, 0)
    return json.dumps(plan_to_json(Plan(paper_plan(task_id, inst.scene).subtasks)))


def _session(tmp_path, srv, task="warm_up_apple", **kw) -> Session:
    cfg = SessionConfig(
        task=task, seed=0, detector="truth", library=tmp_path / "lib.sqlite", runs_dir=tmp_path, render_hz=1.0, **kw
    )
    return Session(cfg, planner=make_planner(srv.backend(), mode="motions", shots=0))


def _steps(session) -> int:
    return sum(e.kind is EventKind.STEP_STARTED for e in session.bus.history())


def test_an_infeasible_plan_is_not_run_on_approve_but_runs_when_the_person_says_run_anyway(tmp_path):
    with RecordedServer([Reply(_no_open_answer())]) as srv, _session(tmp_path, srv) as s:
        s.submit("warm up the apple")
        assert s.wait(60) == "review"
        st = s.status()
        assert st.feasible is False and "door" in st.blocked and "closed" in st.blocked
        q0 = s.robot.q()
        with pytest.raises(SessionError, match=r"not feasible: .*door.*Run anyway"):
            s.approve()
        assert s.state == "review" and _steps(s) == 0 and (s.robot.q() == q0).all()
        s.approve_anyway()  # the person read the reason and chose to run it
        assert s.wait(120) == "needs_help"
        assert _steps(s) > 0 and "feasibility check rejected" in json.dumps([e.to_dict() for e in s.bus.history()])


def test_auto_run_never_starts_a_plan_the_feasibility_check_rejects(tmp_path):
    with RecordedServer([Reply(_no_open_answer())]) as srv, _session(tmp_path, srv, auto_run=True) as s:
        s.submit("warm up the apple")
        assert s.wait(60) == "review"
        assert _steps(s) == 0
        said = [e.data.get("text", "") for e in s.bus.history() if e.kind is EventKind.MESSAGE]
        assert any(t.startswith("not running this plan") and "door" in t for t in said)


def test_llmhrc_run_yes_shows_why_and_does_not_run_an_infeasible_plan_unless_run_infeasible(tmp_path):
    # in skill mode the model picks "put the apple into the microwave" with its door shut (goal mode's search
    # never makes such a plan)
    put = json.dumps({"skills": [{"template": "put", "object": "apple", "destination": "microwave"}]})
    with RecordedServer([Reply(put)]) as srv:
        args = ["run", "warm up the apple", "--detector", "truth", "--base-url", srv.base_url, "--yes", "--json"]
        args += ["--mode", "skills"]
        args += ["--library", str(tmp_path / "lib.sqlite"), "--runs-dir", str(tmp_path)]
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 1, res.output
        doc = json.loads(res.stdout.strip().splitlines()[-1])
        assert doc["final"] == "review" and doc["blocked"]
        assert "not running this plan" in res.output and "--run-infeasible" in res.output
        assert "step started" not in res.output
        anyway = CliRunner().invoke(app, [*args, "--run-infeasible"])
    assert anyway.exit_code == 1  # it ran, as asked, and the shut door stopped it
    assert "step started" in anyway.output or "step failed" in anyway.output


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """A session holding a fitted demonstration of "open the oven" (two segments), not yet saved."""
    tmp = tmp_path_factory.mktemp("teach")
    with (
        RecordedServer([Reply(_answer("open_oven"))]) as srv,
        _session(tmp, srv, task="open_oven") as s,
    ):
        s.submit("open the oven")
        assert s.wait(60) == "review"
        s.approve()
        assert s.wait(120) == "needs_help"
        s.teach_start(None, "scripted")
        assert s.wait(120) == "teach_review", s.status().reason
        yield s, tmp / "lib.sqlite"


def test_a_bad_name_refuses_the_save_and_keeps_the_demonstration(taught):
    s, library = taught
    suggested = s.status().teach.names
    assert suggested == ["open_oven_handle", "open_oven_handle_ex"]
    for bad in ("../../etc/passwd", "x" * 300, "Open", "ok\n"):
        with pytest.raises(TeachSaveError, match="skill name"):
            s.teach_save({suggested[0]: bad})
        assert s.state == "teach_review" and s.status().teach.names == suggested
    with pytest.raises(TeachSaveError, match="no proposed skill is called 'nope'"):
        s.teach_save({"nope": "fine_name"})
    with pytest.raises(SessionError, match="both be saved as same_name"):
        s.teach_save({suggested[0]: "same_name", suggested[1]: "same_name"})
    with DMPLibrary.open(library) as lib:
        assert lib.names() == []  # nothing written by a refused save
        lib.save(lib_skill := _a_skill("pull_oven_handle"))
    with pytest.raises(SessionError, match="already has a skill 'pull_oven_handle'"):
        s.teach_save({suggested[0]: "pull_oven_handle"})
    with DMPLibrary.open(library, readonly=True) as lib:
        assert lib.load("pull_oven_handle").created == lib_skill.created  # untouched
    assert s.state == "teach_review" and s.proposal is not None
    s.teach_save({suggested[0]: "grab_oven_handle"})
    assert s.wait(120) == "done", s.status().reason
    with DMPLibrary.open(library, readonly=True) as lib:
        assert set(lib.names()) == {"pull_oven_handle", "grab_oven_handle", "open_oven_handle_ex"}
        assert lib.load("grab_oven_handle").sequence[0] == "dmp_publish(grab_oven_handle)"


def _a_skill(name: str):
    import numpy as np

    from llmhrc.core import Pose
    from llmhrc.dmp import CartesianDMP, PoseTrajectory
    from llmhrc.skills.dmp_library import StoredSkill

    t = np.linspace(0.0, 1.0, 40)
    demo = PoseTrajectory(t, np.stack([t, 0 * t, 0 * t], 1), np.tile([1.0, 0, 0, 0], (40, 1)), None)
    return StoredSkill(name, "a skill", "oven_handle", CartesianDMP().fit_trajectory(demo), demo, Pose((0, 0, 0)))


def test_discarding_with_nothing_to_discard_answers_at_once_and_changes_nothing(tmp_path):
    with RecordedServer([Reply(_answer("warm_up_apple"), delay_s=2.0)]) as srv, _session(tmp_path, srv) as s:
        s.submit("warm up the apple")
        t0 = time.monotonic()
        with pytest.raises(SessionError, match="nothing to discard"):
            s.teach_discard()  # during planning: once blocked 30 s and left needs_help with no plan
        assert time.monotonic() - t0 < 1.0
        assert s.wait(60) == "review" and s.status().plan is not None
        with pytest.raises(SessionError, match="nothing to discard"):
            s.teach_discard()
        with pytest.raises(SessionError, match="no demonstration"):
            s.teach_stop()
        assert s.state == "review"
