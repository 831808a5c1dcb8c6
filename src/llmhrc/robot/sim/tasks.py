"""The paper's tasks in simulation: scene requirements, the paper's own motion sequence, success.

``sequence`` builds the motion-function sequence of the paper's section IV for each
task against the scene's names; ``goal`` says what must hold after it, as predicates
(``core.goals``) that ``holds`` checks on the simulator's true state. Door angles are
radians (0 = closed); a knob is on past ``KNOB_ON``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import MotionCall, Scene, SubTask
from llmhrc.core.catalog import APPLIANCES, CONTAINERS, DOOR_CLOSED, DOOR_OPEN, GRASPABLES, KNOB_ON
from llmhrc.core.geometry import rot_z
from llmhrc.core.goals import Goal, Predicate
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.truth import object_center, true_scene
from llmhrc.robot.sim.world import World

OPEN_ANGLE_DEG = 88.0  # how far base_cycle_move swings a door open
KNOB_TURN_DEG = 90.0


def door_angle(world: World, appliance: str) -> float:
    return world.joint(f"{appliance}_door")


def knob_angle(world: World, appliance: str) -> float:
    return world.joint(f"{appliance}_knob")


def door_radius(appliance: str) -> float:
    """The paper's ``radius_door2axis``: hinge to handle, along the door."""
    return APPLIANCES[appliance].handle_offset


def inside_appliance(world: World, obj: str, appliance: str, margin: float = 0.0) -> bool:
    """Is ``obj``'s centre inside the appliance's cavity?"""
    g = APPLIANCES[appliance]
    c = object_center(world, obj)
    local = rot_z(-_yaw(world, appliance)) @ (c - world.body_pos(appliance))
    (x0, x1), (y0, y1), (z0, z1) = g.cavity
    return (
        x0 - margin <= local[0] <= x1 + margin
        and y0 - margin <= local[1] <= y1 + margin
        and z0 - 0.02 <= local[2] <= z1
    )


def on_top_of(world: World, obj: str, support: str, *, inside: bool = False) -> bool:
    """Is ``obj`` resting on (or in) ``support``: within its footprint and just above its floor or top?"""
    b = world.body_pos(obj)  # bottom centre
    s = world.body_pos(support)
    scls = world.spec.objects[support].cls
    if scls in CONTAINERS:
        k = CONTAINERS[scls]
        if inside:  # contained: centre within the walls and below the rim (lying or upright)
            local = rot_z(-_yaw(world, support)) @ (object_center(world, obj) - s)
            within = abs(local[0]) <= k.radius_x and abs(local[1]) <= k.radius_y
            return within and local[2] <= k.height + 0.03
        local = rot_z(-_yaw(world, support)) @ (b - s)
        within = abs(local[0]) <= k.radius_x and abs(local[1]) <= k.radius_y
        return within and -0.01 <= b[2] - s[2] - k.height <= 0.05
    g = GRASPABLES[scls]
    within = float(np.hypot(b[0] - s[0], b[1] - s[1])) <= g.radius * 0.9
    return within and abs(b[2] - (s[2] + g.height)) <= 0.02


def upright(world: World, obj: str, max_tilt_deg: float = 20.0) -> bool:
    z = world.body_mat(obj)[:, 2]
    return float(np.degrees(np.arccos(np.clip(z[2], -1, 1)))) <= max_tilt_deg


def _yaw(world: World, body: str) -> float:
    m = world.body_mat(body)
    return float(np.arctan2(m[1, 0], m[0, 0]))


@dataclass(frozen=True)
class SimTask:
    """One of the paper's tasks.

    Attributes:
        id: task id, e.g. ``warm_up_apple``.
        command: the natural-language command a user would give.
        required: object classes the scene must contain.
        sequence: builds the paper's motion sequence (sub-tasks) for a scene.
        goal: the task's goal for a scene, as predicates (``core.goals``); the simulator
            checks them on its true state (``success``), the planner's feasibility
            checker on its symbolic state.
        door_angles: initial door angles.
        needs_hrc: the basic library cannot do it (the paper's one-shot tasks).
        exclusive: classes the scene holds exactly as many of as ``required`` lists.
    """

    id: str
    command: str
    required: tuple[str, ...]
    sequence: Callable[[Scene], list[SubTask]]
    goal: Callable[[Scene], Goal]
    door_angles: dict[str, float] = field(default_factory=dict)
    needs_hrc: bool = False
    exclusive: tuple[str, ...] = ()

    def scene_spec(self, seed: int) -> kitchen.SceneSpec:
        """The randomised scene for one trial of this task."""
        return kitchen.generate(seed, required=self.required, door_angles=self.door_angles, exclusive=self.exclusive)

    def open_doors(self) -> tuple[str, ...]:
        """Appliances whose door starts open in this task's scenes."""
        return tuple(a for a, ang in self.door_angles.items() if ang > DOOR_CLOSED)

    def success(self, world: World) -> tuple[bool, str]:
        """Does the goal hold in the simulator's true state? (ok, what does not)"""
        return goal_holds(world, self.goal(true_scene(world)))


def holds(world: World, p: Predicate) -> tuple[bool, str]:
    """Does one goal predicate hold in the simulator? (ok, why not)"""
    if p.name in ("door_open", "door_closed"):
        (a,) = p.args
        ang = door_angle(world, a)
        ok = ang >= DOOR_OPEN if p.name == "door_open" else ang <= DOOR_CLOSED
        return ok, "" if ok else f"{a} door at {np.degrees(ang):.0f} deg"
    if p.name == "powered":
        (a,) = p.args
        ang = knob_angle(world, a)
        return ang >= KNOB_ON, "" if ang >= KNOB_ON else f"{a} not powered on (knob at {np.degrees(ang):.0f} deg)"
    a, b = p.args
    if p.name == "inside":
        ok = inside_appliance(world, a, b) if b in APPLIANCES else on_top_of(world, a, b, inside=True)
        return ok, "" if ok else f"{a} is not in the {b}"
    ok = on_top_of(world, a, b) and upright(world, a, 30.0)
    return ok, "" if ok else f"{a} is not on {b}"


def goal_holds(world: World, goal: Goal) -> tuple[bool, str]:
    """All of ``goal`` in the simulator; the reasons for each predicate that fails."""
    reasons = [why for ok, why in (holds(world, p) for p in goal) if not ok]
    return not reasons, "; ".join(reasons)


P = Predicate


def _c(name: str, *args: object) -> MotionCall:
    return MotionCall(name, tuple(args))  # type: ignore[arg-type]


def put_sequence(obj: str, dest: str, grip: str = "close") -> list[MotionCall]:
    """The paper's instructive example: init, object, close, init, destination, open, init."""
    return [
        _c("move_to_position", "init"),
        _c("move_to_position", obj),
        _c("gripper_control", grip),
        _c("move_to_position", "init"),
        _c("move_to_position", dest),
        _c("gripper_control", "open"),
        _c("move_to_position", "init"),
    ]


def open_sequence(appliance: str) -> list[MotionCall]:
    return [
        _c("move_to_position", f"{appliance}_handle"),
        _c("gripper_control", "close"),
        _c("base_cycle_move", door_radius(appliance), OPEN_ANGLE_DEG),
        _c("gripper_control", "open"),
        _c("move_to_position", "init"),
    ]


def close_sequence(appliance: str) -> list[MotionCall]:
    return [_c("close_move", appliance), _c("move_to_position", "init")]


def power_on_sequence(appliance: str) -> list[MotionCall]:
    return [
        _c("move_to_position", f"{appliance}_knob"),
        _c("gripper_control", "close"),
        _c("rotate_waist", KNOB_TURN_DEG),
        _c("gripper_control", "open"),
        _c("move_to_position", "init"),
    ]


def _put_stack(scene: Scene) -> list[SubTask]:
    """Put: the apple onto the plate; Stack: the leftmost-labelled cup onto the next one."""
    cups = sorted(o.name for o in scene.of_class("cup"))
    return [
        SubTask("put the apple on the plate", tuple(put_sequence("apple", "plate_above", "close_low"))),
        SubTask(f"stack {cups[0]} on {cups[1]}", tuple(put_sequence(cups[0], f"{cups[1]}_above"))),
    ]


def _put_stack_goal(scene: Scene) -> Goal:
    cups = sorted(o.name for o in scene.of_class("cup"))
    return (P("on", ("apple", "plate")), P("on", (cups[0], cups[1])))


def _heat_goal(appliance: str) -> Callable[[Scene], Goal]:
    return lambda scene: (
        P("inside", ("apple", appliance)),
        P("door_closed", (appliance,)),
        P("powered", (appliance,)),
    )


def _fixed(*preds: Predicate) -> Callable[[Scene], Goal]:
    return lambda scene: tuple(preds)


def _warm_up(scene: Scene) -> list[SubTask]:
    return [
        SubTask("open the microwave", tuple(open_sequence("microwave"))),
        SubTask("put the apple into the microwave", tuple(put_sequence("apple", "microwave_inside", "close_low"))),
        SubTask("close the microwave", tuple(close_sequence("microwave"))),
        SubTask("power on the microwave", tuple(power_on_sequence("microwave"))),
    ]


def _roast(scene: Scene) -> list[SubTask]:
    """The paper's roast sub-tasks written with the basic library only (open and close need HRC)."""
    return [
        SubTask("open the oven", tuple(open_sequence("oven"))),
        SubTask("put the apple into the oven", tuple(put_sequence("apple", "oven_inside", "close_low"))),
        SubTask("close the oven", tuple(close_sequence("oven"))),
        SubTask("power on the oven", tuple(power_on_sequence("oven"))),
    ]


def _clean_targets(names: list[str], cls_of: Callable[[str], str]) -> list[str]:
    return sorted(n for n in names if cls_of(n) in ("cup", "bottle"))


def _clean(scene: Scene) -> list[SubTask]:
    out = []
    for n in _clean_targets(scene.names(), lambda n: scene.get(n).cls):
        out.append(SubTask(f"put the {n} in the storage box", tuple(put_sequence(n, "storage_box_inside"))))
    return out


def _clean_goal(scene: Scene) -> Goal:
    return tuple(P("inside", (n, "storage_box")) for n in _clean_targets(scene.names(), lambda n: scene.get(n).cls))


def _single(task_id: str, command: str, calls: list[MotionCall], goal: Predicate, **kwargs: object) -> SimTask:
    """A short-horizon task: one sub-task whose description is the command itself."""
    return SimTask(task_id, command, (), lambda s: [SubTask(command, tuple(calls))], _fixed(goal), **kwargs)  # type: ignore[arg-type]


TASKS: dict[str, SimTask] = {
    t.id: t
    for t in (
        SimTask(
            "put_stack",
            "put the apple on the plate and stack the cups",
            ("apple", "plate", "cup", "cup"),
            _put_stack,
            _put_stack_goal,
        ),
        _single("open_microwave", "open the microwave", open_sequence("microwave"), P("door_open", ("microwave",))),
        _single(
            "close_microwave",
            "close the microwave",
            close_sequence("microwave"),
            P("door_closed", ("microwave",)),
            door_angles={"microwave": np.radians(OPEN_ANGLE_DEG)},
        ),
        _single(
            "power_on_microwave", "power on the microwave", power_on_sequence("microwave"), P("powered", ("microwave",))
        ),
        SimTask("warm_up_apple", "warm up the apple", ("apple",), _warm_up, _heat_goal("microwave")),
        SimTask(
            "clean_table",
            "clean the table",
            ("cup", "bottle", "bottle", "storage_box"),
            _clean,
            _clean_goal,
            exclusive=("cup", "bottle"),
        ),
        _single("open_oven", "open the oven", open_sequence("oven"), P("door_open", ("oven",)), needs_hrc=True),
        _single(
            "open_cabinet", "open the cabinet", open_sequence("cabinet"), P("door_open", ("cabinet",)), needs_hrc=True
        ),
        SimTask("roast_apple", "roast the apple", ("apple",), _roast, _heat_goal("oven"), needs_hrc=True),
    )
}

# the seven tasks of the paper's Tables I and II, in its order
PAPER_TASKS = (
    "put_stack",
    "open_microwave",
    "open_oven",
    "open_cabinet",
    "clean_table",
    "warm_up_apple",
    "roast_apple",
)


@dataclass(frozen=True)
class TaskInstance:
    """One randomised trial's starting point: the world, what the robot knows of it, the goal."""

    task: SimTask
    seed: int
    world: World
    scene: Scene
    goal: Goal
    open_doors: tuple[str, ...]


def instance(task_id: str, seed: int) -> TaskInstance:
    """The scene of ``task_id`` drawn with ``seed``, its true object list and its goal."""
    if task_id not in TASKS:
        raise KeyError(f"unknown task {task_id!r}; tasks: {', '.join(TASKS)}")
    task = TASKS[task_id]
    world = World(task.scene_spec(seed))
    scene = true_scene(world)
    return TaskInstance(task, seed, world, scene, task.goal(scene), task.open_doors())
