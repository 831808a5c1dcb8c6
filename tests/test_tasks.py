"""The paper's motion sequences on the simulated robot: zero-shot tasks succeed, HRC tasks fail physically."""

import numpy as np
import pytest

from llmhrc.core.catalog import APPLIANCES, KNOB_ON
from llmhrc.robot.sim import kitchen, tasks
from llmhrc.robot.sim.world import World
from llmhrc.runtime.reference import run_reference_trial

SEEDS = range(10)
ZERO_SHOT = ["put_stack", "open_microwave", "close_microwave", "power_on_microwave", "warm_up_apple", "clean_table"]


@pytest.mark.slow
@pytest.mark.parametrize("task", ZERO_SHOT)
def test_the_papers_sequence_succeeds_on_at_least_9_of_10_seeds(task):
    results = [run_reference_trial(task, s) for s in SEEDS]
    failures = [(r.seed, r.reason, r.failed_call, r.failure) for r in results if not r.success]
    assert len(failures) <= 1, failures


def test_an_apple_carried_to_the_microwave_rides_over_its_front_edge_as_the_base_drives_up():
    """warm_up_apple seed 22: the base's last leg brought the held apple level with the microwave's
    top into its front edge, and the apple was knocked out of the hand."""
    r = run_reference_trial("warm_up_apple", 22)
    assert r.success, (r.reason, r.failed_call, r.failure)


@pytest.mark.slow
def test_opening_the_oven_with_the_basic_library_fails_on_every_seed_because_its_hinge_is_horizontal():
    for s in SEEDS:
        r = run_reference_trial("open_oven", s)
        assert not r.success, s
        # the horizontal arc of base_cycle_move cannot follow a door that swings down
        assert "oven door at" in r.reason


@pytest.mark.slow
def test_opening_the_cabinet_with_the_basic_library_fails_on_every_seed_because_it_is_latched():
    for s in SEEDS:
        r = run_reference_trial("open_cabinet", s)
        assert not r.success and "cabinet door at" in r.reason, s


def test_the_cabinet_latch_releases_when_the_door_is_pushed_in():
    world = World(kitchen.generate(0))
    adr = world.model.jnt_qposadr[world.model.joint("cabinet_door").id]
    world.step(100)
    assert world.latches["cabinet"].latched
    world.data.qpos[adr] = -0.035  # pushed in ~2 degrees
    world.step(1000)
    assert not world.latches["cabinet"].latched
    assert world.joint("cabinet_door") > 0.2  # it sprang open: a taught pull can finish the job


def test_the_latched_cabinet_door_cannot_be_pulled_open():
    world = World(kitchen.generate(0))
    dof = world.model.jnt_dofadr[world.model.joint("cabinet_door").id]
    for _ in range(500):
        world.data.qfrc_applied[dof] = 5.0  # a strong pull on the handle
        world.step()
    assert world.joint("cabinet_door") < 0.02


def test_the_oven_door_stays_where_it_is_opened_so_a_taught_motion_can_open_it():
    world = World(kitchen.generate(0))
    adr = world.model.jnt_qposadr[world.model.joint("oven_door").id]
    world.data.qpos[adr] = np.radians(80)
    world.step(1500)
    assert world.joint("oven_door") > tasks.DOOR_OPEN


def test_success_predicates_read_the_true_state():
    spec = tasks.TASKS["warm_up_apple"].scene_spec(0)
    world = World(spec)
    ok, why = tasks.TASKS["warm_up_apple"].success(world)
    assert not ok and "apple is not in the microwave" in why and "not powered on" in why
    m, d = world.model, world.data
    # put the apple in the cavity, close the door, turn the knob: all by hand
    g = APPLIANCES["microwave"]
    (x0, x1), (y0, y1), (z0, _) = g.cavity
    mw = world.body_pos("microwave")
    yaw = np.arctan2(world.body_mat("microwave")[1, 0], world.body_mat("microwave")[0, 0])
    local = np.array([(x0 + x1) / 2, (y0 + y1) / 2, z0 + 0.001])
    c, s = np.cos(yaw), np.sin(yaw)
    p = mw + np.array([c * local[0] - s * local[1], s * local[0] + c * local[1], local[2]])
    apple = m.jnt_qposadr[m.joint("apple").id]
    d.qpos[apple : apple + 3] = p
    d.qpos[m.jnt_qposadr[m.joint("microwave_knob").id]] = KNOB_ON + 0.2
    world.step(300)
    ok, why = tasks.TASKS["warm_up_apple"].success(world)
    assert ok, why


def test_every_task_lists_its_papers_command_and_a_sequence():
    from llmhrc.skills.templates import paper_plan

    for t in tasks.TASKS.values():
        assert t.command
        assert all(st.calls for st in paper_plan(t.id, _scene_for(t)).subtasks)


def _scene_for(task):
    from llmhrc.robot.sim.truth import true_scene

    return true_scene(World(task.scene_spec(0)))


def test_the_cups_count_as_stacked_either_way_up_in_the_simulator():
    spec = tasks.TASKS["put_stack"].scene_spec(0)
    world = World(spec)
    goal = (tasks.Predicate("stacked", ("cup1", "cup2")),)
    ok, why = tasks.goal_holds(world, goal)
    assert not ok and "neither of cup1 and cup2" in why
    m, d = world.model, world.data
    top = m.jnt_qposadr[m.joint("cup2").id]  # cup2 onto cup1: the goal names them the other way round
    d.qpos[top : top + 3] = world.body_pos("cup1") + np.array([0.0, 0.0, 0.101])
    world.step(300)
    ok, why = tasks.goal_holds(world, goal)
    assert ok, why
