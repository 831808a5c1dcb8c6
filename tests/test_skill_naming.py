"""Taught skills are named action + target, and the same task gets the same name again."""

import pytest

from llmhrc.skills.naming import action_of, match_skill, name_skill, skill_key

LIBRARY = ["open_oven_handle", "open_oven_handle_ex", "close_oven", "open_cabinet", "open_cabinet_ex"]


def test_a_new_skill_is_named_action_plus_target():
    assert name_skill("open the oven", "oven_handle") == "open_oven_handle"
    assert name_skill("open the oven", "oven_handle", segment=1) == "open_oven_handle_ex"
    assert name_skill("power on the microwave", "microwave_knob") == "power_on_microwave_knob"


def test_the_papers_failure_close_oven_handle_reuses_close_oven():
    assert name_skill("close the oven", "oven_handle", LIBRARY) == "close_oven"
    assert match_skill("close_oven_handle", LIBRARY) == "close_oven"


@pytest.mark.parametrize(
    ("description", "target", "expected"),
    [
        ("shut the oven door", "oven_handle", "close_oven"),
        ("Open the oven, please", "oven_handle", "open_oven_handle"),
        ("open the cabinet", "cabinet_handle", "open_cabinet"),
    ],
)
def test_synonyms_and_rephrasings_find_the_existing_name(description, target, expected):
    assert name_skill(description, target, LIBRARY) == expected


def test_the_two_segments_of_one_demonstration_stay_two_skills():
    assert skill_key("open_oven_handle") != skill_key("open_oven_handle_ex")
    assert match_skill("open_oven_ex", LIBRARY) == "open_oven_handle_ex"


def test_a_close_misspelling_matches_but_another_object_does_not():
    assert match_skill("opn_oven_handle", LIBRARY) == "open_oven_handle"
    assert match_skill("open_microwave_handle", LIBRARY) is None
    assert match_skill("close_cabinet", LIBRARY) is None


def test_a_description_without_a_verb_is_a_clear_error():
    with pytest.raises(ValueError, match="no action verb"):
        action_of("the oven")
