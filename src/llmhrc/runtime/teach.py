"""Teaching a sub-task by demonstration: the paper's human-robot collaboration (section III-C).

The flow, usable from the CLI now (the web UI will drive the same function):

1. run the sub-task with what the robot knows (the basic library, or skills taught before);
2. it fails (or the person wants to teach anyway): the scene is put back as it was, the way a
   person would close the door again before showing how it is done;
3. the person teleoperates the robot through the sub-task while the recorder samples the hand;
4. the demonstration is cut into the paper's segments (approach-and-grasp, then the door's motion),
   each named by ``skills.naming.name_skill`` (``open_oven_handle``, ``open_oven_handle_ex``) and
   fitted as a DMP relative to its target's frame;
5. the skills are saved in the DMP library with the sub-task's updated motion sequence (the paper's
   Replace / Delete edits: ``move_to_position(oven_handle)`` → ``dmp_publish(open_oven_handle)``,
   ``gripper_control(close)`` deleted, ``base_cycle_move(...)`` → ``dmp_publish(open_oven_handle_ex)``);
6. the robot resumes with the rest of the updated sub-task, and the goal is checked.

Frames: an approach segment is stored relative to the handle it ends on, in the handle's current
frame (which turns with its door, so a door left ajar at another angle is still found); a segment
that moves a door to a state (open, closed) relative to the appliance, whose frame does not move.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from llmhrc.core import MotionCall, Pose, Scene, SubTask
from llmhrc.core.goals import Goal, Predicate
from llmhrc.dmp import CartesianDMP, PoseTrajectory, to_frame
from llmhrc.robot.abilities import Servoing, Snapshots, settle
from llmhrc.robot.base import Robot
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimConfig, SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.robot.sim.world import World
from llmhrc.runtime.sequence import CallRecord, run_subtasks, target_frame
from llmhrc.runtime.setup import SimTaskWorld, TaskWorld
from llmhrc.skills.dmp_library import DMPLibrary, StoredSkill
from llmhrc.skills.naming import name_skill
from llmhrc.skills.templates import SkillCall, expand
from llmhrc.teleop.devices import KEY_HELP, KeyboardTeleoperator, TeleopCommand, Teleoperator, TeleopState
from llmhrc.teleop.driver import DEFAULT_RATE_HZ, drive
from llmhrc.teleop.recorder import CLOSED_COMMAND, Demonstration, DemonstrationError, segments
from llmhrc.teleop.scripted import ScriptedDemonstrator

CLOSE_OVEN_TEACH_DOOR_DEG = 72.0  # the oven door is left this far open for teaching close_oven
DEMONSTRATORS = ("scripted", "keyboard")
PERSON_MAX_S = 600.0  # robot seconds a person's demonstration may take before it is given up
SCRIPTED_MAX_S = 180.0


@dataclass(frozen=True)
class Segment:
    """One taught skill of a demonstration.

    Attributes:
        name_target: the target of the call the segment replaces, for its name (the paper's names:
            ``open_oven_handle``, ``open_cabinet``, ``close_oven``).
        frame: the object the segment is stored relative to.
        description: what the skill does, for the planner.
    """

    name_target: str
    frame: str
    description: str


@dataclass(frozen=True)
class TeachTask:
    """A sub-task that can be taught: its template call, its segments, the scene it is taught in."""

    id: str
    call: SkillCall
    segments: tuple[Segment, ...]
    scene: Callable[[int], kitchen.SceneSpec]
    goal: Goal

    @property
    def subtask(self) -> str:
        return expand([self.call]).subtasks[0].description


TEACH_TASKS: dict[str, TeachTask] = {
    t.id: t
    for t in (
        TeachTask(
            "open_oven",
            SkillCall("open", ("oven",)),
            (
                Segment(
                    "oven_handle",
                    "oven_handle",
                    "reach the oven's handle and grasp it (first segment of opening the oven)",
                ),
                Segment(
                    "oven_handle",
                    "oven",
                    "pull the grasped oven door down around its bottom hinge until it is open",
                ),
            ),
            TASKS["open_oven"].scene_spec,
            (Predicate("door_open", ("oven",)),),
        ),
        TeachTask(
            "open_cabinet",
            SkillCall("open", ("cabinet",)),
            (
                Segment(
                    "cabinet",
                    "cabinet",
                    "push the cabinet door in to release its latch (first segment of opening the cabinet)",
                ),
                Segment(
                    "cabinet",
                    "cabinet_handle",
                    "grasp the handle of the unlatched cabinet door and swing it open",
                ),
            ),
            TASKS["open_cabinet"].scene_spec,
            (Predicate("door_open", ("cabinet",)),),
        ),
        TeachTask(
            "close_oven",
            SkillCall("close", ("oven",)),
            (
                Segment(
                    "oven",
                    "oven_handle",
                    "reach under the open oven door and grasp its handle (first segment of closing the oven)",
                ),
                Segment(
                    "oven",
                    "oven",
                    "push the grasped oven door up around its bottom hinge until it is closed",
                ),
            ),
            lambda seed: kitchen.generate(seed, door_angles={"oven": np.radians(CLOSE_OVEN_TEACH_DOOR_DEG)}),
            (Predicate("door_closed", ("oven",)),),
        ),
    )
}


@dataclass(frozen=True)
class SequenceEdit:
    """One of the paper's edits of a sub-task's motion sequence."""

    kind: str  # replace | delete | insert
    old: str = ""
    new: tuple[str, ...] = ()

    def __str__(self) -> str:
        if self.kind == "delete":
            return f"Delete {self.old}"
        if self.kind == "insert":
            return f"Insert {', '.join(self.new)}"
        return f"Replace {self.old} → {', '.join(self.new)}"


def edit_sequence(
    basic: Sequence[MotionCall], names: Sequence[str], ends_gripping: bool
) -> tuple[list[MotionCall], list[SequenceEdit]]:
    """The sub-task's sequence with taught skills ``names`` in place of what could not do it.

    The approach (``move_to_position`` of a handle or appliance) becomes the first segment and the
    ``gripper_control(close)`` after it goes (the demonstration grasped); the door motion
    (``base_cycle_move``, ``close_move``) becomes the remaining segments; a ``gripper_control(open)``
    follows a demonstration that ends holding on.
    """
    out: list[MotionCall] = []
    edits: list[SequenceEdit] = []
    pending = list(names)
    dmp = [MotionCall("dmp_publish", (n,)) for n in names]
    i = 0
    calls = list(basic)
    while i < len(calls):
        c = calls[i]
        if c.name == "move_to_position" and c.args != ("init",) and pending and len(names) > 1:
            out.append(dmp[0])
            edits.append(SequenceEdit("replace", str(c), (str(dmp[0]),)))
            pending.pop(0)
            if i + 1 < len(calls) and calls[i + 1].name == "gripper_control" and calls[i + 1].args == ("close",):
                edits.append(SequenceEdit("delete", str(calls[i + 1])))
                i += 1
        elif c.name in ("base_cycle_move", "close_move") and pending:
            rest = dmp[len(names) - len(pending) :]
            out += rest
            edits.append(SequenceEdit("replace", str(c), tuple(str(d) for d in rest)))
            pending.clear()
            nxt = calls[i + 1] if i + 1 < len(calls) else None
            if ends_gripping and not (nxt and nxt.name == "gripper_control" and nxt.args == ("open",)):
                opener = MotionCall("gripper_control", ("open",))
                out.append(opener)
                edits.append(SequenceEdit("insert", "", (str(opener),)))
        else:
            out.append(c)
        i += 1
    if pending:
        raise ValueError(f"no call in {[str(c) for c in basic]} for the taught skills {pending} to replace")
    return out, edits


@dataclass
class TeachReport:
    """What one teaching session did."""

    task: str
    seed: int
    subtask: str
    attempt: str  # how the sub-task went before teaching
    taught: bool
    skills: list[str] = field(default_factory=list)
    sequence: list[str] = field(default_factory=list)
    edits: list[str] = field(default_factory=list)
    demo_seconds: float = 0.0
    segment_seconds: list[float] = field(default_factory=list)
    success: bool = False  # the sub-task's goal holds after resuming
    reason: str = ""  # why not
    library: str = ""
    wall_seconds: float = 0.0

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _attempt_summary(records: list[CallRecord], ok: bool, why: str) -> str:
    failed = next((r for r in records if not r.result.ok), None)
    if failed is not None:
        return f"{failed.call} failed: {failed.result.detail}"
    return "the sub-task's goal holds" if ok else f"every call ran but the goal does not hold: {why}"


def make_demonstrator(kind: str, robot: object, task: TeachTask, seed: int, rate_hz: float) -> Teleoperator:
    """The teleoperator for ``kind`` (``scripted``: the simulated person; ``keyboard``: the terminal).

    Raises:
        DemonstrationError: the scripted demonstrator asked of a robot that is not the simulator.
    """
    if kind == "scripted":
        world = getattr(robot, "world", None)  # the simulator's, or the ROS 2 bridge's mirrored
        if not isinstance(world, World):
            raise DemonstrationError(
                "the scripted demonstrator teaches the simulator only (it reads the simulated world); "
                "teach this robot with the browser or keyboard demonstrator"
            )
        return ScriptedDemonstrator(world, task.id, seed=seed, rate_hz=rate_hz)
    if kind == "keyboard":
        return KeyboardTeleoperator()
    raise ValueError(f"unknown demonstrator {kind!r}; use one of {', '.join(DEMONSTRATORS)}")


def teach(
    task_id: str,
    seed: int,
    library: DMPLibrary,
    *,
    demonstrator: str | Teleoperator = "scripted",
    force: bool = False,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_seconds: float | None = None,
    config: SimConfig | None = None,
    on_event: Callable[[str], None] | None = None,
    robot: Robot | None = None,
    world: TaskWorld | None = None,
) -> TeachReport:
    """Teach sub-task ``task_id`` (see ``TEACH_TASKS``) in scene ``seed`` and save the skills in ``library``.

    Teaching happens when the sub-task fails with what the library already has, or when ``force``;
    skills of the same names are replaced by the new demonstration. The robot is the simulator in
    the sub-task's scene unless ``robot`` and its ``world`` are given; it must put the scene back
    after the first try (``Snapshots``) and follow the person's hand (``Servoing``).

    Raises:
        DemonstrationError: the demonstration cannot be learned from (too short, out of the workspace,
            not finished, not cut into the expected segments), or the robot cannot be taught
            this way; nothing is saved.
    """
    if task_id not in TEACH_TASKS:
        raise KeyError(f"cannot teach {task_id!r}; teachable sub-tasks: {', '.join(TEACH_TASKS)}")
    task = TEACH_TASKS[task_id]
    if (robot is None) != (world is None):
        raise ValueError("give both a robot and its task world, or neither (the simulator)")
    if robot is None:
        sim = SimHSR(task.scene(seed), config)
        try:
            return _teach(task, seed, library, sim, SimTaskWorld(sim, None), demonstrator, force, rate_hz,
                          max_seconds, on_event)  # fmt: skip
        finally:
            sim.close()
    for ability in (Snapshots, Servoing):
        if not isinstance(robot, ability):
            raise DemonstrationError(
                f"this robot cannot be taught here: it lacks {ability.__name__} (robot.abilities), which "
                "teaching outside a session needs; teach it inside a session (llmhrc run or serve)"
            )
    return _teach(task, seed, library, robot, world, demonstrator, force, rate_hz, max_seconds, on_event)


def _teach(
    task: TeachTask,
    seed: int,
    library: DMPLibrary,
    robot: Robot,
    world: TaskWorld,
    demonstrator: str | Teleoperator,
    force: bool,
    rate_hz: float,
    max_seconds: float | None,
    on_event: Callable[[str], None] | None,
) -> TeachReport:
    task_id = task.id
    assert isinstance(robot, Snapshots)  # checked by teach
    say = on_event or (lambda _msg: None)
    t_wall = time.perf_counter()
    known = {s.name: s for s in library.skills()}
    learned = [s.to_learned() for s in known.values()]
    report = TeachReport(task_id, seed, task.subtask, "", False, library=str(library.path))
    before = robot.snapshot()
    scene = world.known_scene

    # 1. the sub-task as the robot knows it
    current = expand([task.call], learned).subtasks
    say(f"trying '{task.subtask}': {', '.join(str(c) for st in current for c in st.calls)}")
    seq = run_subtasks(robot, current, scene, skills=known)
    settle(robot, 0.5)
    ok, why = world.goal_holds(task.goal)
    report.attempt = _attempt_summary(seq.records, ok, why)
    say(f"attempt: {report.attempt}")
    if ok and not force:
        report.success, report.wall_seconds = True, round(time.perf_counter() - t_wall, 2)
        say("nothing to teach: the sub-task already succeeds (use force to teach it again)")
        return report

    # 2. the scene is put back; 3. the person demonstrates
    robot.restore(before)
    teleop = (
        make_demonstrator(demonstrator, robot, task, seed, rate_hz) if isinstance(demonstrator, str) else demonstrator
    )
    demo, scenes = record_demonstration(robot, teleop, scene, rate_hz=rate_hz, max_seconds=max_seconds, say=say)
    # 4. name and fit each segment in its target's frame; 5. save with the updated sequence
    proposal = fit_demonstration(task, demo, scenes, list(known))
    say(f"recorded {demo.duration:.1f} s ({len(demo)} samples) in {len(proposal.skills)} segment(s)")
    save_proposal(library, proposal)
    new_calls = proposal.calls
    report.demo_seconds = round(demo.duration, 2)
    report.segment_seconds = proposal.segment_seconds
    report.taught = True
    report.skills = proposal.names
    report.sequence = list(proposal.sequence)
    report.edits = [str(e) for e in proposal.edits]
    now = ", ".join(proposal.sequence)
    say(f"saved {', '.join(proposal.names)} in {library.path}; '{task.subtask}' is now: {now}")

    # 6. resume: the rest of the updated sub-task after the taught part
    last_dmp = max(i for i, c in enumerate(new_calls) if c.name == "dmp_publish")
    rest = SubTask(task.subtask, tuple(new_calls[last_dmp + 1 :]))
    seq = run_subtasks(robot, [rest], scene)
    settle(robot, 0.5)
    ok, why = world.goal_holds(task.goal)
    failed = seq.first_failure
    report.success = ok and failed is None
    report.reason = why if not ok else (f"{failed.call} failed: {failed.result.detail}" if failed else "")
    report.wall_seconds = round(time.perf_counter() - t_wall, 2)
    say("resumed: " + ("the sub-task's goal holds" if report.success else f"not done: {report.reason}"))
    return report


@dataclass
class TeachProposal:
    """A fitted demonstration, before it is saved: the skills with their suggested names."""

    task: TeachTask
    skills: list[StoredSkill]
    calls: list[MotionCall]
    edits: list[SequenceEdit]
    demo_seconds: float
    segment_seconds: list[float]

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.skills]

    @property
    def sequence(self) -> tuple[str, ...]:
        return tuple(str(c) for c in self.calls)

    def renamed(self, names: dict[str, str]) -> TeachProposal:
        """The proposal with skills renamed (``{suggested: chosen}``), the sequence following."""
        from dataclasses import replace

        skills = [replace(s, name=names.get(s.name, s.name)) for s in self.skills]
        calls = [
            MotionCall(c.name, (names.get(str(c.args[0]), c.args[0]),)) if c.name == "dmp_publish" else c
            for c in self.calls
        ]
        seq = tuple(str(c) for c in calls)
        return replace(self, skills=[replace(s, sequence=seq) for s in skills], calls=calls)

    def to_dict(self) -> dict[str, object]:
        return {
            "task": self.task.id,
            "subtask": self.task.subtask,
            "skills": self.names,
            "descriptions": [s.description for s in self.skills],
            "targets": [s.target for s in self.skills],
            "sequence": list(self.sequence),
            "edits": [str(e) for e in self.edits],
            "demo_seconds": self.demo_seconds,
            "segment_seconds": self.segment_seconds,
        }


def teach_task_for(subtask: str) -> TeachTask | None:
    """The teachable sub-task whose description is ``subtask`` ("open the oven"), if any."""
    key = subtask.strip().lower()
    return next((t for t in TEACH_TASKS.values() if t.subtask.lower() == key), None)


def record_demonstration(
    robot: Servoing,
    teleop: Teleoperator,
    scene: Callable[[], Scene],
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_seconds: float | None = None,
    realtime: bool | None = None,
    say: Callable[[str], None] = lambda _m: None,
) -> tuple[Demonstration, list[tuple[float, Scene]]]:
    """Let ``teleop`` drive ``robot`` and record the hand; also ``scene()`` at every tick (where the skill's
    target was as the hand moved: the simulator's truth, or what a real robot's perception tracks).

    ``realtime`` (default: for a person, i.e. not the scripted demonstrator) paces the simulation to
    the wall clock.

    Raises:
        DemonstrationError: the demonstration did not finish, was too short or left the workspace.
    """
    scenes: list[tuple[float, Scene]] = []
    person = not isinstance(teleop, ScriptedDemonstrator)
    realtime = person if realtime is None else realtime
    if max_seconds is None:  # a person in VR or at a joystick takes longer than the script
        max_seconds = PERSON_MAX_S if person else SCRIPTED_MAX_S
    last_status = [-1.0]

    def on_tick(st: TeleopState, _cmd: TeleopCommand) -> None:
        scenes.append((st.time, scene()))
        if person and st.time - last_status[0] >= 1.0:  # a person needs to see where the hand is
            last_status[0] = st.time
            say(_status(robot, st))

    if isinstance(teleop, KeyboardTeleoperator):  # a person at this terminal: keys read raw
        say(f"teleoperate the robot: {KEY_HELP}")
        with teleop:
            result = drive(robot, teleop, rate_hz=rate_hz, max_seconds=max_seconds, on_tick=on_tick, realtime=True)
    else:
        result = drive(robot, teleop, rate_hz=rate_hz, max_seconds=max_seconds, on_tick=on_tick, realtime=realtime)
    if not result.finished:
        if robot.stop_event.is_set():
            raise DemonstrationError("the demonstration was stopped before it was finished; nothing was saved")
        raise DemonstrationError(
            f"the demonstration did not finish within {max_seconds:.0f} s of robot time; finish it "
            "(X or Esc on the keyboard, done in the browser) once the sub-task is done"
        )
    return result.recorder.demonstration(), scenes


def fit_demonstration(
    task: TeachTask, demo: Demonstration, scenes: list[tuple[float, Scene]], known: Sequence[str]
) -> TeachProposal:
    """Cut ``demo`` into ``task``'s segments, name each (``known``: the library's names) and fit its DMP.

    Raises:
        DemonstrationError: the demonstration is not cut into the expected segments.
    """
    parts = segments(demo, len(task.segments))
    names: list[str] = []
    fitted: list[tuple[Segment, str, CartesianDMP, PoseTrajectory, Pose, bool]] = []
    for k, (seg, part) in enumerate(zip(task.segments, parts)):
        name = name_skill(task.subtask, seg.name_target, [*known, *names], segment=k)
        names.append(name)
        frame = target_frame(_scene_at(scenes, float(part.times[0])), seg.frame)
        local = to_frame(demonstration_trajectory(part), frame.position, frame.quaternion)
        dmp = CartesianDMP().fit_trajectory(local)
        fitted.append((seg, name, dmp, local, frame, bool(part.gripper_command[-1] <= CLOSED_COMMAND)))
    basic = expand([task.call]).subtasks[0].calls
    new_calls, edits = edit_sequence(basic, names, ends_gripping=fitted[-1][5])
    sequence = tuple(str(c) for c in new_calls)
    skills = []
    for k, (seg, name, dmp, local, frame, closed_at_end) in enumerate(fitted):
        last = k == len(fitted) - 1
        skills.append(
            StoredSkill(
                name=name,
                description=seg.description,
                target=seg.frame,
                dmp=dmp,
                demo=local,
                frame=frame,
                effects=task.goal if last else (),
                grasps=closed_at_end and not last,
                subtask=task.subtask,
                sequence=sequence,
            )
        )
    return TeachProposal(task, skills, new_calls, edits, round(demo.duration, 2), [round(p.duration, 2) for p in parts])


def save_proposal(library: DMPLibrary, proposal: TeachProposal) -> None:
    """Save the proposal's skills in one transaction, replacing skills of the same names (a skill taught again)."""
    library.save_all(proposal.skills, replace=True)


def demonstration_trajectory(demo: Demonstration) -> PoseTrajectory:
    """A recorded demonstration as the DMP fits it: times from 0, the gripper as commanded (0: grasp)."""
    return PoseTrajectory(demo.times - demo.times[0], demo.positions, demo.quaternions, demo.gripper_command)


def _status(robot: Servoing, st: TeleopState) -> str:
    p = np.round(st.pose.p, 3).tolist()
    line = f"t={st.time:5.1f} s  hand {p}  gripper {st.gripper_width * 1000:.0f} mm"
    if isinstance(robot, SimHSR):  # the simulator also knows its doors' angles
        w = robot.world
        line += "  " + ", ".join(f"{a} door {np.degrees(w.joint(f'{a}_door')):.0f} deg" for a in w.spec.appliances)
    return line


def _scene_at(scenes: list[tuple[float, Scene]], t: float) -> Scene:
    """The scene as it was at time ``t`` (the last one seen at or before it)."""
    best = scenes[0][1]
    for ts, sc in scenes:
        if ts > t + 1e-9:
            break
        best = sc
    return best
