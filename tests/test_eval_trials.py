"""Trials of the task suite: perceived labels against the simulator's, and one trial per task end to end.

The end-to-end tests (marked ``slow``; select them with ``-m slow -k test_eval_trials``) run the
real thing — perception, the embedded planner, the feasibility check, the executor — on one
scene per task, with the simulator's segmentation as the detector except for one YOLO trial.
They check that a trial completes with a consistent record, not that it succeeds.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from llmhrc.core import Failure, MotionCall, Plan, Scene, SceneObject, SubTask
from llmhrc.core.goals import Predicate
from llmhrc.evaluation.trials import (
    HARNESS_FAILURES,
    LLMEndpoint,
    TrialFailure,
    TrialRecord,
    TrialSettings,
    TrialSpec,
    match_labels,
    motion_failure,
    needed_objects,
    plan_objects,
    relabel_truth,
    run_trial,
    translate_goal,
)
from llmhrc.robot.sim.tasks import PAPER_TASKS, TASKS


def obj(name: str, cls: str, x: float, y: float) -> SceneObject:
    return SceneObject(name, cls, (x, y, 0.8))


TRUTH = Scene(
    (
        obj("cup1", "cup", 0.6, -0.4),  # the simulator numbers along the table, here right to left
        obj("cup2", "cup", 0.6, -0.1),
        obj("apple", "apple", 0.6, 0.1),
        obj("plate", "plate", 0.7, 0.3),
        obj("microwave", "microwave", 1.0, 0.6),
        obj("microwave_handle", "microwave_handle", 0.9, 0.5),
    )
)


def perceived(*objs: SceneObject) -> Scene:
    return Scene(objs)


def test_perceived_labels_match_the_nearest_true_object_of_their_class():
    seen = perceived(
        obj("cup1", "cup", 0.61, -0.11),  # Algorithm 1: the leftmost cup is cup1
        obj("cup2", "cup", 0.60, -0.41),
        obj("apple", "apple", 0.6, 0.11),
        obj("plate", "plate", 0.7, 0.3),
        obj("microwave", "microwave", 1.0, 0.6),
        obj("microwave_handle", "microwave_handle", 0.9, 0.5),
    )
    m = match_labels(seen, TRUTH)
    assert m.to_true["cup1"] == "cup2" and m.to_true["cup2"] == "cup1"
    assert m.missed == () and m.phantoms == ()


def test_the_goal_is_stated_in_the_planners_labels_and_checked_in_the_simulators():
    seen = perceived(obj("cup1", "cup", 0.61, -0.11), obj("cup2", "cup", 0.60, -0.41))
    known, to_world = relabel_truth(TRUTH, match_labels(seen, TRUTH), seen)
    goal = TASKS["put_stack"].goal(known)
    assert Predicate("stacked", ("cup1", "cup2")) in goal  # the cups as the planner saw them
    assert Predicate("stacked", ("cup2", "cup1")) in translate_goal(goal, to_world)  # the same cups in the simulator
    assert known.get("cup1").p[1] == pytest.approx(-0.1)  # true positions


def test_a_missed_object_keeps_a_name_the_perceived_scene_does_not_use():
    seen = perceived(obj("cup", "cup", 0.6, -0.1))
    m = match_labels(seen, TRUTH)
    assert m.to_true == {"cup": "cup2"} and "cup1" in m.missed
    known, to_world = relabel_truth(TRUTH, m, seen)
    assert sorted(o.name for o in known.of_class("cup")) == ["cup", "cup1"]
    assert to_world["cup"] == "cup2" and to_world["cup1"] == "cup1"


def test_a_fresh_label_avoids_every_perceived_label():
    seen = perceived(obj("cup1", "cup", 0.6, -0.1), obj("cup2", "cup", 0.1, 0.9))  # cup2: a false detection
    m = match_labels(seen, TRUTH)
    assert m.phantoms == ("cup2",) and m.missed[0] == "cup1"
    known, to_world = relabel_truth(TRUTH, m, seen)
    assert to_world["cup3"] == "cup1" and "cup2" not in known


def test_a_duplicated_appliance_is_a_phantom_and_the_appliance_counts_as_missed():
    seen = perceived(obj("microwave1", "microwave", 1.0, 0.6), obj("microwave2", "microwave", 1.0, 0.7))
    m = match_labels(seen, TRUTH)
    assert set(m.phantoms) == {"microwave1", "microwave2"} and "microwave" in m.missed
    known, _ = relabel_truth(TRUTH, m, seen)
    assert "microwave" in known  # appliances keep their one name
    assert needed_objects((Predicate("door_open", ("microwave",)),), known) == ["microwave", "microwave_handle"]


def test_a_goal_needs_its_objects_and_the_parts_of_its_appliances():
    goal = (Predicate("inside", ("apple", "microwave")), Predicate("powered", ("microwave",)))
    scene = Scene((*TRUTH.objects, obj("microwave_knob", "microwave_knob", 0.9, 0.7)))
    assert needed_objects(goal, scene) == ["apple", "microwave", "microwave_handle", "microwave_knob"]


def test_plan_objects_are_the_targets_of_its_calls():
    plan = Plan(
        (
            SubTask(
                "x",
                (
                    MotionCall("move_to_position", ("apple",)),
                    MotionCall("move_to_position", ("plate_above",)),
                    MotionCall("move_to_position", ("init",)),
                    MotionCall("dmp_publish", ("open_oven_handle",)),
                    MotionCall("close_move", ("microwave",)),
                ),
            ),
        )
    )
    assert plan_objects(plan) == ["apple", "plate", "microwave"]


@pytest.mark.parametrize(
    ("failure", "call", "expected"),
    [
        (Failure.GRASP_MISSED, "gripper_control", TrialFailure.GRASP_LOST),
        (Failure.COLLISION, "move_to_position", TrialFailure.UNREACHABLE),
        (Failure.UNREACHABLE, "dmp_publish", TrialFailure.DMP_FAILED),
        (Failure.PERCEPTION_MISS, "move_to_position", TrialFailure.PERCEPTION_MISS),
        (None, "", TrialFailure.UNREACHABLE),
    ],
)
def test_a_failed_step_maps_to_a_trial_failure(failure, call, expected):
    assert motion_failure(failure, call) is expected


def test_an_unknown_task_is_an_error_record_not_an_exception():
    r = run_trial(TrialSpec("make_coffee", 1))
    assert r.failure == "error" and "make_coffee" in r.detail


# ---------------------------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """The taught library and the embedded server, once for the module."""
    from llmhrc.evaluation.runner import shared_llm, teach_library, teach_needed

    lib = tmp_path_factory.mktemp("eval") / "taught.sqlite"
    teach_library(lib, teach_needed(PAPER_TASKS), seed=0)
    with shared_llm(threads=1) as (endpoint, shots, _name):
        yield TrialSettings(llm=endpoint, library=str(lib), detector="segmentation", shots=shots)


def check_consistent(r: TrialRecord) -> None:
    assert r.failure not in {f.value for f in HARNESS_FAILURES}, r.detail
    assert r.success == (r.failure == ""), (r.failure, r.detail)
    assert not r.feasible or r.executable
    assert not r.executable or r.plan
    assert r.perceive_s > 0 and r.wall_s >= r.perceive_s
    if r.status:  # it was executed
        assert r.sim_s > 0 and r.execute_s > 0
    if r.failure:
        assert r.failure in {f.value for f in TrialFailure} and r.detail


# the one YOLO trial: the microwave is where the default detector is surest
DETECTOR = {"open_microwave": "yolo"}


@pytest.mark.slow
@pytest.mark.parametrize("task", PAPER_TASKS)
def test_one_trial_of_each_task_runs_end_to_end(shared, task):
    spec = TrialSpec(task, 1, TASKS[task].needs_hrc, replace(shared, detector=DETECTOR.get(task, "segmentation")))
    r = run_trial(spec)
    check_consistent(r)
    assert (r.task, r.seed, r.hrc, r.detector) == (task, 1, TASKS[task].needs_hrc, spec.settings.detector)
    assert r.goal


@pytest.mark.slow
def test_an_evaluation_teaches_runs_in_a_worker_and_writes_its_report(shared, tmp_path):
    from llmhrc.evaluation.report import write_report
    from llmhrc.evaluation.runner import EvalConfig, evaluate

    config = EvalConfig(tasks=("open_cabinet",), trials=1, without_hrc_trials=0, workers=1, settings=shared)
    got: list[TrialRecord] = []
    result = evaluate(config, llm=shared.llm, keep_library=tmp_path / "taught.sqlite", on_record=got.append)
    assert len(result.records) == 1 == len(got)
    check_consistent(result.records[0])
    assert result.records[0].hrc and result.library is not None and result.library.is_file()
    paths = write_report(result.records, tmp_path, result.meta)
    assert "Open cabinet (HRC)" in paths["report"].read_text()


def test_a_robot_that_cannot_be_reached_is_an_error_record_that_says_so():
    def dead(task, seed, start):
        raise ConnectionError("no joint states from /hsrb/joint_states within 5 s")

    settings = TrialSettings(llm=LLMEndpoint("http://127.0.0.1:9/v1", "none"), detector="truth")
    r = run_trial(TrialSpec("open_microwave", 1, settings=settings), connect=dead)
    assert r.failure == "error" and "no joint states" in r.detail and not r.executable


@pytest.mark.slow
def test_a_trial_runs_on_the_robot_its_connect_gives_and_closes_it(shared):
    from llmhrc.runtime.setup import sim_task

    calls, closed = [], []

    def connect(task, seed, start):
        calls.append((task, seed, start))
        robot, world = sim_task(task, seed, start)
        close = robot.close
        robot.close = lambda: (closed.append(True), close())
        return robot, world

    spec = TrialSpec("open_microwave", 2, settings=replace(shared, detector="segmentation"))
    r = run_trial(spec, connect=connect)
    check_consistent(r)
    assert calls == [("open_microwave", 2, ())] and r.goal == "door_open(microwave)"
    assert closed == [True]  # the trial hands the robot back
