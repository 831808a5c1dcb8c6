"""What a Session is set up with: its configuration, its perceiver, its robot and what it knows of the
task beyond what perception sees (a ``TaskWorld``), and the error for a bad set-up.

By default the robot is the simulated HSR in the configured task's kitchen and the task world reads
the simulator; a Session given its own robot is given its own task world too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from llmhrc.core import LlmhrcError, Scene
from llmhrc.core.goals import Goal, Predicate
from llmhrc.runtime.perceive import Perceiver, ScanPerceiver, TruthPerceiver

if TYPE_CHECKING:
    from llmhrc.robot.base import Robot
    from llmhrc.robot.ros2.mapping import Ros2Mapping
    from llmhrc.robot.ros2.mirror import SimMirror
    from llmhrc.robot.sim.robot import SimConfig, SimHSR

DETECTORS = ("yolo", "segmentation", "truth")
DEMONSTRATORS = ("scripted", "browser", "keyboard")


class SessionError(LlmhrcError):
    """A request the session cannot take in its current state (the message says why and what to do)."""


@dataclass(frozen=True)
class SessionConfig:
    """What a session runs on.

    Attributes:
        task: the simulated task whose scene (and goal, for its own command) to use; None: a
            generic kitchen of ``seed``.
        detector: ``yolo`` (default), ``segmentation`` (the simulator's masks) or ``truth``.
        library: the DMP library file (default: the user's, see ``skills.dmp_library``).
        runs_dir: where run logs go (default: ``<data folder>/runs``).
        realtime: pace the simulation to the wall clock (1.0) for a person watching; 0: fast.
        auto_run: approve plans and teach (with the scripted demonstrator) without asking.
        demonstrator: who teaches: ``scripted``, ``browser`` or ``keyboard``.
        render_hz: head-camera frames per simulated second for the view and the video.
        keep_frames: keep every frame for a video (``frames``).
    """

    task: str | None = "warm_up_apple"
    seed: int = 0
    detector: str = "yolo"
    weights: Path | None = None
    library: Path | None = None
    runs_dir: Path | None = None
    realtime: float = 0.0
    auto_run: bool = False
    demonstrator: str = "scripted"
    render_hz: float = 5.0
    keep_frames: bool = False


def make_perceiver(detector: str, weights: Path | None = None) -> Perceiver:
    """The perceiver for ``detector`` (one of ``DETECTORS``)."""
    if detector == "truth":
        return TruthPerceiver()
    if detector not in DETECTORS:
        raise SessionError(f"unknown detector {detector!r}: use one of {', '.join(DETECTORS)}")
    from llmhrc.perception.detectors import make_detector

    # tiled detection: objects far across the table are too small for the model's 320 px input
    tiled = {"tiles": True} if detector == "yolo" else {}
    return ScanPerceiver(make_detector(detector, weights, **tiled))


class TaskWorld(Protocol):
    """What the Session knows of the task beyond what perception sees."""

    def facts(self) -> tuple[Predicate, ...]:
        """What holds now that the camera cannot see (a knob turned on, a door open, an apple inside
        the closed microwave: ``runtime.perceive.recall_hidden`` adds such objects to the scene)."""
        ...

    def open_doors(self) -> tuple[str, ...]:
        """The appliances whose doors the task starts with open."""
        ...

    def task_goal(self, command: str, scene: Scene) -> Goal:
        """The task's own goal when ``command`` is the task's command, else nothing (the planner states one)."""
        ...

    def goal_holds(self, goal: Goal) -> tuple[bool, str]:
        """Whether ``goal`` holds in the world now; the reasons where it does not."""
        ...

    def known_scene(self) -> Scene:
        """The scene as the task's world knows it now: a plan is checked in it before anything was
        perceived, and a demonstration is recorded against it tick by tick (the simulator: its truth)."""
        ...


@dataclass
class SimTaskWorld:
    """The simulator's knowledge of the task: its kitchen's doors and knobs, its goal, its success check."""

    robot: SimHSR
    task: str | None

    def facts(self) -> tuple[Predicate, ...]:
        from llmhrc.robot.sim.tasks import appliance_facts, shut_in_facts

        return (*appliance_facts(self.robot.world), *shut_in_facts(self.robot.world))

    def open_doors(self) -> tuple[str, ...]:
        from llmhrc.robot.sim.tasks import TASKS

        task = TASKS.get(self.task or "")
        return task.open_doors() if task else ()

    def task_goal(self, command: str, scene: Scene) -> Goal:
        from llmhrc.robot.sim.tasks import task_of_command

        task = task_of_command(command)
        return task.goal(scene) if task is not None and task.id == self.task else ()

    def goal_holds(self, goal: Goal) -> tuple[bool, str]:
        from llmhrc.robot.sim.tasks import goal_holds

        return goal_holds(self.robot.world, goal)

    def known_scene(self) -> Scene:
        from llmhrc.robot.sim.truth import true_scene

        return true_scene(self.robot.world)


def sim_task(task: str, seed: int, start: Goal = (), config: SimConfig | None = None) -> tuple[SimHSR, SimTaskWorld]:
    """The simulated HSR in scene ``seed`` of ``task`` (of ``robot.sim.tasks.TASKS``) with the facts
    ``start`` set up first (``inside(apple, microwave)``), and its task world; the caller closes the robot."""
    from llmhrc.robot.sim.robot import SimHSR
    from llmhrc.robot.sim.tasks import TASKS, set_start

    if task not in TASKS:
        raise SessionError(f"unknown task {task!r}; tasks: {', '.join(TASKS)}")
    robot = SimHSR(TASKS[task].scene_spec(seed), config)
    try:
        set_start(robot.world, start)
    except Exception:
        robot.close()
        raise
    return robot, SimTaskWorld(robot, task)


def sim_robot(config: SessionConfig) -> SimHSR:
    """The simulated HSR in the configured task's kitchen (or a generic kitchen of the seed)."""
    from llmhrc.robot.sim import kitchen
    from llmhrc.robot.sim.robot import SimConfig, SimHSR
    from llmhrc.robot.sim.tasks import TASKS

    if config.task is not None and config.task not in TASKS:
        raise SessionError(f"unknown task {config.task!r}; tasks: {', '.join(TASKS)}")
    spec = TASKS[config.task].scene_spec(config.seed) if config.task else kitchen.generate(config.seed)
    return SimHSR(spec, SimConfig(render_hz=config.render_hz))


ROBOTS = ("sim", "ros2")


@dataclass
class RealTaskWorld:
    """What is known of a task on a real robot beyond perception: nothing. Doors and knobs are
    taken as shut and off, and the goal is not observed (a run that finishes every step is done)."""

    def facts(self) -> tuple[Predicate, ...]:
        return ()

    def open_doors(self) -> tuple[str, ...]:
        return ()

    def task_goal(self, command: str, scene: Scene) -> Goal:
        return ()

    def goal_holds(self, goal: Goal) -> tuple[bool, str]:
        return True, "every step succeeded; the goal itself is not observed on a real robot"

    def known_scene(self) -> Scene:
        return Scene(())


def ros2_task(task: str | None = None, mapping: Ros2Mapping | None = None) -> tuple[Robot, TaskWorld]:
    """The ROS 2 robot of ``mapping`` (default ``[robot.ros2]``) and its task world: where the robot is
    ``llmhrc sim ros2-bridge``, a ``Ros2SimRobot`` and the bridge's simulator rebuilt from its state
    topic (its task, goal and truth); else a ``Ros2Robot`` and ``RealTaskWorld``. The caller closes
    the robot.

    Raises:
        SessionError: ROS 2 is not installed, or the robot did not come up (the message says what to do).
    """
    from llmhrc.robot.ros2.link import RobotLinkError

    try:
        from llmhrc.robot.ros2.link import Ros2Link
        from llmhrc.robot.ros2.mapping import Ros2Mapping
        from llmhrc.robot.ros2.mirror import SimMirror
        from llmhrc.robot.ros2.robot import Ros2Robot
        from llmhrc.robot.ros2.sim_robot import Ros2SimRobot

        mapping = mapping or Ros2Mapping.load()
        link = Ros2Link(mapping)
    except (RobotLinkError, ImportError) as e:
        raise SessionError(str(e)) from None
    try:
        link.wait_ready()
        try:
            mirror: SimMirror | None = SimMirror(link, timeout=2.0)
        except RobotLinkError:
            mirror = None
        robot = (Ros2SimRobot if mirror is not None else Ros2Robot)(mapping, link=link)
    except RobotLinkError as e:
        link.close()
        raise SessionError(str(e)) from None
    if mirror is None:
        return robot, RealTaskWorld()
    if task is not None and mirror.task != task:
        robot.close()
        raise SessionError(
            f"the bridge serves task {mirror.task!r} (seed {mirror.seed}), not {task!r}: start it with "
            f"`llmhrc sim ros2-bridge --task {task}` or leave --task out"
        )
    robot.world = mirror.world  # type: ignore[attr-defined]  # the scripted demonstrator sees the kitchen
    robot.on_tick.append(mirror.sync)  # kept in step while the robot moves
    robot.on_restore.append(mirror.restored)  # type: ignore[attr-defined]  # (a Ros2SimRobot: the bridge)
    return robot, MirrorTaskWorld(robot, mirror)


class MirrorTaskWorld:
    """``SimTaskWorld`` on the bridge's simulator as its state topic shows it (synced before each read)."""

    def __init__(self, robot: Robot, mirror: SimMirror) -> None:
        self._robot, self._mirror = robot, mirror
        self.task = mirror.task
        self._sim = SimTaskWorld(mirror, mirror.task)  # type: ignore[arg-type]  # it reads .world only

    def _synced(self) -> SimTaskWorld:
        self._mirror.sync(after=self._robot.time)
        return self._sim

    def facts(self) -> tuple[Predicate, ...]:
        return self._synced().facts()

    def open_doors(self) -> tuple[str, ...]:
        return self._sim.open_doors()

    def task_goal(self, command: str, scene: Scene) -> Goal:
        return self._sim.task_goal(command, scene)

    def goal_holds(self, goal: Goal) -> tuple[bool, str]:
        return self._synced().goal_holds(goal)

    def known_scene(self) -> Scene:
        return self._synced().known_scene()


def bridged_ros2_task(task: str, seed: int, start: Goal = ()) -> tuple[Robot, TaskWorld]:
    """``sim_task`` over ROS 2: `llmhrc sim ros2-bridge` for scene ``seed`` of ``task`` (with ``start``)
    in a child process on a DDS domain of its own, and ``ros2_task`` connected to it (``llmhrc eval
    --robot ros2``). Closing the robot stops the bridge."""
    import os
    import shutil
    import subprocess
    import sys

    from llmhrc.robot.ros2.dds import claim_domain
    from llmhrc.robot.ros2.mapping import Ros2Mapping

    domain, release = claim_domain()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    exe = shutil.which("llmhrc") or str(Path(sys.executable).with_name("llmhrc"))
    args = [exe, "sim", "ros2-bridge", "--task", task, "--seed", str(seed)]
    for fact in start:
        args += ["--start", str(fact)]
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def stop() -> None:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        release()

    try:
        robot, world = ros2_task(task, Ros2Mapping.load(domain_id=domain))
    except SessionError as e:
        err = proc.stderr.read()[-800:] if proc.poll() is not None and proc.stderr else ""
        stop()
        raise SessionError(f"{e}{'; the bridge said: ' + err if err else ''}") from None
    robot.on_close.append(stop)  # type: ignore[attr-defined]
    return robot, world
