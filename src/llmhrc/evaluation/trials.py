"""One trial of the paper's task suite: command → perception → plan → feasibility → execution → goal.

``run_trial(spec)`` runs one randomised scene of one task on a fresh robot (the simulator unless
another ``connect`` is given) and returns a
``TrialRecord`` with the paper's three metrics and, when the trial did not succeed, one failure
category (``TrialFailure``). It never raises: an unexpected error is a record too.

Labels. The planner and the executor see perception's scene, labelled by Algorithm 1 (``cup1`` is
the leftmost cup as the robot sees it). The simulator names its objects the same way from the
robot's start pose (so a command's ``cup1`` is the simulator's), but a missed object, a false
detection or a start fact that moves an object can make the two differ. Each
perceived free object is matched to the nearest true object of its class (within
``MATCH_RADIUS``); appliances, handles and knobs are unique in a kitchen and match by name.
The simulator's true scene is then *relabelled* with the perceived labels (true positions,
perceived names; a true object perception missed keeps its own name, or a fresh number of its
class when that name is taken). On that scene:

* the goal is the task's goal (so "stack the cups" means the cups as the planner labelled them);
* feasibility is ``planner.feasibility.check`` of the plan: perfect motion and perception;
* success is the same goal, translated back to the simulator's names, on its final state.

An object the goal needs (its objects, and the handle / knob of an appliance it names) that the
perceived scene lacks, a command naming a class perception did not see, or a plan that uses a
perceived object that is not there, make a failed trial a *perception miss*.
"""

from __future__ import annotations

import os
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from enum import StrEnum
from functools import cache
from itertools import count
from typing import TYPE_CHECKING, Any

import numpy as np

from llmhrc.core import Failure, Plan, Scene, UnknownObjectError
from llmhrc.core.catalog import Kind, kind_of_label
from llmhrc.core.goals import Goal, Predicate, format_goal
from llmhrc.core.scene import TargetName
from llmhrc.planner.defaults import DEFAULT_MODE

if TYPE_CHECKING:
    from llmhrc.robot.base import Robot
    from llmhrc.runtime.setup import TaskWorld

# (task, seed, facts to set up first) → a robot in that scene, and its task world; the caller closes the robot
Connect = Callable[[str, int, Goal], "tuple[Robot, TaskWorld]"]

MATCH_RADIUS = 0.15  # metres: a perceived free object this close to a true one of its class is that object
FIXED_KINDS = (Kind.APPLIANCE, Kind.HANDLE, Kind.KNOB)  # one of each per kitchen: matched by name
DETECTORS = ("yolo", "segmentation", "truth")


class TrialFailure(StrEnum):
    """Why a trial did not succeed: its first cause, in this order of precedence.

    The harness's own: ``worker crashed`` (the trial's process died), ``timeout`` (it ran past the
    per-trial limit), ``error`` (an exception in the trial, e.g. the LLM server unreachable).
    """

    PERCEPTION_MISS = "perception miss"
    PLAN_INVALID = "plan invalid"
    INFEASIBLE = "infeasible"
    GRASP_LOST = "grasp lost"
    UNREACHABLE = "unreachable"
    DMP_FAILED = "DMP failed"
    GOAL_NOT_REACHED = "goal not reached"  # every step ran, but the goal does not hold
    WORKER_CRASHED = "worker crashed"
    TIMEOUT = "timeout"
    ERROR = "error"


HARNESS_FAILURES = (TrialFailure.WORKER_CRASHED, TrialFailure.TIMEOUT, TrialFailure.ERROR)

# a failed motion's category (core.Failure) as a trial failure
_MOTION_FAILURES: dict[Failure, TrialFailure] = {
    Failure.GRASP_LOST: TrialFailure.GRASP_LOST,
    Failure.GRASP_MISSED: TrialFailure.GRASP_LOST,
    Failure.UNREACHABLE: TrialFailure.UNREACHABLE,
    Failure.COLLISION: TrialFailure.UNREACHABLE,
    Failure.TIMEOUT: TrialFailure.UNREACHABLE,
    Failure.PERCEPTION_MISS: TrialFailure.PERCEPTION_MISS,
    Failure.DMP_FAILED: TrialFailure.DMP_FAILED,
    Failure.STOPPED: TrialFailure.ERROR,
}


def motion_failure(failure: Failure | None, call_name: str = "") -> TrialFailure:
    """The trial category of a failed step (a failed ``dmp_publish`` is always ``DMP failed``)."""
    if call_name == "dmp_publish":
        return TrialFailure.DMP_FAILED
    return _MOTION_FAILURES.get(failure, TrialFailure.UNREACHABLE) if failure else TrialFailure.UNREACHABLE


@dataclass(frozen=True)
class LLMEndpoint:
    """An OpenAI-compatible server the workers share (the parent's embedded server, or a provider)."""

    base_url: str
    model: str
    api_key: str = "not-needed"
    timeout_s: float = 180.0


@dataclass(frozen=True)
class TrialSettings:
    """What every trial of one evaluation shares.

    Attributes:
        llm: the planner's server; None only for trial functions that plan nothing (tests).
        library: the DMP library with the taught skills (HRC trials load it); None: none taught.
        detector: ``yolo`` (the default), ``segmentation`` (simulator masks) or ``truth``.
        weights: ONNX weights for ``yolo``; None = the default model.
        mode, shots, examples, similarity, max_tokens, second_look: the planner's
            (``planner.defaults.make_planner``); ``shots=None``: the default for the server, which
            ``runner.evaluate`` resolves, with the second look that default comes with.
        settle_s: simulated seconds the world settles after the last step, before the goal is read.
    """

    llm: LLMEndpoint | None = None
    library: str | None = None
    detector: str = "yolo"
    weights: str | None = None
    mode: str = DEFAULT_MODE
    shots: int | None = None
    examples: str | None = None
    similarity: str = "minilm"
    max_tokens: int | None = None
    second_look: bool = False
    settle_s: float = 0.5


@dataclass(frozen=True)
class TrialSpec:
    """One trial: ``task`` on scene ``seed``, with the taught skills (``hrc``) or the basic library only.

    A person's own command (``llmhrc eval --commands``) gives ``command``, its reference ``goal``
    (predicates, in the simulator's names, which are Algorithm 1's from the start pose; empty: the
    task's), facts the simulator sets up first (``start``), and a ``label`` the report groups it by
    (default: the task).
    """

    task: str
    seed: int
    hrc: bool = False
    settings: TrialSettings = field(default_factory=TrialSettings)
    command: str = ""
    goal: tuple[str, ...] = ()
    start: tuple[str, ...] = ()
    label: str = ""

    @property
    def key(self) -> str:
        return f"{self.label or self.task}{' (HRC)' if self.hrc else ''} seed {self.seed}"


@dataclass
class TrialRecord:
    """Everything one trial found; ``to_row`` is its line in ``trials.csv``.

    Attributes:
        executable: the plan parsed and validated (the paper's executability).
        feasible: the plan reaches the goal with perfect motion and perception (the paper's feasibility).
        success: the goal holds in the simulator at the end (the paper's success).
        failure: ``TrialFailure`` value when not successful, else empty.
        detail: why, in words.
        plan: the plan, one line: sub-tasks separated by `` | ``, calls by ``; ``.
        goal: the goal in the planner's labels.
        missed: true objects the goal needs that the first scan did not see; phantoms: perceived
            objects with no true counterpart.
        looked_again: why the first scan was followed by a second look, and what each view found.
        status: the executor's outcome (``done``, ``needs_help``, ``stopped``; empty if it did not run).
        failed_step: the step that failed (``subtask/call: text``).
        perceive_s, plan_s, execute_s, wall_s: wall-clock seconds of the first scan, of planning,
            of the execution and of the whole trial; sim_s: simulated seconds.
    """

    task: str
    seed: int
    hrc: bool
    detector: str = ""
    executable: bool = False
    feasible: bool = False
    success: bool = False
    failure: str = ""
    detail: str = ""
    plan: str = ""
    goal: str = ""
    attempts: int = 0
    missed: str = ""
    phantoms: str = ""
    looked_again: str = ""
    status: str = ""
    failed_step: str = ""
    removals: int = 0
    perceive_s: float = 0.0
    plan_s: float = 0.0
    execute_s: float = 0.0
    sim_s: float = 0.0
    wall_s: float = 0.0
    worker: int = 0

    @staticmethod
    def harness_failure(spec: TrialSpec, failure: TrialFailure, detail: str, wall_s: float = 0.0) -> TrialRecord:
        """The record of a trial the harness lost (its worker crashed, it timed out)."""
        return TrialRecord(
            spec.task,
            spec.seed,
            spec.hrc,
            spec.settings.detector,
            failure=failure.value,
            detail=detail,
            wall_s=round(wall_s, 3),
        )

    def to_row(self) -> dict[str, Any]:
        """The record as one CSV row (column order = field order)."""
        return asdict(self)

    @staticmethod
    def from_row(row: dict[str, str]) -> TrialRecord:
        """A record read back from ``to_row``'s CSV text."""
        kw: dict[str, Any] = {}
        for f in fields(TrialRecord):
            v = row.get(f.name, "")
            if f.type in ("bool", bool):
                kw[f.name] = str(v).strip().lower() in ("true", "1", "yes")
            elif f.type in ("int", int):
                kw[f.name] = int(float(v or 0))
            elif f.type in ("float", float):
                kw[f.name] = float(v or 0.0)
            else:
                kw[f.name] = v or ""
        return TrialRecord(**kw)


# ---------------------------------------------------------------------------------------------- labels


@dataclass(frozen=True)
class LabelMatch:
    """Perceived labels against the simulator's objects.

    Attributes:
        to_true: perceived label → true object name.
        missed: true objects no perceived one matched.
        phantoms: perceived labels no true object matched (false or duplicate detections).
    """

    to_true: dict[str, str]
    missed: tuple[str, ...]
    phantoms: tuple[str, ...]


def match_labels(perceived: Scene, truth: Scene, radius: float = MATCH_RADIUS) -> LabelMatch:
    """Match perceived objects to true ones: by name for appliances and their parts, else nearest per class."""
    to_true: dict[str, str] = {}
    true_names = set(truth.names())
    for cls in dict.fromkeys(o.cls for o in (*perceived.objects, *truth.objects)):
        if kind_of_label(cls) in FIXED_KINDS:
            if cls in perceived and cls in true_names:
                to_true[cls] = cls
            continue
        ps, ts = perceived.of_class(cls), truth.of_class(cls)
        pairs = sorted((float(np.linalg.norm(p.p - t.p)), i, j) for i, p in enumerate(ps) for j, t in enumerate(ts))
        used_p: set[int] = set()
        used_t: set[int] = set()
        for d, i, j in pairs:
            if d <= radius and i not in used_p and j not in used_t:
                used_p.add(i)
                used_t.add(j)
                to_true[ps[i].name] = ts[j].name
    matched = set(to_true.values())
    missed = tuple(n for n in truth.names() if n not in matched)
    phantoms = tuple(n for n in perceived.names() if n not in to_true)
    return LabelMatch(to_true, missed, phantoms)


def relabel_truth(truth: Scene, match: LabelMatch, perceived: Scene) -> tuple[Scene, dict[str, str]]:
    """The true scene under perceived labels, and each of its labels' true name (see the module docstring)."""
    from_true = {t: p for p, t in match.to_true.items()}
    taken = set(perceived.names())
    objects = []
    to_world: dict[str, str] = {}
    for o in truth.objects:
        label = from_true.get(o.name)
        if label is None:
            if o.name not in taken or kind_of_label(o.cls) in FIXED_KINDS:
                label = o.name
            else:
                label = next(f"{o.cls}{k}" for k in count(1) if f"{o.cls}{k}" not in taken)
        taken.add(label)
        objects.append(replace(o, name=label))
        to_world[label] = o.name
    return Scene(tuple(objects)), to_world


def translate_goal(goal: Goal, names: dict[str, str]) -> Goal:
    """``goal`` with its object names mapped through ``names`` (unmapped names unchanged)."""
    return tuple(Predicate(p.name, tuple(names.get(a, a) for a in p.args)) for p in goal)


def needed_objects(goal: Goal, scene: Scene) -> list[str]:
    """What a plan for ``goal`` must see: the goal's objects, and the handle (knob) of each appliance."""
    out: list[str] = []
    for p in goal:
        for a in p.args:
            out.append(a)
            if kind_of_label(a) is Kind.APPLIANCE:
                out.append(f"{a}_handle")
                if p.name == "powered":
                    out.append(f"{a}_knob")
    return [n for n in dict.fromkeys(out) if n in scene]


def plan_objects(plan: Plan) -> list[str]:
    """The scene objects a plan's calls name (``bowl_above`` → ``bowl``; skill names excluded)."""
    out: list[str] = []
    for c in plan.calls():
        if c.name in ("move_to_position", "close_move", "look_at") and c.args and isinstance(c.args[0], str):
            base = TargetName.parse(c.args[0]).base
            if base != "init":
                out.append(base)
    return list(dict.fromkeys(out))


def plan_line(plan: Plan) -> str:
    """A plan on one line: ``description: call; call | description: call``."""
    return " | ".join(f"{st.description}: {'; '.join(str(c) for c in st.calls)}" for st in plan.subtasks)


# ---------------------------------------------------------------------------------------------- per process


@cache
def _detector(kind: str, weights: str | None) -> Any:
    from pathlib import Path

    from llmhrc.perception.detectors import make_detector

    # one thread per worker; tiled, as the runtime detects (far objects are small for the model)
    options = {"threads": 1, "tiles": True} if kind == "yolo" else {}
    return make_detector(kind, Path(weights) if weights else None, **options)


@cache
def _backend(endpoint: LLMEndpoint) -> Any:
    from llmhrc.planner.backends import OpenAICompatibleBackend, OpenAIConfig

    cfg = OpenAIConfig(endpoint.base_url, endpoint.model, endpoint.api_key, timeout_s=endpoint.timeout_s)
    return OpenAICompatibleBackend(cfg)


@cache
def _taught(library: str | None) -> dict[str, Any]:
    if library is None:
        return {}
    from llmhrc.runtime.reference import library_skills
    from llmhrc.skills.dmp_library import DMPLibrary

    with DMPLibrary.open(library) as lib:
        return library_skills(lib)


@cache
def _planner(settings: TrialSettings, hrc: bool) -> Any:
    from llmhrc.planner.defaults import make_planner

    if settings.llm is None:
        raise ValueError("the trial settings name no LLM server (TrialSettings.llm)")
    learned = [s.to_learned() for s in _taught(settings.library).values()] if hrc else []
    return make_planner(
        _backend(settings.llm),
        learned,
        mode=settings.mode,
        shots=settings.shots,
        examples=settings.examples,
        similarity=settings.similarity,  # type: ignore[arg-type]
        max_tokens=settings.max_tokens,
        second_look=settings.second_look,
    )


def _perceiver(settings: TrialSettings) -> Any:
    from llmhrc.runtime.perceive import ScanPerceiver, TruthPerceiver

    if settings.detector == "truth":
        return TruthPerceiver()
    if settings.detector not in DETECTORS:
        raise ValueError(f"unknown detector {settings.detector!r}; use one of {', '.join(DETECTORS)}")
    return ScanPerceiver(_detector(settings.detector, settings.weights))


# ---------------------------------------------------------------------------------------------- the trial


def run_trial(spec: TrialSpec, connect: Connect | None = None) -> TrialRecord:
    """Run one trial (see the module docstring); never raises.

    ``connect(task, seed, start)`` gives the robot and its task world (default: the simulator,
    ``runtime.setup.sim_task``); the trial drives them only through the ``Robot`` protocol, the
    abilities of ``robot.abilities`` and the ``TaskWorld``, and closes the robot at the end.
    """
    t0 = time.perf_counter()
    rec = TrialRecord(spec.label or spec.task, spec.seed, spec.hrc, spec.settings.detector, worker=os.getpid())
    try:
        _run(spec, rec, connect)
    except Exception as e:
        tb = traceback.format_exc(limit=6).strip().splitlines()
        rec.failure = TrialFailure.ERROR.value
        rec.detail = f"{type(e).__name__}: {e} [{' / '.join(line.strip() for line in tb[-4:])}]"
    rec.wall_s = round(time.perf_counter() - t0, 3)
    return rec


def run_trial_ros2(spec: TrialSpec) -> TrialRecord:
    """``run_trial`` on the simulator served over ROS 2 (``runtime.setup.bridged_ros2_task``)."""
    from llmhrc.runtime.setup import bridged_ros2_task

    return run_trial(spec, connect=bridged_ros2_task)


def _run(spec: TrialSpec, rec: TrialRecord, connect: Connect | None) -> None:
    from llmhrc.core.goals import parse_goal
    from llmhrc.planner.ambiguity import Clarification
    from llmhrc.planner.feasibility import check
    from llmhrc.planner.understanding import Refusal
    from llmhrc.planner.validate import PlanRejectedError
    from llmhrc.robot.abilities import settle
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.events import EventKind
    from llmhrc.runtime.executor import Executor
    from llmhrc.runtime.perceive import recall_hidden
    from llmhrc.runtime.setup import sim_task

    if spec.task not in TASKS:
        raise KeyError(f"unknown task {spec.task!r}; tasks: {', '.join(TASKS)}")
    task = TASKS[spec.task]
    settings = spec.settings
    skills = _taught(settings.library) if spec.hrc else {}
    planner = _planner(settings, spec.hrc)
    perceiver = _perceiver(settings)
    command = spec.command or task.command
    robot, world = (connect or sim_task)(spec.task, spec.seed, parse_goal(list(spec.start)))
    try:
        facts = world.facts()
        executor = Executor(robot, perceiver, skills=skills)
        looks: list[str] = []
        executor.bus.subscribe(lambda ev: looks.append(ev.text()) if ev.kind is EventKind.LOOKED_AGAIN else None)
        t = time.perf_counter()
        scene = recall_hidden(perceiver, executor.perceive(command), facts)
        rec.perceive_s = round(time.perf_counter() - t, 3)
        rec.looked_again = " / ".join(looks)
        truth = world.known_scene()
        match = match_labels(scene, truth)
        known, to_world = relabel_truth(truth, match, scene)
        to_label = {v: k for k, v in to_world.items()}
        goal = (
            translate_goal(parse_goal(list(spec.goal)), to_label) if spec.goal else world.task_goal(task.command, known)
        )
        rec.goal = format_goal(goal)
        missed = [n for n in needed_objects(goal, known) if n not in scene]
        rec.missed = ", ".join(missed)
        rec.phantoms = ", ".join(match.phantoms)
        open_doors = world.open_doors()

        # plan: executability
        t = time.perf_counter()
        try:
            out = planner.plan(command, scene, goal=goal, open_doors=open_doors, facts=facts)
        except UnknownObjectError as e:
            rec.plan_s = round(time.perf_counter() - t, 3)
            _fail(rec, TrialFailure.PERCEPTION_MISS, str(e))
            return
        except PlanRejectedError as e:
            rec.plan_s = round(time.perf_counter() - t, 3)
            rec.attempts = 2
            _fail_plan(rec, missed, str(e))
            return
        rec.plan_s = round(time.perf_counter() - t, 3)
        if isinstance(out, Refusal):
            _fail_plan(rec, missed, f"the planner refused: {out.message()}")
            return
        if isinstance(out, Clarification):
            why = f"the planner asked {out.question!r} ({', '.join(out.choices)}) instead of planning"
            _fail_plan(rec, missed, why)
            return
        plan = out.plan
        rec.executable = True
        rec.attempts = out.attempts
        rec.plan = plan_line(plan)

        # feasibility on the true scene, in the planner's labels
        learned = [s.to_learned() for s in skills.values()]
        verdict = check(plan, known, goal, open_doors=open_doors, learned=learned, facts=facts)
        rec.feasible = verdict.feasible
        uses_phantom = [n for n in plan_objects(plan) if n in match.phantoms]

        # execution and success
        t = time.perf_counter()
        outcome = executor.run(plan)
        settle(robot, settings.settle_s)
        rec.execute_s = round(time.perf_counter() - t, 3)
        rec.sim_s = round(robot.time, 2)
        rec.status = outcome.status
        rec.removals = len(outcome.removals)
        ok, why = world.goal_holds(translate_goal(goal, to_world))
        rec.success = ok
        failed_call = ""
        if outcome.failed_at is not None:
            i, j = outcome.failed_at
            st = plan.subtasks[i]
            failed_call = st.calls[j].name if j is not None and j < len(st.calls) else ""
            rec.failed_step = f"{i + 1}/{'-' if j is None else j + 1}: {outcome.detail}"
        if ok:
            return
        if missed or uses_phantom:
            what = missed or [f"{n} (no such object)" for n in uses_phantom]
            _fail(rec, TrialFailure.PERCEPTION_MISS, f"perception did not see {', '.join(what)}; {why}")
        elif not verdict.feasible:
            _fail(rec, TrialFailure.INFEASIBLE, verdict.reason)
        elif outcome.status != "done":
            _fail(rec, motion_failure(outcome.failure, failed_call), outcome.detail or outcome.status)
        else:
            _fail(rec, TrialFailure.GOAL_NOT_REACHED, why)
    finally:
        robot.close()


def _fail_plan(rec: TrialRecord, missed: list[str], why: str) -> None:
    """No plan: a perception miss when the first scan lacked what the goal needs, else an invalid plan."""
    if missed:
        _fail(rec, TrialFailure.PERCEPTION_MISS, f"perception did not see {', '.join(missed)}; {why}")
    else:
        _fail(rec, TrialFailure.PLAN_INVALID, why)


def _fail(rec: TrialRecord, failure: TrialFailure, detail: str) -> None:
    rec.failure = failure.value
    rec.detail = detail


__all__ = [
    "DETECTORS",
    "HARNESS_FAILURES",
    "LLMEndpoint",
    "LabelMatch",
    "TrialFailure",
    "TrialRecord",
    "TrialSettings",
    "TrialSpec",
    "match_labels",
    "motion_failure",
    "needed_objects",
    "relabel_truth",
    "run_trial",
]
