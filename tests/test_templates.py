"""Sub-task templates: skill calls expand into the paper's motion sequences, or into taught skills."""

import pytest

from llmhrc.core.goals import Predicate
from llmhrc.planner.feasibility import check
from llmhrc.robot.sim.tasks import TASKS, instance
from llmhrc.skills.learned import LearnedSkill, load_skill_declarations
from llmhrc.skills.paper import paper_skills_file
from llmhrc.skills.templates import SkillCall, by_name_only, expand, paper_plan, paper_skill_calls

PAPER_SKILLS = load_skill_declarations(paper_skills_file())


@pytest.mark.parametrize("task_id", list(TASKS))
@pytest.mark.parametrize("seed", [0, 3])
def test_the_templates_goals_are_the_simulators_task_goals(task_id, seed):
    inst = instance(task_id, seed)
    plan = paper_plan(task_id, inst.scene)

    def entailed(p):  # "stack the cups" is met by either cup on the other; the template names one
        flips = {Predicate("on", p.args), Predicate("on", p.args[::-1])} if p.name == "stacked" else set()
        return p in plan.goal or bool(flips & set(plan.goal))

    assert len(plan.goal) == len(inst.goal) and all(entailed(p) for p in inst.goal)


def test_put_expands_into_the_papers_instructive_example():
    plan = expand([SkillCall("put", ("apple", "plate"))])
    assert [str(c) for c in plan.calls()] == [
        "move_to_position(init)",
        "move_to_position(apple)",
        "gripper_control(close_low)",
        "move_to_position(init)",
        "move_to_position(plate_above)",
        "gripper_control(open)",
        "move_to_position(init)",
    ]
    assert plan.subtasks[0].description == "put the apple on the plate"


def test_warm_up_is_the_papers_four_sub_tasks():
    plan = expand([SkillCall("warm_up", ("apple",))])
    assert [st.description for st in plan.subtasks] == [
        "open the microwave",
        "put the apple into the microwave",
        "close the microwave",
        "power on the microwave",
    ]


def test_taught_skills_replace_the_basic_sequence_where_the_library_has_them():
    inst = instance("roast_apple", 0)
    plan = paper_plan("roast_apple", inst.scene, PAPER_SKILLS)
    calls = [str(c) for c in plan.calls()]
    assert calls[:2] == ["dmp_publish(open_oven_handle)", "dmp_publish(open_oven_handle_ex)"]
    assert "dmp_publish(close_oven)" in calls and "base_cycle_move" not in " ".join(calls)
    assert check(plan, inst.scene, learned=PAPER_SKILLS).feasible
    assert not check(paper_plan("roast_apple", inst.scene), inst.scene).feasible


def test_clean_table_puts_every_cup_and_bottle_in_the_box():
    inst = instance("clean_table", 0)
    assert paper_skill_calls("clean_table", inst.scene) == [SkillCall("clean_table")]
    plan = paper_plan("clean_table", inst.scene)
    moved = {st.calls[1].args[0] for st in plan.subtasks}
    assert moved == {o.name for o in inst.scene.objects if o.cls in ("cup", "bottle")}
    assert all(st.calls[4].args[0] == "storage_box_inside" for st in plan.subtasks)
    with pytest.raises(ValueError, match="needs the scene"):
        expand([SkillCall("clean_table")])


def test_an_unknown_template_or_wrong_arity_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown sub-task template 'fly'"):
        expand([SkillCall("fly", ("apple",))])
    with pytest.raises(ValueError, match="takes 2 argument"):
        expand([SkillCall("put", ("apple",))])
    with pytest.raises(ValueError, match="must differ"):
        expand([SkillCall("put", ("cup1", "cup1"))])


WIPE = LearnedSkill("wipe_plate", "wipe the plate with the sponge", "plate", effects=(), grasps=False)


def test_a_skill_no_template_covers_is_called_by_its_library_name():
    from llmhrc.planner.skill_mode import skill_prompt, skill_schema, skills_from_json

    learned = [*PAPER_SKILLS, WIPE]
    assert by_name_only(learned) == [WIPE]  # the door skills are reached through open()/close()
    plan = expand([SkillCall("skill", ("wipe_plate",))], learned)
    assert [str(c) for c in plan.calls()] == [
        "dmp_publish(wipe_plate)",
        "gripper_control(open)",
        "move_to_position(init)",
    ]
    assert plan.subtasks[0].description == "wipe the plate with the sponge"
    schema = skill_schema(["plate", "apple"], skills=["wipe_plate"])
    option = next(
        o for o in schema["properties"]["skills"]["items"]["anyOf"] if o["properties"]["template"] == {"const": "skill"}
    )
    assert option["properties"]["name"] == {"enum": ["wipe_plate"]}
    assert skills_from_json({"skills": [{"template": "skill", "name": "wipe_plate"}]}) == [
        SkillCall("skill", ("wipe_plate",))
    ]
    inst = instance("put_stack", 0)
    assert "  - wipe_plate: wipe the plate with the sponge" in skill_prompt(inst.scene, learned)
    assert "skill(name)" not in skill_prompt(inst.scene, PAPER_SKILLS)  # nothing to call by name


def test_calling_a_skill_the_library_lacks_is_an_error_naming_what_was_taught():
    with pytest.raises(KeyError, match=r"no taught skill named 'pour_cup' .*taught: wipe_plate"):
        expand([SkillCall("skill", ("pour_cup",))], [WIPE])
