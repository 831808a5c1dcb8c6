"""A Session: one robot, its perception, the planner, the DMP library and the current run.

The terminal (``llmhrc run``) and the web supervisor (``llmhrc serve``) drive the same object.
Every request returns at once; the work (perceive + plan, run, teach) happens in one worker
thread, which alone touches the robot, and reports through ``bus``. The flow of one command:

``submit`` → perceive, plan → ``question`` (``answer`` it) or ``review`` (``edit_plan``,
``approve``) → ``running`` (``pause`` / ``resume`` / ``stop`` / ``estop``) → ``done`` or
``needs_help``: a step failed, or the feasibility check said the basic library cannot do the next
sub-task. Then ``teach_start`` (teleoperate; the scripted demonstrator stands in for a person) →
``teach_stop`` (fitted, with suggested names) → ``teach_save`` (the skills go into the library, the
sub-task's sequence is updated in the plan) → the run resumes. ``auto_run`` (``--yes``) approves
plans and, with the scripted demonstrator, teaches where the library falls short.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from llmhrc.core import LlmhrcError, Plan, Scene, SubTask
from llmhrc.core.camera import CameraFrame
from llmhrc.core.goals import Goal, Predicate
from llmhrc.core.paths import data_home
from llmhrc.core.text import command_text
from llmhrc.planner.ambiguity import Clarification, with_choice
from llmhrc.planner.confirm import CONFIRM, YES
from llmhrc.planner.feasibility import Verdict, check
from llmhrc.planner.planner import Planner
from llmhrc.planner.understanding import Refusal, Understood
from llmhrc.planner.validate import validate
from llmhrc.robot.abilities import Servoing, Snapshots, Stoppable, StreamsFrames, hold_still, settle
from llmhrc.robot.base import Robot
from llmhrc.runtime.control import RunControl, StoppedError
from llmhrc.runtime.events import EventBus, EventKind, RunLog, new_run_id
from llmhrc.runtime.executor import Executor
from llmhrc.runtime.perceive import ScanPerceiver, TruthPerceiver, recall_hidden
from llmhrc.runtime.session_views import (
    QuestionView,
    SessionStatus,
    annotated_scan,
    jpeg,
    plan_view,
    track_step,
)
from llmhrc.runtime.setup import (
    DEMONSTRATORS,
    SessionConfig,
    SessionError,
    SimTaskWorld,
    TaskWorld,
    make_perceiver,
    sim_robot,
)
from llmhrc.runtime.states import State
from llmhrc.runtime.stereo_view import StereoView
from llmhrc.runtime.teach import (
    TeachProposal,
    fit_demonstration,
    make_demonstrator,
    record_demonstration,
    save_proposal,
    teach_task_for,
)
from llmhrc.runtime.worker import Worker
from llmhrc.skills.dmp_library import (
    DMPLibrary,
    DMPLibraryError,
    DMPLibraryReadOnlyError,
    StoredSkill,
    check_name,
    repeated_names,
)
from llmhrc.skills.learned import LearnedSkill
from llmhrc.teleop.devices import BrowserTeleoperator, Teleoperator
from llmhrc.teleop.recorder import DemonstrationError
from llmhrc.teleop.vr import VRTeleoperator, WithVR, parse_vr_message


class PlanEditError(SessionError):
    """A plan edit that does not parse or validate; the plan is unchanged."""


class TeachSaveError(SessionError, ValueError):
    """A save request that can never work as sent (a bad name); the demonstration is kept."""


class Session:
    """See the module docstring. ``planner``: inject one (default: the embedded model's). ``robot`` and
    ``world``: the robot to run on and what is known of its task (default: the simulated HSR in the
    configured task's kitchen, and the simulator's knowledge of it); a robot given needs its world."""

    def __init__(
        self,
        config: SessionConfig | None = None,
        *,
        planner: Planner | None = None,
        robot: Robot | None = None,
        world: TaskWorld | None = None,
    ) -> None:
        self.config = cfg = config or SessionConfig()
        if robot is not None and world is None:
            raise SessionError("a Session given its own robot needs its TaskWorld too (what the camera cannot see)")
        if cfg.demonstrator not in DEMONSTRATORS:
            raise SessionError(f"unknown demonstrator {cfg.demonstrator!r}: use one of {', '.join(DEMONSTRATORS)}")
        self.perceiver = make_perceiver(cfg.detector, cfg.weights)
        if robot is None:
            sim = sim_robot(cfg)
            robot, world = sim, world if world is not None else SimTaskWorld(sim, cfg.task)
        assert world is not None
        if not isinstance(robot, Stoppable):
            raise SessionError(
                "this robot cannot be stopped from the supervisor (it lacks robot.abilities.Stoppable: "
                "stop_event, on_tick, emergency_stop); a Session runs only a robot it can stop"
            )
        self.robot: Robot = robot
        self.world: TaskWorld = world
        if isinstance(self.perceiver, TruthPerceiver):  # the truth is the task world's, whatever the robot
            self.perceiver.source = self.world.known_scene
        self.bus = EventBus()
        try:  # opened once; the worker and the requests use it in turn, under the session's lock
            self.library = DMPLibrary.open(cfg.library, any_thread=True)
        except DMPLibraryReadOnlyError as e:  # its skills are still used; saving a demonstration says why not
            self.library = DMPLibrary.open(cfg.library, readonly=True, any_thread=True)
            self.bus.emit(EventKind.MESSAGE, text=f"{e}; taught skills cannot be saved in this session")
        self.control = RunControl(realtime=cfg.realtime)
        self.frames: list[np.ndarray] = []
        self._frame: np.ndarray | None = None
        if isinstance(self.robot, StreamsFrames):
            self.robot.on_frame.append(self._on_frame)
        self.stereo = StereoView(self.robot, lambda: self._frame)  # a person in VR: what they see
        self.control.while_held.append(self.stereo.step_while_held)  # and where they look at a pause
        self._planner = planner
        self._owns_backend = planner is None
        self.runs_dir = cfg.runs_dir or data_home() / "runs"
        self._lock = threading.RLock()
        self._worker = Worker("llmhrc-session", self._on_crash)
        self.state = State.IDLE
        self.command = ""
        self.run_id = ""
        self.log: RunLog | None = None
        self.plan: Plan | None = None
        self.verdict: Verdict | None = None
        self.question: Clarification | None = None
        self.understood: Understood | None = None
        self.refusal: Refusal | None = None
        self._facts: tuple[Predicate, ...] = ()  # known at planning time besides the scene (knobs, doors)
        self.help: dict[str, Any] | None = None
        self.success: bool | None = None
        self.reason = ""
        self.proposal: TeachProposal | None = None
        self._teaching: int | None = None
        self._teleop: BrowserTeleoperator | None = None
        self._vr: VRTeleoperator | None = None
        self._lost = ""
        self._status: dict[tuple[int, int], str] = {}
        self._snapshots: dict[int, object] = {}  # before each sub-task, where the robot can snapshot
        self._taught: set[int] = set()
        self._anyway = False  # the person chose to run a plan the feasibility check rejected
        self._resume_at: tuple[int, int] = (0, 0)
        self._last_scene: Scene | None = None  # the latest perceived scene
        self._plan_scene: Scene | None = None  # the scene the plan was made (and is checked) in
        self._taught_skills: list[StoredSkill] | None = None  # the library's skills, decoded once
        self._taught_version = -1  # the library's data_version they were read at
        self.bus.subscribe(self._track)
        self._start(lambda: self._on_frame(self.robot.camera_frame()))
        self.wait(60.0)

    # ------------------------------------------------------------------ planner, library

    @property
    def planner(self) -> Planner:
        if self._planner is None:
            from llmhrc.planner.backends import make_backend
            from llmhrc.planner.defaults import make_planner

            self._planner = make_planner(make_backend(), self._learned())
        return self._planner

    def taught_skills(self) -> list[StoredSkill]:
        """The DMP library's skills: read (and each DMP decoded) once, again only after the file changed."""
        with self._lock:
            version = self.library.version()
            if self._taught_skills is None or version != self._taught_version:
                self._taught_skills, self._taught_version = self.library.skills(), version
            return list(self._taught_skills)

    def _learned(self) -> list[LearnedSkill]:
        return [s.to_learned() for s in self.taught_skills()]

    def _skills(self) -> dict[str, StoredSkill]:
        return {s.name: s for s in self.taught_skills()}

    # ------------------------------------------------------------------ requests

    def submit(self, command: str) -> None:
        """Perceive and plan ``command`` (then ask, or put the plan up for review, or run it)."""
        command = command_text(command)
        with self._lock:
            self._require_idle("a new command")
            if self.control.emergency:
                raise SessionError("the emergency stop is engaged: reset it (after checking the robot) first")
            self._new_run(command)
            self._start(self._plan_work, self.command)

    def answer(self, choice: str) -> None:
        """Answer the planner's question with one of its choices; planning goes on."""
        with self._lock:
            if self.state != State.QUESTION or self.question is None:
                raise SessionError("there is no question to answer")
            if choice not in self.question.choices:
                raise SessionError(f"{choice!r} is not one of {', '.join(self.question.choices)}")
            q, self.question = self.question, None
            if q.cls == CONFIRM:
                if choice == YES:
                    self._start(self._plan_work, self.command, q.understood)
                else:
                    self._refuse(Refusal("not_meant", "", self.command))
                return
            self._start(self._plan_work, with_choice(self.command, q, choice))

    def approve(self) -> None:
        """Run the plan under review (never one the feasibility check rejects: see :meth:`approve_anyway`)."""
        with self._lock:
            if self.state not in (State.REVIEW, State.NEEDS_HELP) or self.plan is None:
                raise SessionError(f"no plan to run (the session is {self.state})")
            blocked = self._blocked() if self.state == State.REVIEW else None
            if blocked:
                raise SessionError(
                    f"the plan is not feasible: {blocked}. Edit the plan or give another command; to run it all the "
                    "same, choose 'Run anyway' (`llmhrc run --run-infeasible`)"
                )
            self._start(self._run_work, self._resume_at)

    def approve_anyway(self) -> None:
        """Run what the feasibility check doubts all the same: the plan under review, or the sub-task waiting."""
        with self._lock:
            if self.state not in (State.REVIEW, State.NEEDS_HELP) or self.plan is None:
                raise SessionError("nothing is waiting for a decision")
            if self.state == State.REVIEW:
                self._anyway = True
                self.bus.emit(
                    EventKind.MESSAGE,
                    text=f"running a plan the feasibility check rejected, as asked: {self._blocked() or 'no reason'}",
                )
            else:
                self._taught.add(self._resume_at[0])
            self._start(self._run_work, self._resume_at)

    def retry(self) -> None:
        """Run the failed step again."""
        self.approve()

    def skip(self) -> None:
        """Go on after the failed step."""
        with self._lock:
            if self.state != State.NEEDS_HELP or self.plan is None:
                raise SessionError("nothing to skip: no step has failed")
            i, j = self._resume_at
            nxt = (i, j + 1) if j + 1 < len(self.plan.subtasks[i].calls) else (i + 1, 0)
            self._start(self._run_work, nxt)

    def pause(self) -> None:
        with self._lock:
            if self.state not in (State.RUNNING, State.TEACHING):
                raise SessionError(f"nothing to pause (the session is {self.state})")
            self.control.pause()
            self.state = State.PAUSED
            self.bus.emit(EventKind.PAUSED, sim_time=round(self.robot.time, 3))

    def resume(self) -> None:
        with self._lock:
            if self.state != State.PAUSED:
                raise SessionError(f"nothing to resume (the session is {self.state})")
            self.state = State.TEACHING if self._teaching is not None else State.RUNNING
            self.control.resume()
            self.bus.emit(EventKind.RESUMED, sim_time=round(self.robot.time, 3))

    def stop(self) -> None:
        """Controlled stop: the robot holds where it is and the run ends."""
        self.control.stop()

    def estop(self) -> None:
        """Emergency stop: hold at once; no motion until ``reset``."""
        self.control.emergency_stop()
        with self._lock:
            if not self._worker.busy:
                self.state = State.ESTOPPED
                self.bus.emit(EventKind.ESTOPPED, latency_ms=None)

    def reset(self) -> None:
        """Clear a stop or an e-stop; the robot may move again (the plan stays for ``approve``)."""
        with self._lock:
            if self._worker.busy:
                raise SessionError("the run is still ending; reset once it has stopped")
            self.control.reset()
            if self.state in (State.STOPPED, State.ESTOPPED):
                self.state = State.REVIEW if self.plan is not None else State.IDLE
            self.bus.emit(EventKind.MESSAGE, text="stop cleared: the robot may move again")

    def edit_plan(self, kind: str, subtask: int, call: int | None = None, new: str | None = None) -> dict[str, Any]:
        """Replace or delete a step (the paper's Fig. 5 edits); the edited plan is validated.

        ``new`` is one motion call as text, e.g. ``dmp_publish(open_oven_handle)``.
        """
        from llmhrc.planner.code import parse_code
        from llmhrc.skills import library_with

        with self._lock:
            if self.plan is None:
                raise PlanEditError("there is no plan to edit: submit a command first")
            if self.state in (State.RUNNING, State.TEACHING, State.PLANNING):
                raise PlanEditError(f"pause the run before editing the plan (it is {self.state})")
            if not 0 <= subtask < len(self.plan.subtasks):
                raise PlanEditError(f"sub-task {subtask} does not exist (the plan has {len(self.plan.subtasks)})")
            st = self.plan.subtasks[subtask]
            calls = list(st.calls)
            if kind not in ("replace", "delete", "insert"):
                raise PlanEditError(f"unknown edit {kind!r}: use replace, delete or insert")
            if kind != "insert" and (call is None or not 0 <= call < len(calls)):
                raise PlanEditError(f"step {call} of sub-task {subtask} does not exist ({len(calls)} steps)")
            learned = self._learned()
            if kind in ("replace", "insert"):
                if not new:
                    raise PlanEditError(f"{kind} needs the new motion call, e.g. dmp_publish(open_oven_handle)")
                try:
                    parsed = parse_code(new, list(library_with(learned))).calls()
                except LlmhrcError as e:
                    raise PlanEditError(f"cannot read {new!r} as a motion call: {e}") from None
                if len(parsed) != 1:
                    raise PlanEditError(f"give exactly one motion call, not {len(parsed)}")
                at = len(calls) if call is None else call
                if kind == "replace":
                    old = str(calls[at])
                    calls[at] = parsed[0]
                else:
                    old = ""
                    calls.insert(at, parsed[0])
            else:
                old = str(calls.pop(call))  # type: ignore[arg-type]
            plan = Plan(
                tuple(
                    SubTask(s.description, tuple(calls)) if k == subtask else s
                    for k, s in enumerate(self.plan.subtasks)
                ),
                self.plan.goal,
            )
            scene = self._scene()
            problems = validate(plan, scene, learned)
            if problems:
                raise PlanEditError("the edited plan does not validate: " + "; ".join(problems))
            self.plan = plan
            self.verdict = check(plan, scene, open_doors=self._open_doors(), learned=learned, facts=self._facts)
            self._status = {}
            edit = {"kind": kind, "subtask": subtask, "call": call, "old": old, "new": new or ""}
            self.bus.emit(EventKind.PLAN_EDITED, edit=edit, plan=self._plan_json(), feasible=self.verdict.feasible)
            return self._plan_json()

    # teaching ------------------------------------------------------------------------------

    def teach_start(self, subtask: int | None = None, demonstrator: str | None = None) -> None:
        """Teach sub-task ``subtask`` (default: the one that needs help) by demonstration."""
        who = demonstrator or self.config.demonstrator
        if who not in DEMONSTRATORS:
            raise SessionError(f"unknown demonstrator {who!r}: use one of {', '.join(DEMONSTRATORS)}")
        with self._lock:
            if (
                self.state not in (State.NEEDS_HELP, State.REVIEW, State.STOPPED, State.DONE, State.FAILED)
                or self.plan is None
            ):
                raise SessionError(f"teach when a step needs help or a plan is under review (now: {self.state})")
            k = self._resume_at[0] if subtask is None else subtask
            if not 0 <= k < len(self.plan.subtasks):
                raise SessionError(f"sub-task {k} does not exist")
            task = teach_task_for(self.plan.subtasks[k].description)
            if task is None:
                raise SessionError(f"'{self.plan.subtasks[k].description}' cannot be taught here")
            self._teaching = k
            self._teleop = BrowserTeleoperator() if who == "browser" else None
            self._vr = VRTeleoperator() if who == "browser" else None
            self.control.reset()
            self._start(self._teach_work, k, who)
            self.state = State.TEACHING  # teleop messages are taken from now on

    def teleop(self, message: str | bytes | dict) -> None:
        """One teleoperation message from the browser (see ``teleop.devices.parse_message``)."""
        t = self._teleop
        if t is None or self.state not in (State.TEACHING, State.PAUSED):
            raise SessionError("not teaching with the browser: start teaching first")
        t.feed(message)

    def vr(self, message: str | bytes | dict) -> dict[str, Any]:
        """One message from a headset in the page (see ``teleop.vr``): while teaching with the browser
        it drives the robot; at any time it keeps the stereo view rendering. Returns whether it drove
        and the number of the latest stereo pair.

        Raises:
            TeleopMessageError: a malformed message (nothing changes).
        """
        vr = self._vr
        driving = vr is not None and self.state in (State.TEACHING, State.PAUSED)
        msg = vr.feed(message) if driving and vr is not None else parse_vr_message(message)
        if msg.active:
            self.stereo.touch(msg.look if msg.tracked else None)
        return {"driving": driving, "frame": self.stereo.count}

    def teleop_lost(self, why: str = "the browser disconnected") -> None:
        """The teleoperating browser went away mid-teach: the hand stops, nothing is saved."""
        if self._teleop is None or self._teaching is None or self.state not in (State.TEACHING, State.PAUSED):
            return
        self._lost = why
        self.control.stop()

    def teach_stop(self) -> dict[str, Any]:
        """End the demonstration (browser: as its 'done'); returns the proposal once fitted."""
        if self._teaching is None and self.proposal is None:
            raise SessionError(f"no demonstration to stop: start teaching first (the session is {self.state})")
        if self._teleop is not None and self.state == State.TEACHING:
            self._teleop.feed({"done": True})
        self._wait_state((State.TEACH_REVIEW, State.NEEDS_HELP, State.FAILED, State.STOPPED), 30.0)
        if self.proposal is None:
            raise SessionError(f"no demonstration to save: {self.reason or 'teaching did not finish'}")
        return self.proposal.to_dict()

    def teach_save(self, names: dict[str, str] | None = None, replace: bool = False) -> dict[str, Any]:
        """Save the taught skills (``names``: {suggested: chosen}), update the plan, resume the run.

        Every name is checked before anything is written, and all segments are saved in one transaction:
        a bad name is a :class:`TeachSaveError`; two segments of one name, or a chosen name that another
        skill of the library already has (unless ``replace``), a :class:`SessionError`. Either way the
        demonstration is kept for another try. A suggested name that is already in the library is the
        same skill taught again, and replaces it.
        """
        with self._lock:
            if self.state != State.TEACH_REVIEW or self.proposal is None or self._teaching is None:
                raise SessionError("nothing to save: teach a sub-task first")
            proposal = self._checked_proposal(names or {}, replace)
            k = self._teaching
            self._teaching = None
            self._start(self._save_work, k, proposal)
            return proposal.to_dict()

    def _checked_proposal(self, names: dict[str, str], replace: bool) -> TeachProposal:
        assert self.proposal is not None
        suggested = self.proposal.names
        unknown = [n for n in names if n not in suggested]
        if unknown:
            raise TeachSaveError(f"no proposed skill is called {unknown[0]!r}; rename one of: {', '.join(suggested)}")
        for chosen in names.values():
            try:
                check_name(chosen)
            except DMPLibraryError as e:
                raise TeachSaveError(f"{e}; the demonstration is kept: save it again with another name") from None
        proposal = self.proposal.renamed(names) if names else self.proposal
        chosen_names = proposal.names
        twice = repeated_names(chosen_names)
        if twice:
            raise SessionError(
                f"two segments of the demonstration would both be saved as {', '.join(twice)}: give each its own name"
            )
        if self.library.readonly:
            raise SessionError(
                f"the DMP library {self.library.path} is read-only for this session: the demonstration is kept, "
                "but it cannot be saved here (give a library this user may write)"
            )
        taken = {s.name for s in self.taught_skills()}
        clash = [new for old, new in zip(suggested, chosen_names) if new in taken and new != old]
        if clash and not replace:
            raise SessionError(
                f"the DMP library already has a skill {clash[0]!r}: choose another name, or save with replace to "
                "overwrite it; the demonstration is kept"
            )
        return proposal

    def teach_discard(self) -> None:
        """Throw the demonstration away; the library is unchanged and the sub-task still needs help."""
        with self._lock:
            if self._teaching is None and self.proposal is None:
                raise SessionError(f"nothing to discard: no demonstration is being recorded or reviewed ({self.state})")
        recording = self.state in (State.TEACHING, State.PAUSED) and self._teaching is not None
        if recording:
            self._lost = "discarded by the user"
            self.control.stop()  # the demonstration ends unsaved (and says so)
        self.wait(30.0)
        with self._lock:
            had_proposal = self.proposal is not None
            self.proposal = None
            self._teaching = None
            self._teleop = self._vr = None
            self._lost = ""
            self.control.reset()
            self.state = State.NEEDS_HELP
            if had_proposal and not recording:
                self.bus.emit(EventKind.TEACH_DISCARDED, reason="discarded by the user; the library is unchanged")

    def _wait_state(self, states: tuple[State, ...], timeout: float) -> None:
        t_end = time.monotonic() + timeout
        while self.state not in states and time.monotonic() < t_end and not self._worker.idle.is_set():
            time.sleep(0.02)
        self._worker.idle.wait(max(0.0, t_end - time.monotonic()))

    # observing -----------------------------------------------------------------------------

    def wait(self, timeout: float | None = None) -> State:
        """Block until the worker is idle (a question, a review, help needed, the end); the state."""
        self._worker.idle.wait(timeout)
        return self.state

    def status(self) -> SessionStatus:
        with self._lock:
            q = self.question
            return SessionStatus(
                state=self.state,
                command=self.command,
                plan=plan_view(self.plan, self.verdict, self._status) if self.plan is not None else None,
                feasible=None if self.verdict is None else self.verdict.feasible,
                blocked=self._blocked() if self.state == State.REVIEW else None,
                reason=self.reason or (self.verdict.reason if self.verdict else ""),
                question=None if q is None else QuestionView(q.question, tuple(q.choices)),
                understood=self.understood,
                refusal=self.refusal,
                help=self.help,
                teach=self.proposal,
                teaching=self._teaching,
                success=self.success,
                run=self.run_id,
                log=str(self.log.path) if self.log else "",
                sim_time=round(self.robot.time, 3),
                library=str(self.library.path),
            )

    def camera_jpeg(self) -> bytes | None:
        """The latest head-camera frame (detections drawn after a scan) as JPEG."""
        return None if self._frame is None else jpeg(self._frame)

    def close(self) -> None:
        self.control.stop()
        self.stereo.detach()
        self._worker.close(self.robot.close)  # the renderer is freed on the thread that made it
        self.library.close()
        if self._owns_backend and self._planner is not None:
            close = getattr(self._planner.backend, "close", None)
            if close is not None:
                close()
        if self.log is not None:
            self.log.close()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the worker

    def _require_idle(self, what: str) -> None:
        if self._worker.busy:
            raise SessionError(f"the session is {self.state}: stop it (or wait) before {what}")

    def _start(self, fn: Callable[..., None], *args: Any) -> None:
        """Queue ``fn`` on the worker thread (one job at a time)."""
        self._require_idle("another request")
        self._worker.start(fn, *args)

    def _on_crash(self, e: Exception) -> None:
        """A job raised what nothing foresaw: the run ends, the robot held."""
        hold_still(self.robot)
        self._finish_failed(f"{type(e).__name__}: {e}")

    def _new_run(self, command: str) -> None:
        if self.log is not None:
            self.log.close()
        self.run_id = new_run_id()
        self.bus.run = self.run_id
        self.log = RunLog(self.runs_dir, self.run_id)
        self.bus.subscribe(self.log)
        self.command = command
        self.plan = self.verdict = self.question = self.help = None
        self.understood = self.refusal = None
        self.success, self.reason, self.proposal = None, "", None
        self._status, self._snapshots, self._taught, self._resume_at = {}, {}, set(), (0, 0)
        self._anyway = False
        if isinstance(self.perceiver, ScanPerceiver):
            self.perceiver.reset()
        self.control.reset()
        self.bus.emit(
            EventKind.RUN_STARTED,
            command=command,
            task=self.config.task,
            seed=self.config.seed,
            detector=self.config.detector,
            library=str(self.library.path),
        )

    def _executor(self) -> Executor:
        return Executor(self.robot, self.perceiver, skills=self._skills(), bus=self.bus, control=self.control)

    def _scene(self) -> Scene:
        """The scene plans are validated and checked in: the one perceived at planning time."""
        for s in (self._plan_scene, self._last_scene):
            if s is not None:
                return s
        return self.world.known_scene()

    def _open_doors(self) -> tuple[str, ...]:
        return self.world.open_doors()

    def _goal(self, command: str, scene: Scene) -> Goal:
        return self.world.task_goal(command, scene)

    def _plan_work(self, command: str, understood: Understood | None = None) -> None:
        self.state = State.PLANNING
        t0 = time.perf_counter()
        self._facts = self.world.facts()
        scene = recall_hidden(self.perceiver, self._executor().perceive(command), self._facts)
        self._last_scene = self._plan_scene = scene
        self._annotate_scan()
        try:
            planner = self.planner
            planner.learned = self._learned()
            planner.interrupt = self._interrupt_planning
            out = planner.plan(
                command, scene, self._goal(self.command, scene), self._open_doors(), self._facts, understood
            )
        except (LlmhrcError, StoppedError) as e:
            if not self.control.stopped:
                self._finish_failed(str(e))
                return
        if self.control.stopped:  # whatever planning came to, the person stopped it
            self.state = State.ESTOPPED if self.control.emergency else State.STOPPED
            self.reason = "stopped by the user while planning; nothing was run"
            self.bus.emit(EventKind.MESSAGE, text=self.reason)
            return
        if isinstance(out, Refusal):
            self._refuse(out)
            return
        if isinstance(out, Clarification):
            self.question = out
            self.state = State.QUESTION
            self.bus.emit(EventKind.QUESTION, question=out.question, choices=list(out.choices))
            return
        self.plan, self.verdict = out.plan, out.verdict
        self.understood = out.understood
        if out.understood is not None:
            u = out.understood
            self.bus.emit(
                EventKind.UNDERSTOOD, text=f"I understood: {u.words()}", words=u.words(), goal=u.to_json()["goal"]
            )
        v = out.verdict
        self.bus.emit(
            EventKind.PLAN_READY,
            command=out.command,
            plan=self._plan_json(),
            feasible=v.feasible,
            reason=v.reason,
            failed_at=list(v.failed_at) if v.failed_at else None,
            seconds=round(time.perf_counter() - t0, 2),
        )
        self.state = State.REVIEW
        if self.config.auto_run:
            blocked = self._blocked()
            if blocked:
                self.bus.emit(EventKind.MESSAGE, text=f"not running this plan: the feasibility check says {blocked}")
                return
            self._run_work((0, 0))

    def _interrupt_planning(self) -> None:
        """Before each request to the model: end planning once the person has stopped."""
        if self.control.stopped:
            raise StoppedError(self.control.emergency)

    def _run_work(self, start: tuple[int, int]) -> None:
        assert self.plan is not None
        self.state = State.RUNNING
        self.help = None
        ex = self._executor()
        out = ex.run(self.plan, start=start, before=self._gate)
        self._last_scene = ex.scene
        if out.status == "held":
            assert out.failed_at is not None
            self._ask_help(out.failed_at[0], None, out.detail)
            return
        if out.status == "stopped":
            self.state = State.ESTOPPED if self.control.emergency else State.STOPPED
            self.reason = "stopped by the user; the robot holds"
            return
        if out.status == "needs_help":
            at = out.failed_at or (start[0], None)
            self._resume_at = (at[0], at[1] or 0)
            self.help = {
                "subtask": at[0],
                "call": at[1],
                "reason": out.detail,
                "options": ["teach", "retry", "skip", "abort"],
            }
            self.state = State.NEEDS_HELP
            self.reason = out.detail
            self._auto_teach(at[0])
            return
        settle(self.robot, 0.5)
        self._finish_done()

    def _gate(self, k: int) -> str | None:
        """Before sub-task ``k`` starts: keep the scene to teach in; why to hold instead of trying it, if so."""
        if isinstance(self.robot, Snapshots):
            self._snapshots[k] = self.robot.snapshot()
        v = self.verdict
        if v is None or v.failed_at is None or v.failed_at[0] != k or k in self._taught or self._anyway:
            return None
        return v.reason  # the robot does not try what the check says cannot work

    def _blocked(self) -> str | None:
        """Why the plan must not run as it is: the feasibility check fails it at a step that no teaching fixes."""
        v = self.verdict
        if self.plan is None or v is None or self._anyway:
            return None
        if not v.feasible and v.failed_at is not None:
            k = v.failed_at[0]
            if k in self._taught or teach_task_for(self.plan.subtasks[k].description) is not None:
                return None
            return v.reason or "the plan does not reach its goal"
        if not self.plan.goal:
            return (
                "the plan states no goal, so nothing could check that it does what was asked "
                "(the default goal mode always states one)"
            )
        return None

    def _verdict(self) -> Verdict:
        assert self.plan is not None
        return check(
            self.plan, self._scene(), open_doors=self._open_doors(), learned=self._learned(), facts=self._facts
        )

    def _ask_help(self, k: int, call: int | None, why: str) -> None:
        """Hold before sub-task ``k``, which the feasibility check says cannot work (``why``): teach it, or run it."""
        assert self.plan is not None
        hold_still(self.robot)
        self._resume_at = (k, 0)
        if teach_task_for(self.plan.subtasks[k].description) is not None:
            reason, options = f"the basic library cannot do this: {why}", ["teach", "run anyway", "abort"]
        else:
            reason, options = f"this step cannot work as planned: {why}", ["run anyway", "abort"]
        self.help = {"subtask": k, "call": call, "reason": reason, "options": options}
        self.reason = reason
        self.state = State.NEEDS_HELP
        self.bus.emit(EventKind.HELP_NEEDED, subtask=k, call=call, reason=reason, options=self.help["options"])
        self._auto_teach(k)

    def _auto_teach(self, k: int) -> bool:
        """With ``auto_run`` and the scripted demonstrator: teach sub-task ``k`` now and go on."""
        if not (self.config.auto_run and self.config.demonstrator == "scripted"):
            return False
        assert self.plan is not None
        if teach_task_for(self.plan.subtasks[k].description) is None or k in self._taught:
            return False
        self._teaching = k
        self.control.reset()
        self._teach_work(k, "scripted")
        if self.state != State.TEACH_REVIEW or self.proposal is None:
            return True
        self._teaching = None
        self._save_work(k, self.proposal)
        return True

    def _teach_work(self, k: int, who: str) -> None:
        assert self.plan is not None
        task = teach_task_for(self.plan.subtasks[k].description)
        assert task is not None
        self.state = State.TEACHING
        self.proposal = None
        if k in self._snapshots:  # the scene as it was before the sub-task (a person would close the door)
            assert isinstance(self.robot, Snapshots)
            self.robot.restore(self._snapshots[k])
        self.bus.emit(EventKind.TEACH_STARTED, subtask=k, description=task.subtask, demonstrator=who)
        try:
            if not isinstance(self.robot, Servoing):
                raise DemonstrationError("this robot does not servo, so it cannot be teleoperated or taught")
            teleop: Teleoperator = (
                WithVR(self._vr or VRTeleoperator(), self._teleop)
                if who == "browser" and self._teleop
                else make_demonstrator(who, self.robot, task, self.config.seed, 25.0)
            )
            demo, scenes = record_demonstration(
                self.robot,
                teleop,
                self.world.known_scene,
                realtime=who != "scripted" or self.config.realtime > 0,
                say=lambda m: self.bus.emit(EventKind.MESSAGE, text=m),
            )
            self.proposal = fit_demonstration(task, demo, scenes, [s.name for s in self._learned()])
        except DemonstrationError as e:
            hold_still(self.robot)
            why = f"{self._lost}: {e}" if self._lost else str(e)
            self._teleop, self._vr, self._teaching, self._lost = None, None, None, ""
            self.reason = why
            self.control.reset()
            self.state = State.NEEDS_HELP
            self.bus.emit(EventKind.TEACH_DISCARDED, reason=f"{why}; the library is unchanged")
            return
        hold_still(self.robot)
        self.state = State.TEACH_REVIEW
        self.bus.emit(EventKind.MESSAGE, text=f"demonstration fitted: save as {', '.join(self.proposal.names)}?")

    def _save_work(self, k: int, proposal: TeachProposal) -> None:
        assert self.plan is not None
        try:
            with self._lock:
                save_proposal(self.library, proposal)
                self._taught_skills = None  # read again, with what was just saved
        except DMPLibraryError as e:  # e.g. another process took the name meanwhile: keep the demonstration
            self._teaching = k
            self.state = State.TEACH_REVIEW
            self.reason = f"not saved: {e}"
            self.bus.emit(EventKind.MESSAGE, text=f"not saved: {e}; the demonstration is kept, save it again")
            return
        st = self.plan.subtasks[k]
        self.plan = replace(
            self.plan,
            subtasks=tuple(
                SubTask(st.description, tuple(proposal.calls)) if i == k else s
                for i, s in enumerate(self.plan.subtasks)
            ),
        )
        self._taught.add(k)
        self._teleop = self._vr = None
        self.proposal = None
        self.verdict = self._verdict()  # with the taught skills
        self.reason = ""
        self._status = {key: v for key, v in self._status.items() if key[0] != k}
        self.bus.emit(
            EventKind.TAUGHT,
            subtask=k,
            skills=proposal.names,
            sequence=list(proposal.sequence),
            edits=[str(e) for e in proposal.edits],
            library=str(self.library.path),
            plan=self._plan_json(),
        )
        # resume after the taught part: the demonstration left the robot where its last segment ended
        last = max(i for i, c in enumerate(proposal.calls) if c.name == "dmp_publish")
        if last + 1 < len(proposal.calls):
            self._run_work((k, last + 1))
        elif k + 1 < len(self.plan.subtasks):
            self._run_work((k + 1, 0))
        else:
            self._finish_done()

    def _finish_done(self) -> None:
        assert self.plan is not None
        goal = self.plan.goal
        if goal:
            ok, why = self.world.goal_holds(goal)
            self.success, self.reason = ok, why
        else:
            self.success, self.reason = True, ""
        self.state = State.DONE if self.success else State.FAILED
        self.bus.emit(EventKind.TASK_DONE, success=self.success, reason=self.reason, sim_time=round(self.robot.time, 2))

    def _refuse(self, refusal: Refusal) -> None:
        """End the run without moving: the command is not one to act on (the reason says why)."""
        self.refusal = refusal
        self.state = State.REFUSED
        self.reason = refusal.message()
        self.success = False
        self.bus.emit(EventKind.REFUSED, **refusal.to_json(), text=self.reason)

    def _finish_failed(self, reason: str) -> None:
        self.state = State.FAILED
        self.reason = reason
        self.success = False
        self.bus.emit(EventKind.TASK_FAILED, reason=reason)

    # ------------------------------------------------------------------ views

    def _on_frame(self, frame: CameraFrame) -> None:
        self._frame = frame.rgb
        if self.config.keep_frames:
            self.frames.append(frame.rgb)

    def _annotate_scan(self) -> None:
        last = self.perceiver.last if isinstance(self.perceiver, ScanPerceiver) else None
        drawn = annotated_scan(last) if last is not None else None
        if drawn is None:
            return
        self._frame = drawn
        if self.config.keep_frames:
            self.frames += [drawn] * 5

    def _track(self, ev: Any) -> None:
        """Step statuses for the plan view, from the events."""
        track_step(self._status, ev)

    def _plan_json(self) -> dict[str, Any]:
        assert self.plan is not None
        return plan_view(self.plan, self.verdict, self._status).to_json()
