"""The Executor: runs a validated plan on a robot, sub-task by sub-task, and reports every step.

Before each sub-task it asks perception for a fresh scene (labels stay those of the command's
first scan). Before the sub-task's first reach it runs Algorithm 2: movable objects inside the
triangle between where the base will stand and the target are obstacles (the target itself,
appliances and their parts, and the held object never are); each is moved to a free place on the
table off the path, nearest obstacle first, an obstacle's own obstacles before it (at most
``max_removals`` deep, then it asks). A failed step leaves the robot holding still and the run
asks for help (``needs_help``) instead of carrying on; a stop or e-stop ends it at once.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import Failure, InvalidArgumentError, MotionCall, MotionResult, Plan, Pose, Scene, SceneObject
from llmhrc.core.catalog import BESIDE_MAX, CONTAINERS, GRASPABLES, TABLE_HEIGHT, Kind
from llmhrc.core.errors import LlmhrcError, UnknownObjectError
from llmhrc.core.scene import PLACES, TargetName
from llmhrc.perception.obstacles import obstacles_between, roomiest_place
from llmhrc.robot.abilities import HandsOver, KnowsGrasp, PlansReach, SetsDown, Stoppable, hold_still
from llmhrc.robot.base import Robot
from llmhrc.robot.targets import Held, in_container, local_xy
from llmhrc.runtime.control import RunControl, StoppedError
from llmhrc.runtime.events import EventBus, EventKind
from llmhrc.runtime.look_again import look_again
from llmhrc.runtime.perceive import Perceiver, RemembersPlacements, ScanPerceiver
from llmhrc.runtime.sequence import CallRecord, PlayableSkill, execute_call
from llmhrc.skills.learned import DMP_PUBLISH

MAX_REMOVALS = 3
# an object must stand this much nearer the base than the target to be in the way: neighbours on
# the table beside the target are inside the paper's triangle but not on the hand's path
OBSTACLE_SHORT_OF = 0.08
HELP_OPTIONS = ("teach", "retry", "skip", "abort")


@dataclass
class RunOutcome:
    """How a run ended.

    Attributes:
        status: ``done`` (every step ran), ``needs_help`` (a step failed or a path stayed blocked;
            the robot holds), ``held`` (the ``before`` gate held a sub-task back), ``stopped`` (stop or e-stop).
        failure: the failed step's category, if any.
        detail: why, for a person.
        failed_at: (sub-task, call) of the failed step; call is None when the sub-task could not start.
        records: every step of the plan that ran, in order.
        removals: what Algorithm 2 moved out of the way, as text.
    """

    status: str
    failure: Failure | None = None
    detail: str = ""
    failed_at: tuple[int, int | None] | None = None
    records: list[CallRecord] = field(default_factory=list)
    removals: list[str] = field(default_factory=list)

    @property
    def done(self) -> bool:
        return self.status == "done"


class _BlockedError(Exception):
    def __init__(self, failure: Failure, detail: str) -> None:
        super().__init__(detail)
        self.failure = failure
        self.detail = detail


def reach_name(call: MotionCall) -> str | None:
    """The target a call reaches for as it names it (``move_to_position(bowl_above)`` → ``bowl_above``),
    or None: where the base stands for it depends on the suffix (over a bowl, into it)."""
    if call.name == "move_to_position" and call.args and call.args[0] not in PLACES:
        return str(call.args[0])
    if call.name == "close_move" and call.args:
        return str(call.args[0])
    return None


def reach_target(call: MotionCall) -> str | None:
    """The object a call reaches for (``move_to_position(bowl_above)`` → ``bowl``), or None."""
    name = reach_name(call)
    return TargetName.parse(name).base if name is not None else None


def resting_bottom(scene: Scene, label: str, xy: np.ndarray, released: float) -> float:
    """Where the bottom of ``label``, let go with its bottom at ``released`` over ``xy``, comes to
    rest: on the highest support under it (a container's floor, an object's top, the table)."""
    supports = [TABLE_HEIGHT]
    for o in scene.objects:
        if o.name == label:
            continue
        bottom = o.position[2] - o.size[2] / 2
        if o.cls in CONTAINERS:
            if in_container(o, xy):
                supports.append(bottom + CONTAINERS[o.cls].floor)
        elif o.cls in GRASPABLES and float(np.hypot(*local_xy(o, xy))) <= GRASPABLES[o.cls].radius:
            supports.append(bottom + o.size[2])
    return min(released, max(supports))


class Executor:
    """Runs plans on ``robot`` with scenes from ``perceiver``; events go to ``bus``.

    Args:
        skills: taught skills ``dmp_publish`` may play, by name.
        control: pause / stop of this robot (attached here).
        max_removals: how deep obstacle removal may nest before the run asks for help.
        check_obstacles: run Algorithm 2 before each sub-task's first reach.
    """

    def __init__(
        self,
        robot: Robot,
        perceiver: Perceiver,
        *,
        skills: Mapping[str, PlayableSkill] | None = None,
        bus: EventBus | None = None,
        control: RunControl | None = None,
        max_removals: int = MAX_REMOVALS,
        check_obstacles: bool = True,
    ) -> None:
        self.robot = robot
        self.perceiver = perceiver
        self.skills = dict(skills or {})
        self.bus = bus or EventBus()
        self.control = control or RunControl()
        if isinstance(robot, Stoppable):
            self.control.attach(robot)
        self.max_removals = max_removals
        self.check_obstacles = check_obstacles
        self.scene: Scene | None = None
        self._unmoved = False  # nothing moved since `scene` was perceived
        self._upcoming: list[str] = []
        self._reached: str | None = None  # the object the last plan call reached for
        self._carrying: tuple[str, float] | None = None  # (label, grasp height) of what the hand took

    # ------------------------------------------------------------------------------------------

    def perceive(self, command: str | None = None, focus: Sequence[str] = ()) -> Scene:
        """A fresh scene from perception (also emitted as ``perceived``). With the ``command`` it is
        for (its first scan), a scan that leaves the scene short of what the command needs, or with
        objects that may hide others, is followed by a second look (``looked_again``). With ``focus``
        (the objects a sub-task works on), only the views that take them in are taken."""
        scene = self.perceiver.scene(self.robot, focus)
        if command is not None and isinstance(self.perceiver, ScanPerceiver):
            look = look_again(self.robot, self.perceiver, command)
            if look is not None:
                scene = self.perceiver.current
                self.bus.emit(EventKind.LOOKED_AGAIN, **look.to_json())
        self.scene = scene
        self._unmoved = True
        self.bus.emit(
            EventKind.PERCEIVED,
            detector=self.perceiver.name,
            objects=[
                {"name": o.name, "class": o.cls, "position": [round(v, 3) for v in o.position]} for o in scene.objects
            ],
        )
        return scene

    def run(
        self, plan: Plan, *, start: tuple[int, int] = (0, 0), before: Callable[[int], str | None] | None = None
    ) -> RunOutcome:
        """Run ``plan`` from sub-task ``start[0]``, call ``start[1]``; see the module docstring.

        ``before(k)`` is asked as each sub-task ``k`` starts from its first call: a reason stops the run
        there, the robot holding (status ``held``), before anything of that sub-task moves.
        """
        out = RunOutcome("done")
        try:
            for i in range(start[0], len(plan.subtasks)):
                st = plan.subtasks[i]
                self.control.checkpoint()
                first = start[1] if i == start[0] else 0
                why = before(i) if before is not None and first == 0 else None
                if why:
                    hold_still(self.robot)
                    out.status, out.detail, out.failed_at = "held", why, (i, None)
                    return out
                self.bus.emit(EventKind.SUBTASK_STARTED, subtask=i, description=st.description)
                # the scene of a scan after which nothing moved is still the scene: scan once per sub-task
                focus = _objects_of(st.calls)
                scene = self.scene if self.scene is not None and self._unmoved else self.perceive(focus=focus)
                cleared = not self.check_obstacles
                for j in range(first, len(st.calls)):
                    call = st.calls[j]
                    self.control.checkpoint()
                    self._upcoming = _targets_after(plan, i, j)
                    if call.name == DMP_PUBLISH.name and j > first:
                        scene = self.perceive(focus=focus)  # a taught skill needs its target where it is now
                    target = reach_target(call)
                    if not cleared and target is not None and target in scene:
                        cleared = True
                        try:
                            if self._clear_path(i, target, scene, 0, out, reach=reach_name(call)):
                                scene = self.perceive()
                        except _BlockedError as b:
                            return self._needs_help(out, (i, None), b.failure, b.detail)
                    self.bus.emit(EventKind.STEP_STARTED, subtask=i, call=j, text=str(call))
                    res = self._execute(call, scene)
                    out.records.append(CallRecord(st.description, call, res))
                    if not res.ok:
                        if res.failure is Failure.STOPPED and self.control.stopped:
                            raise StoppedError(self.control.emergency)
                        self.bus.emit(
                            EventKind.STEP_FAILED,
                            subtask=i,
                            call=j,
                            text=str(call),
                            failure=res.failure.value if res.failure else "",
                            detail=res.detail,
                        )
                        return self._needs_help(out, (i, j), res.failure, f"{call}: {res.detail}")
                    self.bus.emit(
                        EventKind.STEP_SUCCEEDED,
                        subtask=i,
                        call=j,
                        text=str(call),
                        detail=res.detail,
                        seconds=round(res.duration, 2),
                    )
                    self._note_carry(call, target, scene)
        except StoppedError as s:
            hold_still(self.robot)
            latency = self.control.stop_latency_ms()
            kind = EventKind.ESTOPPED if s.emergency else EventKind.STOPPED
            self.bus.emit(kind, latency_ms=None if latency is None else round(latency, 2))
            out.status, out.failure, out.detail = "stopped", Failure.STOPPED, str(s)
        return out

    # ------------------------------------------------------------------------------------------

    def _execute(self, call: MotionCall, scene: Scene) -> MotionResult:
        self._unmoved = False
        try:
            where = self._place_pose(call, scene)
            if isinstance(where, MotionResult):
                return where
            if where is not None:
                return self.robot.move_to_position(where, scene)
            res = execute_call(self.robot, call, scene, self.skills)
        except UnknownObjectError as e:  # perception does not see (or no longer sees) the object
            return MotionResult.failed(Failure.PERCEPTION_MISS, str(e))
        except InvalidArgumentError as e:  # an argument the robot refuses (out of range)
            return MotionResult.failed(Failure.UNREACHABLE, str(e))
        if not res.ok and call.name == DMP_PUBLISH.name and res.failure is not Failure.STOPPED:
            return MotionResult.failed(Failure.DMP_FAILED, res.detail, res.duration)
        return res

    def _place_pose(self, call: MotionCall, scene: Scene) -> Pose | MotionResult | None:
        """The pose of a place target (``table``, ``person``, ``X_beside``), found here; None for others."""
        if call.name != "move_to_position" or not call.args:
            return None
        target = TargetName.parse(str(call.args[0]))
        if str(target) not in ("table", "person") and target.suffix != "_beside":
            return None
        if str(target) == "person":
            if not isinstance(self.robot, HandsOver):
                return MotionResult.failed(Failure.UNREACHABLE, "this robot has no pose to hand things over")
            return self.robot.handover_pose()
        if not isinstance(self.robot, SetsDown):
            return MotionResult.failed(Failure.UNREACHABLE, "this robot cannot find a free spot on the table")
        held = self._grasped()
        if held is None:
            return MotionResult.failed(Failure.UNREACHABLE, f"{call}: the hand holds nothing to set down")
        what = scene.get(held.name) if held.name in scene else SceneObject(held.name, held.cls, (0.0, 0.0, 0.0))
        area = self.robot.table_area()
        approach = self.robot.table_place_pose(area[0][0], area[1][0]).rotation[:, 2]
        if target.suffix == "_beside":
            near = scene.get(target.base)  # raises UnknownObjectError → a perception miss
            beside = SceneObject(what.name, what.cls, near.position, what.size)
            # the roomiest spot that is still beside it
            spot = roomiest_place(scene, beside, area, [], approach=approach, within=BESIDE_MAX)
            if spot is None:
                return MotionResult.failed(
                    Failure.UNREACHABLE, f"{call}: the table has no free spot for {held.name} beside {target.base}"
                )
        else:
            spot = roomiest_place(scene, what, area, [], approach=approach)
            if spot is None:
                return MotionResult.failed(Failure.UNREACHABLE, f"{call}: the table has no free spot for {held.name}")
        self.bus.emit(EventKind.MESSAGE, text=f"{call}: setting {held.name} down at ({spot[0]:.2f}, {spot[1]:.2f})")
        return self.robot.table_place_pose(*spot)

    def _note_carry(self, call: MotionCall, target: str | None, scene: Scene) -> None:
        """Follow what the hand takes and puts down, and tell the perceiver where it was put
        (``placed``): an object put where the head cannot see it (deep in a box, behind a door)
        would otherwise stay, for perception, where it was last seen."""
        if target is not None:
            self._reached = target
        if call.name != "gripper_control":
            return
        held = self._grasped()
        if held is not None and self._carrying is None and self._reached in scene:
            self._carrying = (self._reached, float(held.grasp_height))
        elif held is None and self._carrying is not None:
            label, lift = self._carrying
            self._carrying = None
            if isinstance(self.perceiver, RemembersPlacements) and label in scene:
                hand = self.robot.end_effector_pose().p
                bottom = resting_bottom(scene, label, hand[:2], float(hand[2]) - lift)
                self.perceiver.placed(label, (float(hand[0]), float(hand[1]), bottom + scene.get(label).size[2] / 2))

    def _needs_help(
        self, out: RunOutcome, at: tuple[int, int | None], failure: Failure | None, detail: str
    ) -> RunOutcome:
        hold_still(self.robot)
        out.status, out.failure, out.detail, out.failed_at = "needs_help", failure, detail, at
        self.bus.emit(
            EventKind.HELP_NEEDED,
            subtask=at[0],
            call=at[1],
            reason=detail,
            failure=failure.value if failure else "",
            options=list(HELP_OPTIONS),
        )
        return out

    def _reach_base(self, target: str, scene: Scene) -> tuple[float, float, float]:
        if isinstance(self.robot, PlansReach):
            try:
                return self.robot.reach_base(target, scene)
            except (InvalidArgumentError, LlmhrcError, KeyError):
                pass
        return self.robot.base_pose()

    def _grasped(self) -> Held | None:
        return self.robot.held if isinstance(self.robot, KnowsGrasp) else None

    def _held(self) -> tuple[str, ...]:
        held = self._grasped()
        return (held.name,) if held is not None else ()

    def _clear_path(
        self, subtask: int, target: str, scene: Scene, depth: int, out: RunOutcome, reach: str | None = None
    ) -> bool:
        """Move what blocks ``target`` (reached as ``reach``: ``plate_above``) out of the way (Algorithm 2);
        True if anything was moved."""
        base = self._reach_base(reach or target, scene)
        # only what the hand can pick up is moved; open containers are low and passed over
        blocking = obstacles_between(
            scene, target, base, ignore=self._held(), kinds=(Kind.GRASPABLE,), short_of=OBSTACLE_SHORT_OF
        )
        if not blocking:
            return False
        self._unmoved = False
        if depth >= self.max_removals:
            raise _BlockedError(
                Failure.COLLISION,
                f"{target} is still blocked by {', '.join(o.name for o in blocking)} after {depth} nested "
                "removals: move them by hand or teach the sub-task",
            )
        self.bus.emit(
            EventKind.OBSTACLE, subtask=subtask, target=target, obstacles=[o.name for o in blocking], depth=depth
        )
        for obs in blocking:
            self._clear_path(subtask, obs.name, scene, depth + 1, out)
            self._remove(subtask, obs, target, base, scene, out)
            scene = self.perceive()
        return True

    def _remove(
        self,
        subtask: int,
        obs: SceneObject,
        target: str,
        base: tuple[float, float, float],
        scene: Scene,
        out: RunOutcome,
    ) -> None:
        if not isinstance(self.robot, SetsDown):
            raise _BlockedError(
                Failure.COLLISION, f"{obs.name} blocks {target} and this robot cannot clear a path itself"
            )
        keep = [(np.asarray(base[:2], float), scene.get(target).p[:2])]
        for later in self._upcoming:  # and every path the rest of the plan reaches along
            name = TargetName.parse(later).base
            if name in scene and name != obs.name:
                keep.append((np.asarray(self._reach_base(later, scene)[:2], float), scene.get(name).p[:2]))
        spot = roomiest_place(scene, obs, self.robot.table_area(), keep)
        if spot is None:
            raise _BlockedError(Failure.COLLISION, f"{obs.name} blocks {target} and the table has no free place for it")
        steps: list[tuple[str, Callable[[], MotionResult]]] = [
            (f"move_to_position({obs.name})", lambda: self.robot.move_to_position(obs.name, scene)),
            ("gripper_control(close)", lambda: self.robot.gripper_control("close")),
            (
                f"move_to_position(table at {spot[0]:.2f}, {spot[1]:.2f})",
                lambda: self.robot.move_to_position(self.robot.table_place_pose(*spot), scene),
            ),
            ("gripper_control(open)", lambda: self.robot.gripper_control("open")),
        ]
        for text, step in steps:
            self.control.checkpoint()
            self.bus.emit(EventKind.STEP_STARTED, subtask=subtask, call=None, text=text, removal=True)
            try:
                res = step()
            except (InvalidArgumentError, UnknownObjectError) as e:
                res = MotionResult.failed(Failure.UNREACHABLE, str(e))
            if not res.ok:
                if res.failure is Failure.STOPPED and self.control.stopped:
                    raise StoppedError(self.control.emergency)
                self.bus.emit(
                    EventKind.STEP_FAILED,
                    subtask=subtask,
                    call=None,
                    text=text,
                    failure=res.failure.value if res.failure else "",
                    detail=res.detail,
                    removal=True,
                )
                raise _BlockedError(
                    res.failure or Failure.UNREACHABLE, f"clearing {obs.name} off the path: {res.detail}"
                )
            self.bus.emit(EventKind.STEP_SUCCEEDED, subtask=subtask, call=None, text=text, removal=True)
        out.removals.append(f"{obs.name} → table at ({spot[0]:.2f}, {spot[1]:.2f})")


def _objects_of(calls: Sequence[MotionCall]) -> list[str]:
    """The objects ``calls`` name (``bowl_above`` → ``bowl``), each once."""
    out: list[str] = []
    for c in calls:
        for a in c.args:
            if isinstance(a, str):
                base = TargetName.parse(a).base
                if base not in out:
                    out.append(base)
    return out


def _targets_after(plan: Plan, subtask: int, call: int) -> list[str]:
    """The targets the plan reaches for from (subtask, call) on, as the calls name them, in order, each once."""
    out: list[str] = []
    for i in range(subtask, len(plan.subtasks)):
        calls = plan.subtasks[i].calls[call if i == subtask else 0 :]
        for c in calls:
            t = reach_name(c)
            if t is not None and t not in out:
                out.append(t)
    return out
