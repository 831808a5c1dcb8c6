"""Dataset scenes staged as the runtime meets them: things inside containers and appliances, and
things standing behind others.

A staged scene is a ``varied_spec`` scene whose free objects are then moved (their free joints set,
then settled by the physics): a graspable dropped into the storage box, the bowl or an appliance
whose door is opened for it, or set down just behind another object as seen from where the robot
stands. The labels still come from segmentation, so a partly hidden object is labelled with the box
of what the camera sees of it.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from llmhrc.core.catalog import APPLIANCES, CONTAINERS, GRASPABLES, TABLE_HEIGHT
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.world import World

SETTLE_STEPS = 300
BEHIND_GAP = (0.01, 0.12)  # free table between the front object and the one hidden behind it (m)
TABLE_BACK_MARGIN = 0.06
APPLIANCE_CLEARANCE = 0.06


def open_one_door(spec: kitchen.SceneSpec, rng: np.random.Generator) -> kitchen.SceneSpec:
    """The spec with one appliance's door opened wide (something will be put inside it)."""
    hinged = [a for a in spec.appliances if not APPLIANCES[a].push_latch]
    if not hinged:
        return spec
    a = str(rng.choice(hinged))
    limit = APPLIANCES[a].open_limit
    doors = {**spec.door_angles, a: float(rng.uniform(min(1.2, limit), limit))}
    return replace(spec, door_angles=doors)


def _set_free_body(world: World, name: str, xyz: np.ndarray, yaw: float) -> None:
    m, d = world.model, world.data
    j = m.joint(name).id
    qa, va = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
    d.qpos[qa : qa + 3] = xyz
    d.qpos[qa + 3 : qa + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    d.qvel[va : va + 6] = 0.0


def _radius(world: World, name: str) -> float:
    cls = world.spec.objects[name].cls
    if cls in GRASPABLES:
        return GRASPABLES[cls].radius
    return float(np.hypot(CONTAINERS[cls].radius_x, CONTAINERS[cls].radius_y))


def _graspables(world: World) -> list[str]:
    return [n for n, p in world.spec.objects.items() if p.cls in GRASPABLES]


def put_inside(world: World, rng: np.random.Generator, moved: set[str]) -> tuple[str, str] | None:
    """Drop one graspable into a container on the table or an open appliance: (the graspable, where)."""
    things = [n for n in _graspables(world) if n not in moved]
    holders = [n for n, p in world.spec.objects.items() if p.cls in ("storage_box", "bowl")]
    holders += [a for a, v in world.spec.door_angles.items() if v > 1.0]
    if not things or not holders:
        return None
    thing, holder = str(rng.choice(things)), str(rng.choice(holders))
    place_inside(world, thing, holder, rng)
    return thing, holder


def place_inside(world: World, thing: str, holder: str, rng: np.random.Generator) -> None:
    """Set graspable ``thing`` down inside ``holder`` (a container on the table or an appliance),
    somewhere on its floor that it fits."""
    yaw = float(rng.uniform(-np.pi, np.pi))
    r = GRASPABLES[world.spec.objects[thing].cls].radius
    if holder in APPLIANCES:
        (x0, x1), (y0, y1), (z0, _) = APPLIANCES[holder].cavity
        local = np.array([rng.uniform(x0 + r + 0.01, x1 - r - 0.01), rng.uniform(y0 + r, y1 - r), z0 + 0.004])
    else:
        c = CONTAINERS[world.spec.objects[holder].cls]
        slack_x, slack_y = max(0.0, c.radius_x - r - 0.02), max(0.0, c.radius_y - r - 0.02)
        local = np.array([rng.uniform(-slack_x, slack_x), rng.uniform(-slack_y, slack_y), c.floor + 0.004])
    xyz = world.body_pos(holder) + world.body_mat(holder) @ local
    _set_free_body(world, thing, xyz, yaw)
    mujoco.mj_forward(world.model, world.data)


def _clear_of_appliances(world: World, xy: np.ndarray, radius: float) -> bool:
    for a in world.spec.appliances:
        g = APPLIANCES[a]
        local = world.body_mat(a).T @ np.array([*(xy - world.body_pos(a)[:2]), 0.0])
        door_reach = g.door_width if world.spec.door_angles.get(a, 0.0) > 0.05 else 0.0
        if -door_reach - radius - APPLIANCE_CLEARANCE < local[0] < g.depth + radius and abs(local[1]) < (
            g.width / 2 + door_reach + radius + APPLIANCE_CLEARANCE
        ):
            return False
    return True


def put_behind(world: World, rng: np.random.Generator, moved: set[str]) -> tuple[str, str] | None:
    """Set one graspable down just behind another object, as seen from the robot's start pose:
    (the hidden graspable, the object in front of it)."""
    eye = np.array(world.spec.base[:2])
    things = [n for n in _graspables(world) if n not in moved]
    for _ in range(8):
        if not things:
            return None
        hidden = str(rng.choice(things))
        fronts = [n for n in world.spec.objects if n != hidden and n not in moved]
        if not fronts:
            return None
        front = str(rng.choice(fronts))
        r = _radius(world, hidden)
        gap = rng.uniform(*BEHIND_GAP)
        xy = spot_behind(world, hidden, front, eye, gap, aside=rng.uniform(-0.04, 0.04))
        on_table = (
            kitchen.TABLE_FRONT_X + r < xy[0] < kitchen.TABLE_FRONT_X + kitchen.TABLE_DEPTH - TABLE_BACK_MARGIN
            and abs(xy[1]) < kitchen.TABLE_HALF_LENGTH - 0.1
        )
        apart = all(
            np.linalg.norm(xy - world.body_pos(n)[:2]) > r + _radius(world, n) + 0.005
            for n in world.spec.objects
            if n != hidden
        )
        if on_table and apart and _clear_of_appliances(world, xy, r):
            set_down(world, hidden, xy, float(rng.uniform(-np.pi, np.pi)))
            return hidden, front
    return None


def spot_behind(world: World, thing: str, front: str, eye: np.ndarray, gap: float, aside: float = 0.0) -> np.ndarray:
    """Where on the table ``thing`` stands ``gap`` behind ``front`` on the line of sight from ``eye``
    (x, y), and ``aside`` off it."""
    f = world.body_pos(front)[:2]
    ray = (f - eye[:2]) / max(1e-6, float(np.linalg.norm(f - eye[:2])))
    side = np.array([-ray[1], ray[0]])
    return f + ray * (_radius(world, front) + _radius(world, thing) + gap) + side * aside


def set_down(world: World, thing: str, xy: np.ndarray, yaw: float = 0.0) -> None:
    """Move free object ``thing`` to stand on the table at ``xy`` (settle it with ``world.step``)."""
    _set_free_body(world, thing, np.array([xy[0], xy[1], TABLE_HEIGHT + 0.003]), yaw)
    mujoco.mj_forward(world.model, world.data)


def stage(world: World, rng: np.random.Generator) -> dict[str, str]:
    """Move objects into containers and behind others, then let them settle; returns what was staged
    (object → "inside storage_box1" / "behind cup2")."""
    staged: dict[str, str] = {}
    for _ in range(int(rng.integers(1, 3))):
        done = put_inside(world, rng, set(staged))
        if done is not None:
            staged[done[0]] = f"inside {done[1]}"
    fronts: set[str] = set()
    for _ in range(int(rng.integers(1, 3))):
        done = put_behind(world, rng, set(staged) | fronts)  # an object in front stays where it is
        if done is not None:
            staged[done[0]] = f"behind {done[1]}"
            fronts.add(done[1])
    world.step(SETTLE_STEPS)
    return staged
