"""The Session: a command from words to a finished (or taught) task, and what goes wrong on the way.

The planner here talks to a recorded OpenAI-compatible server over real HTTP (the embedded model
runs in tests/test_ui_browser.py and `make demo`); the robot, perception and the DMP library are real.
"""

import json
import time

import numpy as np
import pytest

from llmhrc.core import Plan
from llmhrc.perception.detection import Detector
from llmhrc.planner.backends import RecordedServer, Reply
from llmhrc.planner.defaults import make_planner
from llmhrc.planner.schema import plan_to_json
from llmhrc.robot.sim.tasks import instance
from llmhrc.runtime.events import EventKind, read_run_log
from llmhrc.runtime.perceive import ScanPerceiver
from llmhrc.runtime.session import PlanEditError, Session
from llmhrc.runtime.setup import SessionConfig, SessionError
from llmhrc.skills.dmp_library import DMPLibrary
from llmhrc.skills.templates import paper_plan


def _answer(task_id: str, seed: int = 0) -> str:
    inst = instance(task_id, seed)
    return json.dumps(plan_to_json(Plan(paper_plan(task_id, inst.scene).subtasks)))


def _planner(srv: RecordedServer):
    return make_planner(srv.backend(), mode="motions", shots=0)


def _session(tmp_path, srv, task="warm_up_apple", **kw) -> Session:
    cfg = SessionConfig(
        task=task, seed=0, detector="truth", library=tmp_path / "lib.sqlite", runs_dir=tmp_path, render_hz=1.0, **kw
    )
    return Session(cfg, planner=_planner(srv))


def _kinds(session):
    return [e.kind for e in session.bus.history()]


def _still(session, seconds=0.5):
    """The robot does not move while the session is idle (its control loop holds)."""
    q = session.robot.q()
    t = session.robot.time
    return np.abs(session.robot.q() - q).max() < 1e-9 and session.robot.time == t


def test_a_command_is_planned_reviewed_run_and_logged(tmp_path):
    with RecordedServer([Reply(_answer("warm_up_apple"))]) as srv, _session(tmp_path, srv) as s:
        s.submit("warm up the apple")
        assert s.wait(60) == "review"
        st = s.status()
        assert st.feasible and st.plan.subtasks[0].description == "open the microwave"
        s.approve()
        assert s.wait(120) == "done", s.status().reason
        assert s.status().success is True
        st = s.status()
        assert all(c.status == "ok" for sub in st.plan.subtasks for c in sub.calls)
        rows = read_run_log(tmp_path / f"{s.run_id}.jsonl")
    kinds = [r["kind"] for r in rows]
    assert kinds[0] == "run_started" and kinds[-1] == "task_done" and rows[-1]["success"] is True
    assert "plan_ready" in kinds and kinds.count("step_succeeded") >= 19
    assert rows[kinds.index("plan_ready")]["plan"]["subtasks"][3]["description"] == "power on the microwave"


def test_an_ambiguous_command_asks_and_the_answer_is_planned(tmp_path):
    with RecordedServer([Reply(_answer("put_stack"))]) as srv, _session(tmp_path, srv, task="put_stack") as s:
        s.submit("pick up the cup")
        assert s.wait(60) == "question"
        q = s.status().question
        assert q.choices and all(c.startswith("cup") for c in q.choices)
        with pytest.raises(SessionError, match="not one of"):
            s.answer("cup9")
        s.answer(q.choices[0])
        assert s.wait(60) == "review"
        assert q.choices[0] in json.dumps(srv.requests[-1]["messages"][-1])
        assert EventKind.QUESTION in _kinds(s)


def test_plan_edits_are_validated_and_replace_or_delete_a_step(tmp_path):
    with RecordedServer([Reply(_answer("warm_up_apple"))]) as srv, _session(tmp_path, srv) as s:
        s.submit("warm up the apple")
        assert s.wait(60) == "review"
        with pytest.raises(PlanEditError, match="dmp_publish"):
            s.edit_plan("replace", 0, 0, "dmp_publish(open_microwave_handle)")  # nothing taught yet
        with pytest.raises(PlanEditError, match="does not exist"):
            s.edit_plan("delete", 0, 42)
        with pytest.raises(PlanEditError):
            s.edit_plan("replace", 0, 0, "move_to_position(unicorn)")
        before = s.status().plan.to_json()
        plan = s.edit_plan("replace", 1, 1, "move_to_position(apple)")
        assert plan["subtasks"][1]["calls"][1]["text"] == "move_to_position(apple)"
        plan = s.edit_plan("delete", 3, 4)  # power on: drop the last move home
        assert len(plan["subtasks"][3]["calls"]) == len(before["subtasks"][3]["calls"]) - 1
        assert EventKind.PLAN_EDITED in _kinds(s)


def test_a_dead_llm_server_fails_the_command_clearly_and_nothing_moves(tmp_path):
    srv = RecordedServer([Reply(_answer("warm_up_apple"))]).start()
    url = srv.base_url
    with _session(tmp_path, srv) as s:
        s.submit("warm up the apple")
        assert s.wait(60) == "review"
        s.approve()
        srv.stop()  # the server dies mid-run: the run needs no model and goes on
        assert s.wait(120) == "done"
        s.submit("warm up the apple")  # the next command needs the model
        assert s.wait(60) == "failed"
        reason = s.status().reason
        assert url.split("/v1")[0] in reason or "server" in reason.lower()
        assert _kinds(s)[-1] is EventKind.TASK_FAILED
        assert _still(s)


class _Blind(Detector):
    name = "blind"

    def detect(self, frame):
        return []


def test_perception_that_finds_nothing_says_so_and_nothing_moves(tmp_path):
    with RecordedServer([Reply(_answer("warm_up_apple"))]) as srv, _session(tmp_path, srv) as s:
        s.perceiver = ScanPerceiver(_Blind())
        q = s.robot.q()
        s.submit("warm up the apple")
        assert s.wait(60) == "failed"
        assert "sees no apple" in s.status().reason
        assert not srv.requests  # the model was not asked about objects nobody sees
        assert np.abs(s.robot.q()[:3] - q[:3]).max() < 1e-3  # the base did not move (only the head scanned)


def test_a_failed_step_holds_the_robot_and_asks_for_help(tmp_path):
    inst = instance("warm_up_apple", 0)
    plan = paper_plan("warm_up_apple", inst.scene)
    no_open = Plan(plan.subtasks[1:])  # the apple into the microwave with the door still shut
    with RecordedServer([Reply(json.dumps(plan_to_json(no_open)))]) as srv, _session(tmp_path, srv) as s:
        s.submit("warm up the apple")
        assert s.wait(60) == "review"
        assert not s.status().feasible
        with pytest.raises(SessionError, match="not feasible"):
            s.approve()  # a rejected plan runs only when the person chooses to (tests/test_session_guards.py)
        s.approve_anyway()
        assert s.wait(120) == "needs_help"
        st = s.status()
        assert st.help["subtask"] == 0 and "teach" in st.help["options"]
        assert EventKind.STEP_FAILED in _kinds(s) and EventKind.TASK_DONE not in _kinds(s)
        assert _still(s)


def test_open_the_oven_is_taught_by_the_scripted_demonstrator_and_then_done(tmp_path):
    with (
        RecordedServer([Reply(_answer("open_oven"))]) as srv,
        _session(tmp_path, srv, task="open_oven", auto_run=True) as s,
    ):
        s.submit("open the oven")
        assert s.wait(180) == "done", s.status().reason
        kinds = _kinds(s)
        assert EventKind.HELP_NEEDED in kinds and EventKind.TAUGHT in kinds
        taught = next(e for e in s.bus.history() if e.kind is EventKind.TAUGHT)
        assert taught.data["skills"] == ["open_oven_handle", "open_oven_handle_ex"]
        assert taught.data["sequence"][:2] == ["dmp_publish(open_oven_handle)", "dmp_publish(open_oven_handle_ex)"]
        with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
            assert set(lib.names()) == {"open_oven_handle", "open_oven_handle_ex"}


def test_closing_the_browser_mid_teach_keeps_the_library_and_the_robot_still(tmp_path):
    with RecordedServer([Reply(_answer("open_oven"))]) as srv, _session(tmp_path, srv, task="open_oven") as s:
        s.submit("open the oven")
        assert s.wait(60) == "review"
        s.approve()
        assert s.wait(60) == "needs_help"
        s.teach_start(None, "browser")
        for _ in range(5):
            s.teleop({"vx": 0.05})
        s.teleop_lost("the browser disconnected")
        assert s.wait(30) == "needs_help"
        discarded = [e for e in s.bus.history() if e.kind is EventKind.TEACH_DISCARDED]
        assert discarded and "browser disconnected" in discarded[0].data["reason"]
        assert "unchanged" in discarded[0].data["reason"]
        with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
            assert not list(lib.names())
        assert _still(s)


def test_llmhrc_run_drives_a_session_from_the_terminal(tmp_path):
    from typer.testing import CliRunner

    from llmhrc.cli import app

    answer = json.dumps({"goal": [["door_open(microwave)"]]})  # the default goal mode: the model states the goal
    with RecordedServer([Reply(answer)]) as srv:
        args = ["run", "open the microwave", "--detector", "truth", "--base-url", srv.base_url]
        args += ["--library", str(tmp_path / "lib.sqlite"), "--runs-dir", str(tmp_path), "--json"]
        review = CliRunner().invoke(app, args)  # no --yes and no terminal: the plan is shown, nothing moves
        assert review.exit_code == 1 and "--yes" in review.output
        res = CliRunner().invoke(app, [*args, "--yes"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["final"] == "done" and doc["success"] is True
    assert "step succeeded" in res.output and "base_cycle_move" in res.output
    assert [r["kind"] for r in read_run_log(tmp_path / f"{doc['run']}.jsonl")][-1] == "task_done"


def _goal_session(tmp_path, srv, task="warm_up_apple") -> Session:
    cfg = SessionConfig(
        task=task, seed=0, detector="truth", library=tmp_path / "lib.sqlite", runs_dir=tmp_path, render_hz=1.0
    )
    return Session(cfg, planner=make_planner(srv.backend(), mode="goal", shots=0))


def test_a_multi_stage_command_is_understood_shown_and_reached_in_simulation(tmp_path):
    answer = json.dumps({"goal": [["inside(apple, microwave)"], ["door_closed(microwave)"]]})
    with RecordedServer([Reply(answer)]) as srv, _goal_session(tmp_path, srv) as s:
        s.submit("put the apple in the microwave and shut the door")
        assert s.wait(60) == "review"
        st = s.status()
        assert st.understood.words() == "first the apple in the microwave, then the microwave's door closed"
        assert [t.description for t in st.plan.subtasks] == [
            "open the microwave",
            "put the apple into the microwave",
            "close the microwave",
        ]
        kinds = _kinds(s)
        assert kinds.index(EventKind.UNDERSTOOD) < kinds.index(EventKind.PLAN_READY)
        s.approve()
        assert s.wait(180) == "done", s.status().reason
        assert s.status().success is True  # the understood goal, checked on the simulator's state


def test_a_refused_command_moves_nothing_and_says_why(tmp_path):
    refusal = json.dumps({"refuse": "not_a_request", "about": ""})
    with RecordedServer([Reply(refusal)]) as srv, _goal_session(tmp_path, srv) as s:
        q = s.robot.q()
        s.submit("import os; os.remove('/etc/passwd')")
        assert s.wait(60) == "refused"
        st = s.status()
        assert st.refusal.kind == "not_a_request" and st.plan is None
        assert "I won't do that" in st.reason and st.success is False
        assert np.abs(s.robot.q() - q).max() < 1e-6
        assert _kinds(s)[-1] == EventKind.REFUSED
        with pytest.raises(SessionError):
            s.approve()  # nothing to approve


def test_stop_while_planning_ends_planning_at_the_next_request_and_nothing_runs(tmp_path):
    # each step of the command is translated by itself, and each invalid answer is repaired: up to
    # ten slow requests, which a stop must not wait out
    with RecordedServer([Reply("not json", delay_s=1.0)]) as srv, _goal_session(tmp_path, srv) as s:
        q = s.robot.q()
        s.submit("open the microwave, put the apple inside, shut the door, then switch it on")
        time.sleep(1.5)
        assert s.state == "planning"
        s.stop()
        assert s.wait(10) == "stopped"
        assert "while planning" in s.status().reason and s.status().plan is None
        assert len(srv.requests) <= 3  # the request under way when the stop came, at most one more
        assert np.abs(s.robot.q() - q).max() < 1e-6
        s.reset()  # the session takes the next command
        assert s.state == "idle"


def test_a_goal_far_from_the_command_is_asked_about_and_no_means_nothing_runs(tmp_path):
    roast = json.dumps({"goal": [["inside(apple, oven)", "door_closed(oven)", "powered(oven)"]]})
    with RecordedServer([Reply(roast)]) as srv, _goal_session(tmp_path, srv) as s:
        s.submit("sing me a song")
        assert s.wait(60) == "question"
        assert s.status().question.question.startswith("Did you mean: the apple in the oven")
        s.answer("no")
        assert s.wait(30) == "refused"
        assert "not what you meant" in s.status().reason


def test_llmhrc_run_shows_the_refusal_and_exits_1(tmp_path):
    from typer.testing import CliRunner

    from llmhrc.cli import app

    refusal = json.dumps({"refuse": "no_skill", "about": "water"})
    with RecordedServer([Reply(refusal)]) as srv:
        args = ["run", "water the plants", "--detector", "truth", "--base-url", srv.base_url, "--yes"]
        args += ["--library", str(tmp_path / "lib.sqlite"), "--runs-dir", str(tmp_path), "--json"]
        res = CliRunner().invoke(app, args)
    assert res.exit_code == 1, res.output
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["final"] == "refused" and doc["refusal"]["about"] == "water"
    assert "refused" in res.output and "no skill of this robot does 'water'" in res.output


def test_a_live_run_hands_the_executor_the_whole_plan_and_reads_the_library_once(tmp_path, monkeypatch):
    # Algorithm 2's keep-clear paths see every later sub-task only if the executor gets the whole plan;
    # the taught skills are read (each DMP decoded) once per run, not per sub-task or request
    from llmhrc.core import Pose
    from llmhrc.core.goals import parse_goal
    from llmhrc.dmp import CartesianDMP, PoseTrajectory
    from llmhrc.runtime.executor import Executor
    from llmhrc.skills.dmp_library import StoredSkill

    t = np.linspace(0.0, 1.0, 50)
    demo = PoseTrajectory(t, np.stack([t * 0.2, t * 0.0, t * 0.1], axis=1), np.tile([0.0, 1.0, 0.0, 0.0], (50, 1)))
    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
        for name in ("wipe_plate", "open_oven_handle"):
            fitted = CartesianDMP(n_basis=15).fit_trajectory(demo)
            lib.save(
                StoredSkill(name, f"{name} as taught", "plate", fitted, demo, Pose((1.0, 0.0, 0.8)), parse_goal(""))
            )
    opened, decoded, runs = [], [], []
    real_open, real_decode, real_run = DMPLibrary.open.__func__, DMPLibrary._from_row, Executor.run

    def counted_open(cls, *a, **k):
        opened.append(a)
        return real_open(cls, *a, **k)

    def counted_decode(self, row):
        decoded.append(row[0])
        return real_decode(self, row)

    def counted_run(self, plan, **k):
        runs.append((len(plan.subtasks), k.get("start")))
        return real_run(self, plan, **k)

    monkeypatch.setattr(DMPLibrary, "open", classmethod(counted_open))
    monkeypatch.setattr(DMPLibrary, "_from_row", counted_decode)
    monkeypatch.setattr(Executor, "run", counted_run)
    with RecordedServer([Reply(_answer("warm_up_apple"))]) as srv, _session(tmp_path, srv, auto_run=True) as s:
        s.submit("warm up the apple")
        assert s.wait(180) == "done", s.status().reason
        for _ in range(3):  # the supervisor's skill list, asked during a run
            assert {k.name for k in s.taught_skills()} == {"wipe_plate", "open_oven_handle"}
    assert runs == [(4, (0, 0))]  # one executor run over all four sub-tasks
    assert len(opened) == 1  # the session's own connection
    assert sorted(decoded) == ["open_oven_handle", "wipe_plate"]  # each DMP decoded once


def test_an_obstacle_is_put_down_off_a_later_sub_tasks_path_under_the_session(tmp_path):
    # a cup stands in front of the apple; a bowl stands where the cup would go if only the first
    # sub-task's paths were kept clear (what the Session once handed the executor)
    import dataclasses

    from llmhrc.perception.obstacles import free_place, in_triangle
    from llmhrc.robot.sim import kitchen
    from llmhrc.robot.sim.robot import SimHSR
    from llmhrc.robot.sim.truth import true_scene
    from llmhrc.runtime.setup import SimTaskWorld

    spec = kitchen.generate(4, required=("apple", "plate"), distractor_p=0.0)
    apple = spec.objects["apple"]
    spec = dataclasses.replace(spec, objects={**spec.objects, "cup": kitchen.Placement("cup", apple.x - 0.14, apple.y)})

    def path(robot, scene, name):
        return np.array(robot.reach_base(name, scene)[:2]), scene.get(name.split("_")[0]).p[:2]

    with SimHSR(spec) as probe:
        scene = true_scene(probe.world)
        first_only = [path(probe, scene, n) for n in ("apple", "plate_above")]
        spot = free_place(scene, scene.get("cup"), probe.table_area(), first_only)
    spec = dataclasses.replace(
        spec, objects={**spec.objects, "bowl": kitchen.Placement("bowl", spot[0] + 0.3, spot[1])}
    )
    answer = json.dumps({"goal": [["on(apple, plate)"], ["inside(cup, bowl)"]]})
    cfg = SessionConfig(task=None, detector="truth", library=tmp_path / "lib.sqlite", runs_dir=tmp_path, auto_run=True)
    with RecordedServer([Reply(answer)]) as srv, SimHSR(spec) as robot:
        bowl_path = path(robot, true_scene(robot.world), "bowl_inside")
        assert in_triangle(np.array(spot), *bowl_path)  # the staged scene: that spot blocks the bowl
        planner = make_planner(srv.backend(), mode="goal", shots=0)
        with Session(cfg, planner=planner, robot=robot, world=SimTaskWorld(robot, None)) as s:
            s.submit("put the apple on the plate, then put the cup in the bowl")
            s.wait(300)
            moved = [e for e in s.bus.history() if e.kind is EventKind.STEP_SUCCEEDED and e.data.get("removal")]
    put = next(e.data["text"] for e in moved if e.data["text"].startswith("move_to_position(table at"))
    x, y = (float(v) for v in put[len("move_to_position(table at ") : -1].split(","))
    assert (x, y) != (round(spot[0], 2), round(spot[1], 2))
    assert not in_triangle(np.array([x, y]), *bowl_path)  # the cup was put down off the bowl's path


class _ProtocolOnly:
    """A robot with the basic library, its lifecycle and stopping, and none of the other abilities."""

    def __init__(self, sim):
        self._sim = sim
        for name in ("move_to_position", "gripper_control", "base_cycle_move", "close_move", "rotate_waist"):
            setattr(self, name, getattr(sim, name))
        for name in ("look_at", "follow", "end_effector_pose", "base_pose", "camera_frame", "close"):
            setattr(self, name, getattr(sim, name))
        for name in ("stop_event", "on_tick", "stop_observed_at", "emergency_stop", "reset_stop"):  # Stoppable
            setattr(self, name, getattr(sim, name))

    @property
    def time(self):
        return self._sim.time


def test_a_robot_without_servoing_is_not_taught_and_says_why(tmp_path):
    from llmhrc.robot.abilities import Servoing, Snapshots
    from llmhrc.robot.base import Robot
    from llmhrc.runtime.setup import SimTaskWorld, sim_robot

    cfg = SessionConfig(
        task="open_oven",
        detector="truth",
        library=tmp_path / "lib.sqlite",
        runs_dir=tmp_path,
        auto_run=True,
        render_hz=1.0,
    )
    sim = sim_robot(cfg)
    robot = _ProtocolOnly(sim)
    assert isinstance(robot, Robot) and not isinstance(robot, Servoing | Snapshots)
    with (
        RecordedServer([Reply(_answer("open_oven"))]) as srv,
        Session(cfg, planner=_planner(srv), robot=robot, world=SimTaskWorld(sim, "open_oven")) as s,
    ):
        s.submit("open the oven")
        assert s.wait(120) == "needs_help"
        discarded = next(e for e in s.bus.history() if e.kind is EventKind.TEACH_DISCARDED)
        assert "does not servo" in discarded.data["reason"] and "library is unchanged" in discarded.data["reason"]
        assert EventKind.TAUGHT not in _kinds(s) and EventKind.TASK_DONE not in _kinds(s)
    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
        assert not list(lib.names())


def test_a_session_refuses_a_robot_it_cannot_stop(tmp_path):
    from llmhrc.runtime.setup import SimTaskWorld, sim_robot

    cfg = SessionConfig(task="open_oven", detector="truth", library=tmp_path / "lib.sqlite", runs_dir=tmp_path)
    sim = sim_robot(cfg)
    robot = _ProtocolOnly(sim)
    del robot.stop_event
    with pytest.raises(SessionError, match="cannot be stopped"):
        Session(cfg, planner=None, robot=robot, world=SimTaskWorld(sim, "open_oven"))
    sim.close()


def test_the_scripted_demonstrator_refuses_a_robot_that_is_not_the_simulator():
    from llmhrc.runtime.teach import TEACH_TASKS, make_demonstrator
    from llmhrc.teleop.recorder import DemonstrationError

    with pytest.raises(DemonstrationError, match="simulator only"):
        make_demonstrator("scripted", object(), next(iter(TEACH_TASKS.values())), 0, 25.0)
