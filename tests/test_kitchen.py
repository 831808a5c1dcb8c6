import itertools

import numpy as np

from llmhrc.core.catalog import APPLIANCES, TABLE_HEIGHT
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.truth import true_scene
from llmhrc.robot.sim.world import World


def test_the_same_seed_gives_the_same_scene():
    assert kitchen.build_mjcf(kitchen.generate(7)) == kitchen.build_mjcf(kitchen.generate(7))


def test_different_seeds_give_different_scenes():
    a, b = kitchen.generate(1), kitchen.generate(2)
    assert a.objects != b.objects and a.appliances != b.appliances


def test_required_objects_are_always_present():
    for seed in range(10):
        spec = kitchen.generate(seed, required=("cup", "cup", "cup", "bottle", "bottle", "apple"))
        classes = [p.cls for p in spec.objects.values()]
        assert classes.count("cup") == 3 and classes.count("bottle") == 2 and "apple" in classes


def test_exclusive_classes_appear_exactly_as_required():
    for seed in range(10):
        spec = kitchen.generate(seed, required=("cup", "bottle", "bottle"), exclusive=("cup", "bottle"))
        classes = [p.cls for p in spec.objects.values()]
        assert classes.count("cup") == 1 and classes.count("bottle") == 2


def test_repeated_classes_are_numbered_and_single_ones_are_not():
    spec = kitchen.generate(0, required=("cup", "cup", "apple"))
    names = set(spec.objects)
    assert {"cup1", "cup2", "apple"} <= names


def test_numbered_objects_are_named_left_to_right_as_the_robot_sees_them_at_the_start():
    from llmhrc.core.labelling import lateral

    sides = set()
    for seed in range(12):
        spec = kitchen.generate(seed, required=("cup", "cup", "cup", "bottle", "bottle"))
        sides.add(spec.objects["cup1"].y > 0)
        for cls in ("cup", "bottle"):
            group = sorted((n, p) for n, p in spec.objects.items() if p.cls == cls)
            left = [lateral((p.x, p.y), spec.base) for _, p in group]
            assert [n for n, _ in group] == [f"{cls}{k}" for k in range(1, len(group) + 1)]
            assert left == sorted(left, reverse=True), (seed, cls)  # cup1 is the leftmost (Algorithm 1)
    assert sides == {True, False}  # objects stood on either side of the table's middle


def test_every_scene_has_the_papers_appliances_within_reach_of_the_table_front():
    for seed in range(10):
        spec = kitchen.generate(seed)
        assert set(spec.appliances) == set(APPLIANCES)
        for a in spec.appliances.values():
            assert kitchen.TABLE_FRONT_X < a.x < kitchen.TABLE_FRONT_X + 0.2
            assert abs(a.y) < kitchen.TABLE_HALF_LENGTH


def test_objects_rest_on_the_table_without_overlapping():
    for seed in range(5):
        spec = kitchen.generate(seed, required=("apple", "plate", "cup", "cup", "bottle"))
        world = World(spec)
        world.step(500)
        scene = true_scene(world)
        free = [o for o in scene.objects if o.name in spec.objects]
        for o in free:
            assert abs(o.position[2] - o.size[2] / 2 - TABLE_HEIGHT) < 0.01, o.name
        ys = sorted((o.position[1] - o.size[1] / 2, o.position[1] + o.size[1] / 2) for o in free)
        for (_, hi1), (lo2, _) in itertools.pairwise(ys):
            assert lo2 > hi1, "objects overlap along the table"


def test_true_scene_names_parts_the_motion_functions_target():
    scene = true_scene(World(kitchen.generate(0)))
    for name in ("microwave", "microwave_handle", "microwave_knob", "oven_handle", "oven_knob", "cabinet_handle"):
        assert name in scene
    mw = scene.get("microwave")
    assert np.isclose(scene.get("microwave_handle").yaw, mw.yaw)
