import pytest

from llmhrc.core import Scene, SceneObject
from llmhrc.planner.ambiguity import resolve_references
from llmhrc.planner.prompt import AMBIGUITY_QUESTION

SCENE = Scene(
    (
        SceneObject("cup1", "cup", (1.1, 0.3, 0.77)),
        SceneObject("cup2", "cup", (1.1, 0.1, 0.77)),
        SceneObject("cup3", "cup", (1.1, -0.1, 0.77)),
        SceneObject("apple", "apple", (1.1, 0.5, 0.75)),
        SceneObject("plate", "plate", (1.1, -0.4, 0.73)),
    )
)
GROUND = Scene(
    (
        SceneObject("cup", "cup", (1.1, 0.3, 0.77)),
        SceneObject("apple", "apple", (1.1, 0.5, 0.75)),
        SceneObject("plate", "plate", (1.1, -0.4, 0.73)),
        SceneObject("storage_box", "storage_box", (0.9, -0.6, 0.75)),
        SceneObject("microwave", "microwave", (1.3, 0.6, 0.9)),
    )
)


@pytest.mark.parametrize("command", ["pick the cup", "put the mug on the plate", "give me a cup"])
def test_a_class_with_several_instances_and_no_position_word_is_a_question(command):
    text, q = resolve_references(command, SCENE)
    assert q is not None and q.question == AMBIGUITY_QUESTION
    assert q.choices == ("cup1", "cup2", "cup3") and text == command


@pytest.mark.parametrize(
    ("command", "resolved"),
    [
        ("pick the middle cup", "pick cup2"),
        ("pick the left cup", "pick cup1"),
        ("pick the leftmost cup", "pick cup1"),
        ("pick the right cup", "pick cup3"),
        ("put the second cup on the plate", "put cup2 on the plate"),
        ("put the third mug on the plate", "put cup3 on the plate"),
    ],
)
def test_position_and_ordinal_words_resolve_through_algorithm_1_labels(command, resolved):
    assert resolve_references(command, SCENE) == (resolved, None)


@pytest.mark.parametrize("command", ["put the apple on the plate", "stack the cups", "pick cup2", "clean the table"])
def test_unique_objects_plurals_and_labels_are_not_ambiguous(command):
    assert resolve_references(command, SCENE) == (command, None)


@pytest.mark.parametrize(
    ("command", "grounded"),
    [
        ("put the mug on the dish", "put the cup on the plate"),
        ("warm the red apple in the microwave oven", "warm the apple in the microwave"),
        ("drop the fruit into the storage bin", "drop the apple into the storage_box"),
        ("put all the mugs in the box", "put all the mugs in the storage_box"),  # a plural stays
    ],
)
def test_objects_the_scene_holds_once_are_named_by_their_label(command, grounded):
    assert resolve_references(command, GROUND) == (grounded, None)


def test_a_synonym_of_a_class_with_several_instances_is_still_a_question():
    _, question = resolve_references("put the mug on the dish", SCENE)
    assert question is not None and question.choices == ("cup1", "cup2", "cup3")
