"""The paper's tasks in simulation: scene requirements, goals, success.

``goal`` says what must hold after a task, as predicates (``core.goals``) that
``holds`` checks on the simulator's true state; the paper's motion sequences for the
tasks are the skills' (``skills.templates.paper_plan``). Door angles are radians
(0 = closed); a knob is on past ``KNOB_ON``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import Scene
from llmhrc.core.catalog import APPLIANCES, CLEAN_CLASSES, CONTAINERS, DOOR_CLOSED, DOOR_OPEN, GRASPABLES, KNOB_ON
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
    if p.name == "stacked":
        ok = any(on_top_of(world, x, y) and upright(world, x, 30.0) for x, y in ((a, b), (b, a)))
        return ok, "" if ok else f"neither of {a} and {b} is on the other"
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
STARTS_OPEN = np.radians(88.0)  # the door angle of tasks that begin with a door open


def _put_stack_goal(scene: Scene) -> Goal:
    cups = sorted(o.name for o in scene.of_class("cup"))
    return (P("on", ("apple", "plate")), P("stacked", (cups[0], cups[1])))


def _heat_goal(appliance: str) -> Callable[[Scene], Goal]:
    return lambda scene: (
        P("inside", ("apple", appliance)),
        P("door_closed", (appliance,)),
        P("powered", (appliance,)),
    )


def _fixed(*preds: Predicate) -> Callable[[Scene], Goal]:
    return lambda scene: tuple(preds)


def _clean_goal(scene: Scene) -> Goal:
    names = sorted(o.name for o in scene.objects if o.cls in CLEAN_CLASSES)
    return tuple(P("inside", (n, "storage_box")) for n in names)


TASKS: dict[str, SimTask] = {
    t.id: t
    for t in (
        SimTask(
            "put_stack",
            "put the apple on the plate and stack the cups",
            ("apple", "plate", "cup", "cup"),
            _put_stack_goal,
        ),
        SimTask("open_microwave", "open the microwave", (), _fixed(P("door_open", ("microwave",)))),
        SimTask(
            "close_microwave",
            "close the microwave",
            (),
            _fixed(P("door_closed", ("microwave",))),
            door_angles={"microwave": STARTS_OPEN},
        ),
        SimTask("power_on_microwave", "power on the microwave", (), _fixed(P("powered", ("microwave",)))),
        SimTask("warm_up_apple", "warm up the apple", ("apple",), _heat_goal("microwave")),
        SimTask(
            "clean_table",
            "clean the table",
            ("cup", "bottle", "bottle", "storage_box"),
            _clean_goal,
            exclusive=("cup", "bottle"),
        ),
        SimTask("open_oven", "open the oven", (), _fixed(P("door_open", ("oven",))), needs_hrc=True),
        SimTask("open_cabinet", "open the cabinet", (), _fixed(P("door_open", ("cabinet",))), needs_hrc=True),
        SimTask("roast_apple", "roast the apple", ("apple",), _heat_goal("oven"), needs_hrc=True),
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
