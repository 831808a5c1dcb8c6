"""Labelled detection images rendered from randomised kitchens (YOLO format).

Each scene is drawn from a seed with extra visual variation (lights, open doors,
clutter that belongs to no class), and a share of them is staged as the runtime meets
them (``staging``: things inside containers and appliances, things behind others); the
robot's base, lift and head are placed at random poses in front of the table (in staged
scenes, half the views from about where the robot starts) and the head camera renders RGB plus a
per-geom segmentation, from which every visible instance gets a box. Splits are
disjoint seed ranges, so held-out images show scenes training never saw.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from llmhrc.core.catalog import APPLIANCES, all_classes
from llmhrc.robot.sim import hsr_model, kitchen, staging
from llmhrc.robot.sim.camera import HeadCamera
from llmhrc.robot.sim.world import World

CLASSES: tuple[str, ...] = tuple(all_classes())
SPLIT_SEEDS = {"train": 0, "val": 500_000, "test": 900_000, "test_staged": 950_000}
# the share of a split's scenes staged with things inside containers and behind others (staging.py);
# "test" stays as the shipped model was measured on, "test_staged" is all staged
STAGED_FRACTION = {"train": 0.5, "val": 0.5, "test": 0.0, "test_staged": 1.0}
NEAR_START_VIEWS = 0.5  # the share of a staged scene's views taken from about where the robot starts
MIN_BOX_PIXELS = 30  # visible pixels an instance needs to be labelled
MIN_BOX_SIDE = 4


@dataclass(frozen=True)
class Box:
    cls: str
    instance: str
    x1: float
    y1: float
    x2: float
    y2: float
    pixels: int

    def yolo_line(self, width: int, height: int) -> str:
        cx, cy = (self.x1 + self.x2) / 2 / width, (self.y1 + self.y2) / 2 / height
        w, h = (self.x2 - self.x1) / width, (self.y2 - self.y1) / height
        return f"{CLASSES.index(self.cls)} {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}"


def varied_spec(seed: int) -> kitchen.SceneSpec:
    """A scene for the dataset: the normal layout plus lights, door angles and clutter."""
    rng = np.random.default_rng(10_000_019 + seed)
    spec = kitchen.generate(seed, distractor_p=float(rng.uniform(0.3, 0.9)))
    doors = {a: float(rng.uniform(0.0, 1.4)) if rng.random() < 0.3 else 0.0 for a in spec.appliances}
    doors = {a: min(v, APPLIANCES[a].open_limit) for a, v in doors.items() if not APPLIANCES[a].push_latch}
    clutter = []
    for _ in range(int(rng.integers(0, 5))):
        shape = str(rng.choice(["box", "sphere", "ellipsoid"]))
        s = rng.uniform(0.015, 0.05, size=3)
        if shape == "sphere":
            s[:] = s[0]
        clutter.append(
            kitchen.Clutter(
                shape,
                float(rng.uniform(kitchen.TABLE_FRONT_X + 0.35, kitchen.TABLE_FRONT_X + kitchen.TABLE_DEPTH - 0.05)),
                float(rng.uniform(-kitchen.TABLE_HALF_LENGTH + 0.1, kitchen.TABLE_HALF_LENGTH - 0.1)),
                (float(s[0]), float(s[1]), float(s[2])),
                (*(float(v) for v in rng.uniform(0.1, 0.9, size=3)), 1.0),
                float(rng.uniform(-np.pi, np.pi)),
            )
        )
    return replace(spec, door_angles=doors, brightness=float(rng.uniform(0.6, 1.4)), clutter=tuple(clutter))


def place_camera(world: World, rng: np.random.Generator, *, near_start: bool = False) -> None:
    """Teleport base, lift and head to a random viewpoint looking at the table (dataset only);
    ``near_start``: within 10 cm of the scene's start pose, where the runtime's first scan stands."""
    d, m = world.data, world.model
    if near_start:
        x = float(world.spec.base[0] + rng.uniform(-0.1, 0.1))
        y = float(world.spec.base[1] + rng.uniform(-0.1, 0.1))
    else:
        x = float(rng.uniform(-0.1, 0.55))
        y = float(rng.uniform(-1.3, 1.3))
    look = np.array([rng.uniform(1.0, 1.35), y + rng.uniform(-0.6, 0.6), kitchen.TABLE_HEIGHT + rng.uniform(0.0, 0.2)])
    yaw = float(np.arctan2(look[1] - y, look[0] - x) + rng.uniform(-0.3, 0.3))
    lift = float(rng.uniform(0.0, 0.25))
    for n, v in (("base_x", x), ("base_y", y), ("base_yaw", yaw), ("arm_lift", lift), ("torso_lift", lift / 2)):
        d.qpos[world.qadr[n]] = v
    mujoco.mj_forward(m, d)
    pan, tilt = hsr_model.head_pan_tilt(d.cam_xpos[m.camera("head_rgbd").id], yaw, look)
    d.qpos[world.qadr["head_pan"]] = np.clip(pan, -1.5, 1.5)
    d.qpos[world.qadr["head_tilt"]] = np.clip(tilt, -1.2, 0.3)
    mujoco.mj_forward(m, d)


def boxes_from_segmentation(world: World, geom_ids: np.ndarray) -> list[Box]:
    """One box per visible instance, from a (H, W) map of geom ids (-1 = none)."""
    inst = world.instance_of_geom
    out: list[Box] = []
    labels: dict[str, tuple[str, np.ndarray]] = {}
    valid = geom_ids >= 0
    for g in np.unique(geom_ids[valid]):
        if int(g) not in inst:
            continue
        name, cls = inst[int(g)]
        mask = geom_ids == g
        if name in labels:
            labels[name] = (cls, labels[name][1] | mask)
        else:
            labels[name] = (cls, mask)
    for name, (cls, mask) in sorted(labels.items()):
        n = int(mask.sum())
        if n < MIN_BOX_PIXELS:
            continue
        ys, xs = np.nonzero(mask)
        x1, x2, y1, y2 = float(xs.min()), float(xs.max() + 1), float(ys.min()), float(ys.max() + 1)
        if min(x2 - x1, y2 - y1) < MIN_BOX_SIDE:
            continue
        out.append(Box(cls, name, x1, y1, x2, y2, n))
    return out


def samples(split: str, n_images: int, views_per_scene: int = 4) -> Iterator[tuple[str, np.ndarray, list[Box], dict]]:
    """Yield (image name, RGB, boxes, metadata) for a split."""
    base = SPLIT_SEEDS[split]
    made = 0
    scene = 0
    while made < n_images:
        seed = base + scene
        stage_rng = np.random.default_rng(20_000_003 + seed)
        staged = bool(stage_rng.random() < STAGED_FRACTION[split])
        spec = varied_spec(seed)
        if staged:
            spec = staging.open_one_door(spec, stage_rng)
        world = World(spec)
        world.step(150)  # let objects settle
        what = staging.stage(world, stage_rng) if staged else {}
        camera = HeadCamera(world.model)
        rng = np.random.default_rng(seed)
        try:
            for v in range(views_per_scene):
                if made >= n_images:
                    break
                place_camera(world, rng, near_start=staged and rng.random() < NEAR_START_VIEWS)
                frame = camera.frame(world.data, depth=False)
                boxes = boxes_from_segmentation(world, camera.geom_segmentation(world.data))
                meta = {"seed": seed, "view": v, "K": frame.K.tolist(), "T_cw": frame.T_cw.tolist(), "staged": what}
                yield f"{split}_{seed:07d}_{v}", frame.rgb, boxes, meta
                made += 1
        finally:
            camera.close()
        scene += 1


def write_yolo_dataset(root: Path, counts: dict[str, int], *, progress=None) -> Path:
    """Write images/ and labels/ per split and a data.yaml; returns the yaml's path."""
    from PIL import Image

    root.mkdir(parents=True, exist_ok=True)
    for split, n in counts.items():
        (root / "images" / split).mkdir(parents=True, exist_ok=True)
        (root / "labels" / split).mkdir(parents=True, exist_ok=True)
        index = []
        for name, rgb, boxes, meta in samples(split, n):
            Image.fromarray(rgb).save(root / "images" / split / f"{name}.jpg", quality=92)
            h, w = rgb.shape[:2]
            (root / "labels" / split / f"{name}.txt").write_text("".join(b.yolo_line(w, h) + "\n" for b in boxes))
            index.append({"image": name, **meta, "instances": [b.instance for b in boxes]})
            if progress is not None:
                progress(split)
        (root / f"{split}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in index))
    yaml = root / "data.yaml"
    names = "".join(f"  {i}: {c}\n" for i, c in enumerate(CLASSES))
    splits = "".join(f"{s}: images/{s}\n" for s in counts)
    yaml.write_text(f"path: {root.resolve()}\n{splits}names:\n{names}")
    return yaml
