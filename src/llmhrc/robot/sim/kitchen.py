"""The simulated kitchen: a scene specification drawn from a seed, and its MJCF.

The table stands with its front edge at ``TABLE_FRONT_X`` facing the robot
(which starts looking along +x). Appliances stand along the back of the table
on one side, free objects in front on the other side, spaced so the robot can
reach each one from the front. The same seed always gives the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import catalog
from llmhrc.core.catalog import APPLIANCES, CONTAINERS, GRASPABLES, TABLE_HEIGHT
from llmhrc.core.labelling import label_left_to_right
from llmhrc.robot.sim import hsr_model

TABLE_FRONT_X = 0.90
TABLE_YAW = 0.0  # the robot faces the table looking along +x
TABLE_DEPTH = 0.70
TABLE_HALF_LENGTH = 1.6
# the lift column must stay clear of the table edge; the base itself fits under the top
BASE_X_MAX = TABLE_FRONT_X - 0.14
STANDOFF_X = 0.22  # where "init" parks the base: the hand clears an open door
# where "person" holds an object out: over the table's front edge at chest height, in front of the robot
HANDOVER_POINT = (TABLE_FRONT_X - 0.02, 0.0, TABLE_HEIGHT + 0.34)

ALL_OBJECT_CLASSES = ("apple", "plate", "bowl", "cup", "cup", "cup", "bottle", "bottle", "storage_box")

COLORS = {
    "apple": "0.78 0.08 0.07 1",
    "cup": "0.25 0.45 0.85 1",
    "bottle": "0.10 0.55 0.25 1",
    "plate": "0.95 0.95 0.92 1",
    "bowl": "0.95 0.6 0.15 1",
    "storage_box": "0.55 0.38 0.22 1",
    "microwave": "0.75 0.76 0.78 1",
    "oven": "0.25 0.25 0.27 1",
    "cabinet": "0.72 0.55 0.35 1",
    "handle": "0.6 0.6 0.62 1",
    "knob": "0.1 0.1 0.1 1",
}


@dataclass(frozen=True)
class Placement:
    """Where one free object starts: class, bottom-centre x, y, and yaw."""

    cls: str
    x: float
    y: float
    yaw: float = 0.0


@dataclass(frozen=True)
class ApplianceSpec:
    """Where an appliance stands: its front-bottom-middle point and facing yaw."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class SceneSpec:
    """Everything that varies between scenes."""

    seed: int
    base: tuple[float, float, float]
    appliances: dict[str, ApplianceSpec]
    objects: dict[str, Placement]  # body name (apple, cup1, …) → placement
    door_angles: dict[str, float] = field(default_factory=dict)  # appliance → initial door angle
    light: tuple[float, float, float] = (0.0, 0.0, 3.0)
    brightness: float = 1.0  # scales the lights (dataset variation)
    clutter: tuple[Clutter, ...] = ()  # static distractor shapes on the table (dataset variation)


@dataclass(frozen=True)
class Clutter:
    """A static distractor shape on the table: none of the detector's classes."""

    shape: str  # box | sphere | ellipsoid
    x: float
    y: float
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    yaw: float = 0.0


def object_footprint(cls: str) -> float:
    """Half-width along the table (y) an object needs, including hand clearance."""
    if cls in GRASPABLES:
        return GRASPABLES[cls].radius
    c = CONTAINERS[cls]
    return c.radius_y


def generate(
    seed: int,
    *,
    required: tuple[str, ...] = (),
    distractor_p: float = 0.5,
    door_angles: dict[str, float] | None = None,
    exclusive: tuple[str, ...] = (),
) -> SceneSpec:
    """Draw a scene from ``seed``.

    Args:
        seed: the random seed; the same seed gives the same scene.
        required: object classes that must be present, with repetition
            (``("cup", "bottle", "bottle")``); the rest of the paper's objects
            appear as distractors with probability ``distractor_p``.
        door_angles: initial door angles (radians) by appliance.
        exclusive: classes that appear exactly as often as ``required`` says.
    """
    rng = np.random.default_rng(seed)
    appliances_left = bool(rng.integers(2))  # appliance zone on the robot's left (+y) or right
    sign = 1.0 if appliances_left else -1.0

    # appliances: the cabinet always stands beside the microwave; the oven at either end
    group = ["microwave", "cabinet"] if rng.integers(2) else ["cabinet", "microwave"]
    order = [*group, "oven"] if rng.integers(2) else ["oven", *group]
    widths = [APPLIANCES[a].width for a in order]
    zone = (0.08, TABLE_HALF_LENGTH - 0.08)
    slack = zone[1] - zone[0] - sum(widths)
    gaps = rng.dirichlet(np.ones(len(order) + 1)) * slack
    appliances: dict[str, ApplianceSpec] = {}
    cursor = zone[0]
    for a, w, g in zip(order, widths, gaps):
        cursor += g
        y = sign * (cursor + w / 2.0)
        appliances[a] = ApplianceSpec(
            x=TABLE_FRONT_X + 0.09 + float(rng.uniform(0.0, 0.04)),
            y=float(y),
            yaw=float(rng.uniform(-0.06, 0.06)),
        )
        cursor += w

    # free objects: required ones, then distractors while they fit
    wanted = list(required)
    pool = list(ALL_OBJECT_CLASSES)
    for c in required:
        if c in pool:
            pool.remove(c)
    for c in pool:
        if rng.random() < distractor_p and c not in exclusive:
            wanted.append(c)
    gap = 0.075  # free table between neighbours, for the hand
    length = TABLE_HALF_LENGTH - 0.10 - 0.05
    while wanted and sum(2 * object_footprint(c) for c in wanted) + gap * (len(wanted) + 1) > length:
        extras = [i for i in range(len(required), len(wanted))]
        if not extras:
            raise ValueError(f"required objects {required} do not fit on the table")
        wanted.pop(extras[-1])
    rng.shuffle(wanted)
    slack = length - sum(2 * object_footprint(c) for c in wanted) - gap * (len(wanted) + 1)
    extra_gaps = rng.dirichlet(np.ones(len(wanted) + 1)) * slack
    placed: list[Placement] = []
    cursor = 0.10
    for c, g in zip(wanted, extra_gaps):
        cursor += gap + g
        half = object_footprint(c)
        y = -sign * (cursor + half)
        cursor += 2 * half
        depth = CONTAINERS[c].radius_x if c in CONTAINERS else GRASPABLES[c].radius
        x = TABLE_FRONT_X + 0.08 + depth + float(rng.uniform(0.0, 0.12))
        yaw = float(rng.uniform(-0.3, 0.3)) if c == "storage_box" else float(rng.uniform(-np.pi, np.pi))
        placed.append(Placement(c, x, float(y), yaw))

    base = (
        float(rng.uniform(0.12, 0.22)),
        float(rng.uniform(-0.25, 0.25)),
        float(rng.uniform(-0.1, 0.1)),
    )
    # named as Algorithm 1 labels them from the start pose (cup1 the leftmost cup; a single
    # apple plain apple), so that a command's cup1 is the same cup in the simulator, in
    # perception and in every tool; in the order they stand along the table (the model's)
    label = {id(p): name for name, p in label_left_to_right(placed, lambda p: p.cls, lambda p: (p.x, p.y), base)}
    renamed = {label[id(p)]: p for p in placed}
    light = (float(rng.uniform(-0.5, 1.5)), float(rng.uniform(-1.5, 1.5)), float(rng.uniform(2.2, 3.2)))
    return SceneSpec(seed, base, appliances, renamed, dict(door_angles or {}), light)


# ---------------------------------------------------------------------------- MJCF


def _box(size: tuple[float, float, float], pos: tuple[float, float, float], cls: str, rgba: str, name: str = "") -> str:
    n = f' name="{name}"' if name else ""
    return (
        f'<geom{n} class="{cls}" type="box" size="{size[0]:.4f} {size[1]:.4f} {size[2]:.4f}" '
        f'pos="{pos[0]:.4f} {pos[1]:.4f} {pos[2]:.4f}" rgba="{rgba}"/>'
    )


def _object_xml(name: str, p: Placement) -> str:
    z0 = TABLE_HEIGHT + 0.002
    rgba = COLORS[p.cls]
    head = (
        f'<body name="{name}" pos="{p.x:.4f} {p.y:.4f} {z0:.4f}" euler="0 0 {p.yaw:.4f}">\n<freejoint name="{name}"/>'
    )
    if p.cls in GRASPABLES:
        g = GRASPABLES[p.cls]
        if p.cls == "apple":
            # slightly flattened and with rolling friction, so it rests like an apple, not a ball
            geoms = (
                f'<geom class="object" type="ellipsoid" size="{g.radius} {g.radius} {g.height / 2}" '
                f'pos="0 0 {g.height / 2}" mass="{g.mass}" rgba="{rgba}" condim="6" '
                f'friction="1.2 0.02 0.02"/>'
                f'<geom class="object_visual" type="capsule" size="0.003 0.008" pos="0 0 {g.height}" rgba="0.3 0.2 0.1 1"/>'
            )
        elif p.cls == "bottle":
            geoms = (
                f'<geom class="object" type="cylinder" size="{g.radius} {0.35 * g.height}" '
                f'pos="0 0 {0.35 * g.height}" mass="{0.8 * g.mass}" rgba="{rgba}"/>'
                f'<geom class="object" type="cylinder" size="{0.45 * g.radius} {0.15 * g.height}" '
                f'pos="0 0 {0.85 * g.height}" mass="{0.2 * g.mass}" rgba="{rgba}"/>'
            )
        else:
            geoms = (
                f'<geom class="object" type="cylinder" size="{g.radius} {g.height / 2}" '
                f'pos="0 0 {g.height / 2}" mass="{g.mass}" rgba="{rgba}"/>'
                f'<geom class="object_visual" type="cylinder" size="{g.radius * 0.85} 0.001" '
                f'pos="0 0 {g.height + 0.0005}" rgba="0.1 0.15 0.3 1"/>'
            )
        return head + geoms + "</body>"
    c = CONTAINERS[p.cls]
    parts: list[str] = []
    if p.cls == "plate":
        parts.append(
            f'<geom class="object" type="cylinder" size="{c.radius_x} {c.height / 2}" '
            f'pos="0 0 {c.height / 2}" mass="{c.mass}" rgba="{rgba}"/>'
        )
    elif p.cls == "bowl":
        parts.append(
            f'<geom class="object" type="cylinder" size="{c.radius_x * 0.7} {c.floor / 2}" '
            f'pos="0 0 {c.floor / 2}" mass="{c.mass * 0.4}" rgba="{rgba}"/>'
        )
        n = 14
        for i in range(n):
            a = 2 * np.pi * i / n
            r = c.radius_x - 0.005
            parts.append(
                f'<geom class="object" type="box" size="0.004 {np.pi * r / n + 0.002:.4f} {c.height / 2:.4f}" '
                f'pos="{r * np.cos(a):.4f} {r * np.sin(a):.4f} {c.height / 2:.4f}" euler="0 0 {a:.4f}" '
                f'mass="{c.mass * 0.6 / n:.4f}" rgba="{rgba}"/>'
            )
    else:  # storage box
        rx, ry, h, t = c.radius_x, c.radius_y, c.height, 0.005
        m = c.mass / 5
        parts.append(_box((rx, ry, t), (0, 0, t), "object", rgba).replace("/>", f' mass="{m}"/>'))
        for sx in (-1, 1):
            parts.append(
                _box((t, ry, h / 2), (sx * (rx - t), 0, h / 2), "object", rgba).replace("/>", f' mass="{m}"/>')
            )
        for sy in (-1, 1):
            parts.append(
                _box((rx, t, h / 2), (0, sy * (ry - t), h / 2), "object", rgba).replace("/>", f' mass="{m}"/>')
            )
    return head + "".join(parts) + "</body>"


def _appliance_xml(name: str, spec: ApplianceSpec, door_angle: float) -> str:
    g = APPLIANCES[name]
    W, D, H, t = g.width, g.depth, g.height, g.wall
    rgba = COLORS[name]
    f = "furniture"
    walls = [
        _box((D / 2, W / 2, t / 2), (D / 2, 0, t / 2), f, rgba),  # bottom
        _box((D / 2, W / 2, t / 2), (D / 2, 0, H - t / 2), f, rgba),  # top
        _box((t / 2, W / 2, H / 2), (D - t / 2, 0, H / 2), f, rgba),  # back
        _box((D / 2, t / 2, H / 2), (D / 2, W / 2 - t / 2, H / 2), f, rgba),  # left side
        _box((D / 2, t / 2, H / 2), (D / 2, -W / 2 + t / 2, H / 2), f, rgba),  # right side
    ]
    panel_w = W - g.door_width
    if panel_w > 0.01:
        pc = -W / 2 + panel_w / 2
        walls.append(_box((D / 2, t / 2, H / 2), (D / 2, W / 2 - g.door_width - t / 2, H / 2), f, rgba))
        # the control panel stands 2 mm proud of the body so their faces do not z-fight
        walls.append(_box((t / 2, panel_w / 2 - 0.002, H / 2 - 0.002), (t / 2 - 0.002, pc, H / 2), f, "0.2 0.2 0.22 1"))
    if g.hinge == "bottom" and g.door_height < H - 2 * t:
        top_h = H - g.door_height - t
        walls.append(
            _box((t / 2, g.door_width / 2, top_h / 2), (t / 2, W / 2 - g.door_width / 2, H - top_h / 2), f, rgba)
        )
    if name == "cabinet":
        walls.append(_box((D / 2 - t, W / 2 - t, t / 2), (D / 2, 0, H / 2), f, rgba))  # shelf
    dt, hl, so = g.door_thickness, g.handle_half_length, g.handle_standoff
    hr = catalog.HANDLE_RADIUS
    if g.hinge == "left":
        lo = -0.045 if g.push_latch else 0.0
        hi = 0.005 if g.push_latch else g.open_limit
        stiff = ' stiffness="30" springref="0"' if g.push_latch else ""
        dz0 = (H - g.door_height) / 2
        door = f"""
      <body name="{name}_door" pos="0 {W / 2:.4f} 0">
        <joint name="{name}_door" type="hinge" axis="0 0 -1" range="{lo} {hi}" damping="0.4"
               frictionloss="0.05" armature="0.01"{stiff} ref="0"/>
        <inertial pos="{-dt / 2} {-g.door_width / 2:.4f} {H / 2:.4f}" mass="1.0" diaginertia="0.02 0.01 0.02"/>
        {_box((dt / 2, g.door_width / 2, g.door_height / 2), (-dt / 2, -g.door_width / 2, dz0 + g.door_height / 2), f, "0.12 0.12 0.14 1" if name == "microwave" else rgba)}
        <geom name="{name}_handle_bar" class="furniture" type="capsule" size="{hr}" fromto="{-dt - so:.4f} {-g.handle_offset:.4f} {H / 2 - hl:.4f} {-dt - so:.4f} {-g.handle_offset:.4f} {H / 2 + hl:.4f}" rgba="{COLORS["handle"]}"/>
        {_box((so / 2, 0.008, 0.008), (-dt - so / 2, -g.handle_offset, H / 2 - hl + 0.012), f, COLORS["handle"], name=f"{name}_handle_post1")}
        {_box((so / 2, 0.008, 0.008), (-dt - so / 2, -g.handle_offset, H / 2 + hl - 0.012), f, COLORS["handle"], name=f"{name}_handle_post2")}
        <site name="{name}_handle" pos="{-dt - so:.4f} {-g.handle_offset:.4f} {H / 2:.4f}" size="0.005"/>
      </body>"""
    else:
        yc = W / 2 - g.door_width / 2
        door = f"""
      <body name="{name}_door" pos="0 {yc:.4f} {t:.4f}">
        <joint name="{name}_door" type="hinge" axis="0 -1 0" range="0 {g.open_limit}" damping="0.4"
               frictionloss="0.9" armature="0.01" stiffness="0.6" springref="-0.1"
               solimpfriction="0.99 0.999 0.001"/>
        <inertial pos="{-dt / 2} 0 {g.door_height / 2:.4f}" mass="0.7" diaginertia="0.01 0.01 0.01"/>
        {_box((dt / 2, g.door_width / 2, g.door_height / 2), (-dt / 2, 0, g.door_height / 2), f, "0.1 0.1 0.1 1")}
        <geom name="{name}_handle_bar" class="furniture" type="capsule" size="{hr}" fromto="{-dt - so:.4f} {-hl:.4f} {g.handle_offset:.4f} {-dt - so:.4f} {hl:.4f} {g.handle_offset:.4f}" rgba="{COLORS["handle"]}"/>
        {_box((so / 2, 0.008, 0.008), (-dt - so / 2, -hl + 0.012, g.handle_offset), f, COLORS["handle"], name=f"{name}_handle_post1")}
        {_box((so / 2, 0.008, 0.008), (-dt - so / 2, hl - 0.012, g.handle_offset), f, COLORS["handle"], name=f"{name}_handle_post2")}
        <site name="{name}_handle" pos="{-dt - so:.4f} 0 {g.handle_offset:.4f}" size="0.005"/>
      </body>"""
    knob = ""
    if g.has_knob:
        bx, by, bz = catalog.KNOB_BAR
        kd = catalog.KNOB_DISC_DEPTH
        knob = f"""
      <body name="{name}_knob" pos="0 {g.panel_center_y:.4f} {g.knob_height * H:.4f}">
        <joint name="{name}_knob" type="hinge" axis="1 0 0" range="0 {catalog.KNOB_LIMIT}" damping="0.02"
               frictionloss="0.02" armature="0.001"/>
        <inertial pos="-0.02 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <geom class="furniture" type="cylinder" size="{catalog.KNOB_DISC_RADIUS} {kd / 2}" pos="{-kd / 2} 0 0"
              euler="0 1.5708 0" rgba="0.5 0.5 0.52 1"/>
        <geom class="furniture" type="box" size="{bx} {by} {bz}" pos="{-kd - bx:.4f} 0 0" rgba="{COLORS["knob"]}"/>
        <geom class="visual" type="box" size="0.002 0.003 0.01" pos="{-kd - 2 * bx - 0.001:.4f} 0 {bz - 0.012:.4f}" rgba="1 1 1 1"/>
        <site name="{name}_knob" pos="{-kd - bx:.4f} 0 0" size="0.005"/>
      </body>"""
    return f"""
    <body name="{name}" pos="{spec.x:.4f} {spec.y:.4f} {TABLE_HEIGHT:.4f}" euler="0 0 {spec.yaw:.4f}">
      {"".join(walls)}
      {door}
      {knob}
    </body>"""


def build_mjcf(spec: SceneSpec) -> str:
    """The full kitchen and robot as an MJCF string."""
    tx = TABLE_FRONT_X + TABLE_DEPTH / 2
    th = TABLE_HEIGHT
    legs = "".join(
        _box(
            (0.025, 0.025, (th - 0.04) / 2),
            (tx + sx * (TABLE_DEPTH / 2 - 0.04), sy * (TABLE_HALF_LENGTH - 0.04), (th - 0.04) / 2),
            "furniture",
            "0.45 0.32 0.2 1",
        )
        for sx in (-1, 1)
        for sy in (-1, 1)
    )
    body = "".join(_appliance_xml(a, s, spec.door_angles.get(a, 0.0)) for a, s in spec.appliances.items())
    objs = "".join(_object_xml(n, p) for n, p in spec.objects.items())
    # inactive hand welds, switched on only by the documented weld fallback
    welds = "".join(
        f'<weld name="grip_{b}" body1="hand_palm_link" body2="{b}" active="false" solref="0.01 1"/>'
        for b in [*spec.objects, *(f"{a}_door" for a in spec.appliances)]
    )
    lx, ly, lz = spec.light
    b = spec.brightness
    clutter = "".join(
        f'<geom class="furniture" type="{c.shape}" size="{c.size[0]:.3f} {c.size[1]:.3f} {c.size[2]:.3f}" '
        f'pos="{c.x:.3f} {c.y:.3f} {TABLE_HEIGHT + c.size[2]:.3f}" euler="0 0 {c.yaw:.3f}" '
        f'rgba="{" ".join(f"{v:.2f}" for v in c.rgba)}"/>'
        for c in spec.clutter
    )
    return f"""
<mujoco model="llmhrc_kitchen">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="{hsr_model.CAMERA_WIDTH}" offheight="{hsr_model.CAMERA_HEIGHT}"/>
    <headlight ambient="{0.35 * b:.3f} {0.35 * b:.3f} {0.35 * b:.3f}" diffuse="{0.4 * b:.3f} {0.4 * b:.3f} {0.4 * b:.3f}"/>
  </visual>
  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.62 0.6 0.56" rgb2="0.52 0.5 0.47" width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="8 8"/>
    <texture name="wood" type="2d" builtin="flat" rgb1="0.6 0.45 0.3" width="32" height="32"/>
  </asset>
  <default>
    {hsr_model.ROBOT_CLASS_DEFAULTS}
    <default class="furniture"><geom contype="1" conaffinity="6" friction="1 0.01 0.001"/></default>
    <default class="object"><geom contype="4" conaffinity="15" friction="1.2 0.01 0.001" condim="4"
      solref="0.004 1"/></default>
    <default class="object_visual"><geom contype="0" conaffinity="0" mass="0"/></default>
    <default class="visual"><geom contype="0" conaffinity="0" mass="0"/></default>
  </default>
  <worldbody>
    <light pos="{lx:.3f} {ly:.3f} {lz:.3f}" dir="0.3 0 -1" diffuse="{0.6 * b:.3f} {0.6 * b:.3f} {0.6 * b:.3f}" castshadow="false"/>
    <geom name="floor" type="plane" size="5 5 0.1" material="floor" contype="8" conaffinity="0"/>
    <geom name="wall" type="box" size="0.02 3 1.2" pos="{TABLE_FRONT_X + TABLE_DEPTH + 0.3} 0 1.2" rgba="0.85 0.84 0.8 1" contype="0" conaffinity="0"/>
    <body name="table" pos="0 0 0">
      {_box((TABLE_DEPTH / 2, TABLE_HALF_LENGTH, 0.02), (tx, 0, th - 0.02), "furniture", "0.6 0.45 0.3 1", name="table_top")}
      {legs}
      {clutter}
    </body>
    {body}
    {objs}
    {hsr_model.robot_body_xml(base_x_max=BASE_X_MAX)}
  </worldbody>
  <equality>
    {hsr_model.robot_equality_xml()}
    {welds}
  </equality>
  <actuator>
    {hsr_model.robot_actuators_xml()}
  </actuator>
</mujoco>"""
