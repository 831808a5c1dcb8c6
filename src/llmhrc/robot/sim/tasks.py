"""The paper's tasks in simulation: scene requirements, goals, success.

``goal`` says what must hold after a task, as predicates (``core.goals``) that
``holds`` checks on the simulator's true state; the paper's motion sequences for the
tasks are the skills' (``skills.templates.paper_plan``). Door angles are radians
(0 = closed); a knob is on past ``KNOB_ON``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from llmhrc.core import Scene
from llmhrc.core.catalog import (
    APPLIANCES,
    BESIDE_MAX,
    CLEAN_CLASSES,
    CONTAINERS,
    DOOR_CLOSED,
    DOOR_OPEN,
    GRASPABLES,
    KNOB_ON,
    TABLE_HEIGHT,
)
from llmhrc.core.geometry import rot_z
from llmhrc.core.goals import Goal, Predicate
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.truth import object_center, true_scene
from llmhrc.robot.sim.world import World

OPEN_ANGLE_DEG = 88.0  # how far base_cycle_move swings a door open
KNOB_TURN_DEG = 90.0
KNOB_OFF = 0.35  # radians (20°): a knob turned back this far is off
HANDOVER_TOLERANCE = 0.12  # metres from the hand-over point that count as held out to the person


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


def _supported(world: World, obj: str) -> str | None:
    """What ``obj`` rests on or in (an appliance, a container, another object), or None."""
    for a in world.spec.appliances:
        if inside_appliance(world, obj, a):
            return a
    for other in world.spec.objects:
        if other != obj and (on_top_of(world, obj, other) or on_top_of(world, obj, other, inside=True)):
            return other
    return None


def on_table(world: World, obj: str) -> bool:
    """Standing on the table top itself (upright, not on or in anything)."""
    bottom = world.body_pos(obj)[2]
    return abs(bottom - TABLE_HEIGHT) <= 0.02 and upright(world, obj, 30.0) and _supported(world, obj) is None


def lifted(world: World, obj: str) -> bool:
    """Off the table and resting on nothing: in the hand."""
    bottom = world.body_pos(obj)[2]
    return bottom > TABLE_HEIGHT + 0.025 and _supported(world, obj) is None


def holds(world: World, p: Predicate) -> tuple[bool, str]:
    """Does one goal predicate hold in the simulator? (ok, why not)"""
    if p.name == "off":
        (a,) = p.args
        ang = knob_angle(world, a)
        return ang <= KNOB_OFF, "" if ang <= KNOB_OFF else f"{a} still on (knob at {np.degrees(ang):.0f} deg)"
    if p.name in ("holding", "given"):
        (o,) = p.args
        if not lifted(world, o):
            return False, f"{o} is not in the hand"
        if p.name == "given":
            d = float(np.linalg.norm(object_center(world, o) - np.asarray(kitchen.HANDOVER_POINT)))
            return (
                d <= HANDOVER_TOLERANCE,
                "" if d <= HANDOVER_TOLERANCE else f"{o} held {d:.2f} m from the hand-over point",
            )
        return True, ""
    if p.name == "on_table":
        (o,) = p.args
        ok = on_table(world, o)
        return ok, "" if ok else f"{o} is not standing on the table"
    if p.name == "beside":
        o, b = p.args
        gap = float(np.hypot(*(world.body_pos(o)[:2] - world.body_pos(b)[:2])))
        ok = on_table(world, o) and gap <= BESIDE_MAX
        return ok, "" if ok else f"{o} is not on the table beside {b} ({gap:.2f} m apart)"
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


def appliance_facts(world: World) -> tuple[Predicate, ...]:
    """Each appliance's door and knob as the simulator has them (what the planner's state starts from)."""
    out: list[Predicate] = []
    for a in world.spec.appliances:
        ang = door_angle(world, a)
        if ang >= DOOR_OPEN:
            out.append(Predicate("door_open", (a,)))
        if APPLIANCES[a].has_knob and knob_angle(world, a) >= KNOB_ON:
            out.append(Predicate("powered", (a,)))
    return tuple(out)


def shut_in_facts(world: World) -> tuple[Predicate, ...]:
    """What stands inside an appliance whose door is closed, where no camera sees it (what the robot
    knows from having put it there, or from being told)."""
    out: list[Predicate] = []
    for a in world.spec.appliances:
        if door_angle(world, a) > DOOR_CLOSED:
            continue
        out += [Predicate("inside", (o, a)) for o in world.spec.objects if inside_appliance(world, o, a)]
    return tuple(out)


def set_start(world: World, facts: Goal) -> None:
    """Make ``facts`` true in the simulator before a run: knobs on, doors open, objects put in or on things.

    Raises:
        ValueError: a fact the simulator cannot set up (a name it does not hold, an object in the hand).
    """
    m, d = world.model, world.data
    for p in facts:
        if any(a not in world.spec.objects and a not in world.spec.appliances for a in p.args):
            raise ValueError(
                f"cannot start with {p}: this scene holds {', '.join([*world.spec.objects, *world.spec.appliances])}"
            )
        if p.name == "powered":
            d.qpos[m.jnt_qposadr[m.joint(f"{p.args[0]}_knob").id]] = np.radians(KNOB_TURN_DEG)
        elif p.name == "door_open":
            d.qpos[m.jnt_qposadr[m.joint(f"{p.args[0]}_door").id]] = STARTS_OPEN
        elif p.name in ("inside", "on") and p.args[1] in world.spec.appliances:
            g = APPLIANCES[p.args[1]]
            (x0, x1), (y0, y1), (z0, _) = g.cavity
            local = np.array([(x0 + x1) / 2, (y0 + y1) / 2, z0 + 0.003])
            _place(world, p.args[0], world.body_pos(p.args[1]) + world.body_mat(p.args[1]) @ local)
        elif p.name in ("inside", "on"):
            b = p.args[1]
            cls = world.spec.objects[b].cls
            top = CONTAINERS[cls].floor if cls in CONTAINERS else GRASPABLES[cls].height
            _place(world, p.args[0], world.body_pos(b) + np.array([0.0, 0.0, top + 0.003]))
        elif p.name not in ("door_closed", "off", "on_table"):
            raise ValueError(f"cannot start with {p}: the simulator sets up powered, door_open, inside and on")
    mujoco.mj_forward(m, d)
    world.step(int(0.5 / m.opt.timestep))  # let what was put somewhere settle


def _place(world: World, obj: str, bottom: np.ndarray) -> None:
    m, d = world.model, world.data
    adr = int(m.jnt_qposadr[m.body(obj).jntadr[0]])
    d.qpos[adr : adr + 3] = bottom
    d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
    d.qvel[int(m.jnt_dofadr[m.body(obj).jntadr[0]]) : int(m.jnt_dofadr[m.body(obj).jntadr[0]]) + 6] = 0.0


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


def task_of_command(command: str) -> SimTask | None:
    """The paper's task whose command this is, word for word (case and outer spaces aside), or None."""
    said = command.strip().lower()
    return next((t for t in TASKS.values() if t.command == said), None)


def instance(task_id: str, seed: int) -> TaskInstance:
    """The scene of ``task_id`` drawn with ``seed``, its true object list and its goal."""
    if task_id not in TASKS:
        raise KeyError(f"unknown task {task_id!r}; tasks: {', '.join(TASKS)}")
    task = TASKS[task_id]
    world = World(task.scene_spec(seed))
    scene = true_scene(world)
    return TaskInstance(task, seed, world, scene, task.goal(scene), task.open_doors())
