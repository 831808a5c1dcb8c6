"""Perception on real rendered frames: Eq. 1–2, Algorithms 1 and 2, tracking, bad input."""

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from llmhrc.core import Scene, SceneObject
from llmhrc.core.labelling import lateral
from llmhrc.evaluation.perception import marker_points
from llmhrc.perception import WeightsError, obstacles_between, robust_depth
from llmhrc.perception.detection import Detection
from llmhrc.perception.detectors import make_detector
from llmhrc.perception.detectors.segmentation import SegmentationDetector
from llmhrc.perception.metrics import MAP50, mean_ap
from llmhrc.perception.pipeline import Percept, one_per_place, perceive_frame, place
from llmhrc.perception.tracking import LabelTracker
from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.truth import true_scene
from llmhrc.runtime.perceive import scan_scene


def _three_cups_spec(seed: int = 4) -> kitchen.SceneSpec:
    return kitchen.generate(seed, required=("cup", "cup", "cup", "apple"), distractor_p=0.0)


def test_deprojected_surface_points_land_on_the_objects_facing_surface():
    with SimHSR(_three_cups_spec()) as robot:
        cup = robot.world.body_pos("cup2")
        robot.look_at(cup)
        frame = robot.camera_frame(segmentation=True)
        truth = marker_points(robot.world, frame.T_cw[:3, 3])
        errors = []
        for det in SegmentationDetector().detect(frame):
            name = next(n for i, (n, c) in frame.instances.items() if np.array_equal(frame.segmentation == i, det.mask))
            if name in truth:
                errors.append(np.linalg.norm(place(det, frame).surface - truth[name][1]))
        assert len(errors) >= 3
        assert np.median(errors) < 0.006  # millimetres, where the paper saw ~10 mm with YOLOv5


@pytest.mark.parametrize("base_y", [-0.4, 0.0, 0.4])
def test_algorithm_1_labels_three_cups_left_to_right_from_each_viewpoint(base_y):
    spec = _three_cups_spec()
    spec = replace(spec, base=(0.05, base_y, 0.0))
    with SimHSR(spec) as robot:
        scene = scan_scene(robot, SegmentationDetector()).scene
        truth = true_scene(robot.world)
        base = robot.base_pose()
    cups = sorted(scene.of_class("cup"), key=lambda o: o.name)
    assert [c.name for c in cups] == ["cup1", "cup2", "cup3"]
    # cup1 is the leftmost as the robot sees it, and each label sits on a real cup
    lat = [lateral(c.position, base) for c in cups]
    assert lat[0] > lat[1] > lat[2]
    for c in cups:
        assert min(np.linalg.norm(c.p[:2] - t.p[:2]) for t in truth.of_class("cup")) < 0.02


def test_labels_stay_with_their_cups_while_the_robot_moves():
    with SimHSR(_three_cups_spec()) as robot:
        tracker = LabelTracker()
        first = scan_scene(robot, SegmentationDetector(), tracker).scene
        q = robot.q()
        q[1] += 0.35  # drive sideways
        robot._track([q])
        second = scan_scene(robot, SegmentationDetector(), tracker).scene
    for name in ("cup1", "cup2", "cup3"):
        assert np.linalg.norm(first.get(name).p - second.get(name).p) < 0.03


def _apple_with_bottle(in_the_way: bool) -> kitchen.SceneSpec:
    spec = kitchen.generate(2, required=("apple", "bottle"), distractor_p=0.0)
    apple = spec.objects["apple"]
    base = (0.1, apple.y, 0.0)
    y = apple.y + (0.0 if in_the_way else 0.8)  # beside the triangle (its half-width at the apple is ~0.55 m)
    bottle = kitchen.Placement("bottle", kitchen.TABLE_FRONT_X + 0.06, y)
    return replace(spec, base=base, objects={**spec.objects, "bottle": bottle})


@pytest.mark.parametrize("in_the_way", [True, False])
def test_algorithm_2_finds_a_bottle_between_robot_and_apple_and_nothing_when_clear(in_the_way):
    with SimHSR(_apple_with_bottle(in_the_way)) as robot:
        scene = scan_scene(robot, SegmentationDetector()).scene
        obstacles = obstacles_between(scene, "apple", robot.base_pose())
    assert [o.cls for o in obstacles] == (["bottle"] if in_the_way else [])


def test_algorithm_2_orders_obstacles_nearest_first_and_skips_fixtures():
    scene = Scene(
        (
            SceneObject("apple", "apple", (1.2, 0.0, 0.75)),
            SceneObject("cup", "cup", (0.9, 0.05, 0.77)),
            SceneObject("bottle", "bottle", (0.6, -0.02, 0.83)),
            SceneObject("microwave", "microwave", (0.9, 0.0, 0.72)),
            SceneObject("bowl", "bowl", (0.9, 0.6, 0.75)),  # outside the triangle
        )
    )
    assert [o.name for o in obstacles_between(scene, "apple", (0.2, 0.0, 0.0))] == ["bottle", "cup"]


def test_a_crowded_table_gives_the_roomiest_spot_left_and_none_when_nothing_fits():
    from llmhrc.perception.obstacles import CLEARANCES, free_place, roomiest_place

    apple = SceneObject("apple", "apple", (1.05, 0.0, 0.76), (0.074, 0.074, 0.066))
    # a strip of table between two cups 0.23 m apart: room for the apple with 3 cm free around
    # it, not with 5 or 9
    cups = (SceneObject("cup1", "cup", (1.05, 0.6, 0.77), (0.068, 0.068, 0.1)),
            SceneObject("cup2", "cup", (1.05, 0.83, 0.77), (0.068, 0.068, 0.1)))  # fmt: skip
    scene = Scene((apple, *cups))
    strip = ((1.0, 1.08), (0.6, 0.83))
    assert free_place(scene, apple, strip, [], clearance=CLEARANCES[0]) is None
    spot = roomiest_place(scene, apple, strip, [])
    assert spot is not None and 0.7 < spot[1] < 0.73
    assert free_place(scene, apple, strip, [], clearance=CLEARANCES[1]) is None  # the roomiest that fits
    assert free_place(scene, apple, strip, [], clearance=CLEARANCES[2]) == spot
    narrow = Scene((apple, *(SceneObject(c.name, c.cls, (1.05, y, 0.77), c.size) for c, y in zip(cups, (0.6, 0.72)))))
    assert roomiest_place(narrow, apple, ((1.0, 1.08), (0.6, 0.72)), []) is None


def test_robust_depth_rejects_the_background_and_reports_empty_depth():
    depth = np.full((100, 100), 2.0, np.float32)
    depth[40:60, 45:55] = 1.0  # a thin object in front of a wall
    assert robust_depth(depth, (40, 30, 60, 70)) == pytest.approx(1.0)
    assert robust_depth(np.zeros((100, 100), np.float32), (40, 30, 60, 70)) is None


def test_a_detection_without_depth_is_dropped_not_a_crash():
    with SimHSR(_three_cups_spec()) as robot:
        frame = robot.camera_frame()
    blank = replace(frame, depth=np.zeros_like(frame.depth))
    assert place(Detection("cup", (300, 200, 340, 260), 0.9), blank) is None


def test_a_missing_weights_file_is_a_clear_error(tmp_path):
    with pytest.raises(WeightsError, match="not found"):
        make_detector("yolo", tmp_path / "nope.onnx")


def test_a_corrupt_weights_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"this is not a model")
    with pytest.raises(WeightsError, match="cannot load"):
        make_detector("yolo", bad)


def test_an_empty_view_gives_an_empty_result():
    with SimHSR(_three_cups_spec()) as robot:
        robot.look_at((robot.base_pose()[0] - 0.2, robot.base_pose()[1] + 2.0, 0.2))  # the floor beside the robot
        frame = robot.camera_frame(segmentation=True)
    empty = replace(frame, segmentation=np.full_like(frame.segmentation, -1))
    assert perceive_frame(SegmentationDetector(), empty) == []


def test_map_is_one_for_perfect_boxes_and_drops_for_misses():
    gts = {"cup": {0: [(0, 0, 10, 10)], 1: [(5, 5, 20, 20)]}}
    perfect = {"cup": [(0, 0.9, (0, 0, 10, 10)), (1, 0.8, (5, 5, 20, 20))]}
    half = {"cup": [(0, 0.9, (0, 0, 10, 10)), (1, 0.8, (50, 50, 60, 60))]}
    assert mean_ap(perfect, gts, MAP50)[0] == pytest.approx(1.0)
    assert mean_ap(half, gts, MAP50)[0] == pytest.approx(0.5, abs=0.02)


def test_perceive_prints_the_scene_as_json_with_algorithm_1_names(tmp_path):
    from llmhrc.cli import app

    res = CliRunner().invoke(
        app, ["perceive", "--seed", "4", "--detector", "segmentation", "--json", "--out", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    objs = json.loads(res.stdout.strip().splitlines()[-1])["objects"]
    assert objs and all(set(o) == {"name", "class", "position", "score"} for o in objs)
    assert len({o["name"] for o in objs}) == len(objs)
    assert any(p.suffix == ".png" for p in tmp_path.iterdir())


def test_a_handle_is_placed_on_its_bar_not_on_the_centre_of_a_box_widened_by_its_posts():
    from llmhrc.perception.geometry import bar_front
    from llmhrc.robot.sim.camera import intrinsics

    depth = np.full((480, 640), 1.0, np.float32)  # the door
    depth[200:300, 300:312] = 0.955  # the bar, 12 px wide
    depth[205:210, 312:330] = 0.97  # a post seen from the side widens the box to the right
    u, v, d = bar_front(depth, (300, 200, 330, 300), intrinsics())
    assert abs(u - 306) <= 1.5 and abs(v - 250) <= 2 and d == pytest.approx(0.955)


# --- appliance poses from a fit of their box model ------------------------------------------


def _pose_errors(scene, truth, names):
    out = {}
    for n in names:
        o, t = scene.get(n), truth.get(n)
        yaw = abs((o.yaw - t.yaw + np.pi) % (2 * np.pi) - np.pi)
        out[n] = (float(np.linalg.norm(o.p - t.p)), float(yaw))
    return out


def test_the_box_model_matches_the_kitchen_an_appliance_is_built_from():
    from llmhrc.core.catalog import APPLIANCES
    from llmhrc.perception.appliance_fit import body_view
    from llmhrc.perception.appliance_model import appliance_model, model_residuals

    # the model mirrors the catalog as kitchen.py builds it: at the true pose and door angle its
    # faces explain the depth points of body and door, and (its cylinders as boxes, the knob's
    # bar left out) nearly all of the handle's and knob's
    spec = replace(kitchen.generate(1), door_angles={"microwave": 0.7, "oven": 0.5})
    with SimHSR(spec) as robot:
        truth = true_scene(robot.world)
        for a in APPLIANCES:
            robot.look_at(truth.get(a).p + np.array([0.0, 0.0, 0.15]))
            frame = robot.camera_frame(segmentation=True)
            dets = {d.cls: d for d in SegmentationDetector().detect(frame)}
            o = truth.get(a)
            pose, door = np.array([*o.p, o.yaw]), np.array([robot.world.joint(f"{a}_door")])
            with_parts = dets[a].mask.copy()
            for part in (f"{a}_handle", f"{a}_knob"):
                if part in dets:
                    with_parts |= dets[part].mask
            for mask, tol, share in ((dets[a].mask, 0.002, 0.999), (with_parts, 0.006, 0.97)):
                view, _, _ = body_view(a, frame.depth, frame.K, frame.T_cw, dets[a].box, mask, sample=3000)
                r, _ = model_residuals(appliance_model(a), view.points, view.cam, pose[None], door)
                assert np.mean(np.abs(r) < tol) > share, a


@pytest.mark.parametrize("seed", [0, 3])
def test_appliance_poses_and_parts_are_within_grasping_targets_with_doors_open(seed):
    from llmhrc.robot.sim.tasks import TASKS

    spec = TASKS["warm_up_apple"].scene_spec(seed)
    spec = replace(spec, door_angles={"microwave": 1.2, "oven": 0.8})  # the cabinet's latch holds it shut
    with SimHSR(spec) as robot:
        scene = scan_scene(robot, SegmentationDetector()).scene
        truth = true_scene(robot.world)
    errs = _pose_errors(scene, truth, ["microwave", "oven", "cabinet"])
    for name, (pos, yaw) in errs.items():
        assert pos < 0.015 and yaw < 0.03, (name, pos, yaw)
    for part in ("microwave_handle", "microwave_knob", "oven_handle", "oven_knob", "cabinet_handle"):
        assert np.linalg.norm(scene.get(part).p - truth.get(part).p) < 0.015, part
        assert scene.get(part).yaw == pytest.approx(scene.get(part.rsplit("_", 1)[0]).yaw)


def test_a_scan_perceiver_keeps_the_appliance_and_rereads_its_handle_after_the_door_opens():
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.perceive import ScanPerceiver

    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        perceiver = ScanPerceiver(make_detector("yolo"))
        before = perceiver.scene(robot)
        w = robot.world
        q = w.model.jnt_qposadr[w.model.joint("microwave_door").id]
        w.data.qpos[q] = 1.5  # swung open (88°) in front of the camera
        robot.settle(0.2)
        after = perceiver.scene(robot)
        truth = true_scene(w)
    for scene in (before, after):
        (pos, yaw) = _pose_errors(scene, truth, ["microwave"])["microwave"]
        assert pos < 0.015 and yaw < 0.03
    moved = np.linalg.norm(after.get("microwave_handle").p - before.get("microwave_handle").p)
    assert moved > 0.2  # the handle went with its door …
    assert np.linalg.norm(after.get("microwave_handle").p - truth.get("microwave_handle").p) < 0.015


def test_a_false_appliance_detection_on_the_wrong_depth_points_is_dropped():
    # a "microwave" box over three cups: no pose of a microwave explains what it holds
    with SimHSR(_three_cups_spec()) as robot:
        robot.look_at(robot.world.body_pos("cup2"))
        frame = robot.camera_frame(segmentation=True)
    cups = [d.box for d in SegmentationDetector().detect(frame) if d.cls == "cup"]
    box = (min(b[0] for b in cups), min(b[1] for b in cups), max(b[2] for b in cups), max(b[3] for b in cups))
    assert len(cups) == 3
    assert place(Detection("microwave", box, 0.9), frame) is None


def test_the_paper_warm_up_plan_runs_on_the_perceived_scene():
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.executor import Executor
    from llmhrc.runtime.perceive import ScanPerceiver
    from llmhrc.skills.templates import paper_plan

    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        plan = paper_plan("warm_up_apple", true_scene(robot.world), [])
        out = Executor(robot, ScanPerceiver(SegmentationDetector())).run(plan)
        robot.settle(0.5)
        ok, why = TASKS["warm_up_apple"].success(robot.world)
    assert out.status == "done", out.detail
    assert ok, why


@pytest.mark.parametrize("seed", [1, 2])
def test_a_round_objects_centre_lies_a_radius_behind_its_facing_surface_along_the_ray(seed):
    # seen from above, the point at the box centre lies above the apple's centre: the centre is a
    # radius further along the ray, not along its horizontal part (that left it ~1 cm too high)
    with SimHSR(kitchen.generate(seed, required=("apple",))) as robot:
        scene = scan_scene(robot, SegmentationDetector()).scene
        truth = true_scene(robot.world)
    assert np.linalg.norm(scene.get("apple").p - truth.get("apple").p) < 0.007


@pytest.mark.parametrize("seed", [1, 3])
def test_a_storage_box_is_placed_and_turned_by_its_walls_within_a_centimetre(seed):
    from llmhrc.robot.sim.tasks import TASKS

    # the box stands turned by up to 0.3 rad; its detection box's centre alone was up to 11 cm off
    with SimHSR(TASKS["clean_table"].scene_spec(seed)) as robot:
        scene = scan_scene(robot, make_detector("yolo", tiles=True)).scene
        truth = true_scene(robot.world)
    o, t = scene.get("storage_box"), truth.get("storage_box")
    assert np.linalg.norm(o.p - t.p) < 0.01
    assert abs(o.yaw - t.yaw) < 0.03 and abs(t.yaw) > 0.2  # these seeds' boxes stand turned


def test_a_plate_is_placed_by_its_top_not_a_radius_behind_its_front():
    from llmhrc.robot.sim.tasks import TASKS

    with SimHSR(TASKS["put_stack"].scene_spec(2)) as robot:
        scene = scan_scene(robot, make_detector("yolo", tiles=True)).scene
        truth = true_scene(robot.world)
    assert np.linalg.norm(scene.get("plate").p - truth.get("plate").p) < 0.012  # was 5 cm


def test_the_rectangle_fit_finds_a_turned_box_from_its_wall_points_alone():
    from llmhrc.perception.containers import _perimeter_distance, _rectangle

    rng = np.random.default_rng(0)
    rx, ry, yaw, c = 0.13, 0.16, 0.25, np.array([1.2, -0.4])
    # points along three walls (the fourth hidden), a few cm of noise-free clutter inside
    t = rng.uniform(-1, 1, 300)
    local = np.concatenate(
        [
            np.column_stack([-rx + 0 * t[:100], ry * t[:100]]),
            np.column_stack([rx * t[100:200], ry + 0 * t[100:200]]),
            np.column_stack([rx + 0 * t[200:], ry * t[200:]]),
            rng.uniform(-0.03, 0.03, (30, 2)),
        ]
    )
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    pts = local @ rot.T + c
    fit = _rectangle(pts, rx, ry, c + np.array([0.08, -0.05]))
    assert np.hypot(fit.x - c[0], fit.y - c[1]) < 0.003 and abs(fit.yaw - yaw) < 0.01
    assert _perimeter_distance(np.array([[0.0, 0.0], [0.2, 0.0]]), rx, ry) == pytest.approx([0.13, 0.07])


@pytest.mark.parametrize(
    ("task", "seed"),
    [
        ("warm_up_apple", 9),  # the handle is seen twice after the door opens; the door must read open
        ("warm_up_apple", 10),  # an open door seen from its side looks like a second microwave
        ("clean_table", 3),  # with a bottle in it, the box is seen only at a frame's border
    ],
)
def test_the_papers_plan_succeeds_on_scenes_perceived_by_yolo(task, seed):
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.executor import Executor
    from llmhrc.runtime.perceive import ScanPerceiver
    from llmhrc.skills.templates import paper_plan

    with SimHSR(TASKS[task].scene_spec(seed)) as robot:
        plan = paper_plan(task, true_scene(robot.world), [])
        out = Executor(robot, ScanPerceiver(make_detector("yolo", tiles=True))).run(plan)
        robot.settle(0.5)
        ok, why = TASKS[task].success(robot.world)
    assert out.status == "done", out.detail
    assert ok, why


def test_a_small_cabinet_detection_too_sparse_to_fit_does_not_take_the_real_ones_label():
    from llmhrc.robot.sim.tasks import TASKS

    with SimHSR(TASKS["open_cabinet"].scene_spec(14)) as robot:
        scene = scan_scene(robot, make_detector("yolo", tiles=True)).scene
        truth = true_scene(robot.world)
    assert [o.name for o in scene.objects if o.cls == "cabinet"] == ["cabinet"]
    assert np.linalg.norm(scene.get("cabinet").p - truth.get("cabinet").p) < 0.015


def test_a_part_read_twice_or_as_another_part_is_one_part():
    from llmhrc.perception.pipeline import Percept
    from llmhrc.perception.tracking import _Track

    def part(cls: str, score: float, xyz: tuple[float, float, float]) -> Percept:
        p = np.array(xyz)
        return Percept(cls, score, (0.0, 0.0, 10.0, 10.0), p, p, (0.03, 0.03, 0.03))

    tracker = LabelTracker()
    tracker.tracks = [
        _Track("oven_knob1", "oven_knob", part("oven_knob", 0.9, (0.98, 1.05, 0.87)), seen=3),
        _Track("oven_knob2", "oven_knob", part("oven_knob", 0.6, (0.99, 1.03, 0.86)), seen=1),
        _Track("microwave_knob", "microwave_knob", part("microwave_knob", 0.9, (0.99, 0.16, 0.90)), seen=3),
        _Track("oven_knob3", "oven_knob", part("oven_knob", 0.8, (0.99, 0.161, 0.90)), seen=2),  # the same knob
        _Track("cup", "cup", part("cup", 0.9, (1.1, -0.3, 0.77)), seen=3),
    ]
    scene = {n: p.cls for n, p in tracker.relabel((0.15, 0.0, 0.0)).items()}
    assert scene == {"oven_knob": "oven_knob", "microwave_knob": "microwave_knob", "cup": "cup"}
    kept = tracker.relabel((0.15, 0.0, 0.0))["oven_knob"]
    assert np.allclose(kept.position, (0.98, 1.05, 0.87))


def _free(cls: str, xy: tuple[float, float], score: float, box=(0.0, 0.0, 10.0, 10.0)) -> Percept:
    p = np.array([xy[0], xy[1], 0.77])
    return Percept(cls, score, box, p, p, (0.07, 0.07, 0.07))


def test_one_free_object_per_place_in_a_frame():
    # a storage box boxed whole and again without the bottle in it: 1 cm apart, one box, the better
    box, again = _free("storage_box", (1.18, 0.45), 0.78), _free("storage_box", (1.18, 0.44), 0.5)
    bottle = _free("bottle", (1.19, 0.47), 0.9)  # inside the box: no rival to it
    assert one_per_place([box, again, bottle]) == [box, bottle]
    # a cut-off bowl boxed as a storage box too: placed 14 cm apart, but the boxes coincide
    bowl = _free("bowl", (1.08, 0.27), 0.89, (521, 285, 635, 351))
    phantom = _free("storage_box", (1.085, 0.41), 0.46, (522, 284, 639, 353))
    assert one_per_place([phantom, bowl]) == [bowl]
    # two cups side by side, touching: two cups
    cups = [_free("cup", (1.1, 0.0), 0.9), _free("cup", (1.1, 0.069), 0.8)]
    assert one_per_place(cups) == cups


def test_the_door_search_is_answered_again_for_the_same_views_and_pose_and_afresh_for_others():
    from llmhrc.perception import appliance_fit
    from llmhrc.robot.sim.tasks import TASKS
    from llmhrc.runtime.perceive import ScanPerceiver

    with SimHSR(TASKS["warm_up_apple"].scene_spec(0)) as robot:
        perceiver = ScanPerceiver(make_detector("yolo"))
        perceiver.scene(robot)
    mw = perceiver.known["microwave"]
    views, pose = tuple(mw.body.views), mw.body.fits[0].pose
    searched = []
    real = appliance_fit._door_search
    appliance_fit._DOOR_MEMO.clear()
    try:
        appliance_fit._door_search = lambda *a: searched.append(1) or real(*a)
        first = appliance_fit.door_for("microwave", views, pose)
        assert appliance_fit.door_for("microwave", list(views), pose.copy()) == first and len(searched) == 1
        copies = tuple(replace(v) for v in views)  # equal views, other objects: searched again
        assert appliance_fit.door_for("microwave", copies, pose) == first and len(searched) == 2
        moved = pose + np.array([0.05, 0.0, 0.0, 0.0])
        assert appliance_fit.door_for("microwave", views, moved)[1] > first[1] and len(searched) == 3
    finally:
        appliance_fit._door_search = real
    assert abs(first[0]) < 0.1  # the door is shut
