"""The detector's dataset staged as the runtime meets the kitchen: things inside containers and
appliances, things behind others (MuJoCo physics settles them; labels come from segmentation)."""

import numpy as np

from llmhrc.core.catalog import APPLIANCES, CONTAINERS
from llmhrc.robot.sim import dataset, kitchen, staging
from llmhrc.robot.sim.world import World


def _local(world: World, body: str, p: np.ndarray) -> np.ndarray:
    return world.body_mat(body).T @ (p - world.body_pos(body))


def test_a_bottle_put_in_the_storage_box_rests_on_its_floor_inside_its_walls():
    world = World(kitchen.generate(3, required=("bottle", "storage_box"), distractor_p=0.0))
    world.step(150)
    staging.place_inside(world, "bottle", "storage_box", np.random.default_rng(0))
    world.step(staging.SETTLE_STEPS)
    local = _local(world, "storage_box", world.body_pos("bottle"))
    c = CONTAINERS["storage_box"]
    assert abs(local[0]) < c.radius_x and abs(local[1]) < c.radius_y
    assert 0.0 < local[2] < 0.03  # on the floor, not on the rim or the table
    assert world.body_mat("bottle")[2, 2] > 0.95  # standing up


def test_an_apple_put_in_an_open_microwave_rests_inside_its_cavity():
    spec = kitchen.generate(5, required=("apple",), distractor_p=0.0, door_angles={"microwave": 1.5})
    world = World(spec)
    world.step(150)
    staging.place_inside(world, "apple", "microwave", np.random.default_rng(1))
    world.step(staging.SETTLE_STEPS)
    local = _local(world, "microwave", world.body_pos("apple"))
    (x0, x1), (y0, y1), (z0, _z1) = APPLIANCES["microwave"].cavity
    assert x0 < local[0] < x1 and y0 < local[1] < y1 and abs(local[2] - z0) < 0.01


def test_a_staged_scene_stands_one_object_behind_another_as_seen_from_the_start():
    found = 0
    for seed in range(6):
        world = World(kitchen.generate(seed))
        world.step(150)
        staged = staging.stage(world, np.random.default_rng(seed))
        assert all(world.body_pos(n)[2] > kitchen.TABLE_HEIGHT - 0.01 for n in world.spec.objects)  # none fell
        eye = np.array(world.spec.base[:2])
        for thing, where in staged.items():
            if not where.startswith("behind "):
                continue
            front = where.removeprefix("behind ")
            f, t = world.body_pos(front)[:2], world.body_pos(thing)[:2]
            ray = (f - eye) / np.linalg.norm(f - eye)
            d = t - f
            along, across = float(ray @ d), abs(float(ray[0] * d[1] - ray[1] * d[0]))
            assert 0.05 < along < 0.5 and across < 0.06, (seed, thing, along, across)
            assert abs(world.body_pos(thing)[2] - kitchen.TABLE_HEIGHT) < 0.01  # on the table
            found += 1
    assert found >= 4


def test_the_staged_held_out_split_shows_contents_from_scenes_training_never_sees():
    names = {s: {r[0] for r in dataset.samples(s, 8)} for s in ("train", "test_staged")}
    seeds = {s: {n.split("_")[-2] for n in v} for s, v in names.items()}
    assert not seeds["train"] & seeds["test_staged"]
    staged = [meta["staged"] for _n, _rgb, _boxes, meta in dataset.samples("test_staged", 8)]
    assert all(staged) and any(w.startswith("inside ") for s in staged for w in s.values())
    plain = [meta["staged"] for _n, _rgb, _boxes, meta in dataset.samples("test", 4)]
    assert not any(plain)  # the plain held-out split stays as the shipped model was measured on


def test_a_visible_object_inside_a_container_is_labelled_from_its_pixels():
    """A staged view from where the robot starts labels the bottle in the box with a box of its own."""
    world = World(kitchen.generate(3, required=("bottle", "storage_box"), distractor_p=0.0))
    world.step(150)
    staging.place_inside(world, "bottle", "storage_box", np.random.default_rng(0))
    world.step(staging.SETTLE_STEPS)
    from llmhrc.robot.sim.camera import HeadCamera

    camera = HeadCamera(world.model)
    try:
        dataset.place_camera(world, np.random.default_rng(2), near_start=True)
        boxes = {b.instance: b for b in dataset.boxes_from_segmentation(world, camera.geom_segmentation(world.data))}
    finally:
        camera.close()
    assert {"bottle", "storage_box"} <= set(boxes)
    b, s = boxes["bottle"], boxes["storage_box"]
    assert s.x1 <= b.x1 and b.x2 <= s.x2  # the bottle stands within the box's width in the image
