import numpy as np
import pytest

from llmhrc.core import MotionCall, Pose, Scene, SceneObject, TargetName, UnknownObjectError
from llmhrc.core.geometry import axis_angle, mat_to_quat, quat_to_mat
from llmhrc.core.scene import class_of_label


def test_quaternion_round_trip_for_random_rotations():
    rng = np.random.default_rng(0)
    for _ in range(50):
        r = axis_angle(rng.normal(size=3), rng.uniform(-np.pi, np.pi))
        assert np.allclose(quat_to_mat(mat_to_quat(r)), r, atol=1e-9)


def test_pose_matrix_holds_position_and_rotation():
    r = axis_angle([0, 0, 1], 0.5)
    t = Pose.from_matrix([1, 2, 3], r).matrix()
    assert np.allclose(t[:3, 3], [1, 2, 3]) and np.allclose(t[:3, :3], r)


@pytest.mark.parametrize(
    ("text", "base", "suffix"),
    [
        ("plate_above", "plate", "_above"),
        ("storage_box_inside", "storage_box", "_inside"),
        ("cup2", "cup2", ""),
        ("microwave_handle", "microwave_handle", ""),
    ],
)
def test_target_names_split_into_object_and_suffix(text, base, suffix):
    t = TargetName.parse(text)
    assert (t.base, t.suffix) == (base, suffix)


def test_unknown_object_error_lists_the_known_names():
    scene = Scene((SceneObject("apple", "apple", (1, 0, 0.75)), SceneObject("cup1", "cup", (1, 0.2, 0.77))))
    with pytest.raises(UnknownObjectError) as e:
        scene.get("banana")
    assert "banana" in str(e.value) and "apple" in str(e.value) and "cup1" in str(e.value)


def test_labels_map_to_classes():
    assert class_of_label("cup2") == "cup"
    assert class_of_label("microwave_handle") == "microwave_handle"


def test_motion_call_prints_like_the_paper():
    assert str(MotionCall("base_cycle_move", (0.3, 88.0))) == "base_cycle_move(0.3, 88)"
    assert str(MotionCall("move_to_position", ("apple",))) == "move_to_position(apple)"
