"""The evaluation harness: which trials it runs, and that crashes and hangs become failed trials.

The trial functions here stand in for ``run_trial`` (module level, so spawned workers import them).
"""

from __future__ import annotations

import ctypes
import os
import sys
import time

import pytest

from llmhrc.evaluation.runner import EvalConfig, run_pool, run_ray, teach_needed, trial_specs
from llmhrc.evaluation.trials import TrialRecord, TrialSettings, TrialSpec

BAD_SEED = 2


def ok_trial(spec: TrialSpec) -> TrialRecord:
    return TrialRecord(spec.task, spec.seed, spec.hrc, executable=True, feasible=True, success=True, worker=os.getpid())


def exiting_trial(spec: TrialSpec) -> TrialRecord:
    if spec.seed == BAD_SEED:
        os._exit(3)
    return ok_trial(spec)


def segfault_trial(spec: TrialSpec) -> TrialRecord:
    if spec.seed == BAD_SEED:
        ctypes.string_at(0)  # reads address 0: SIGSEGV
    return ok_trial(spec)


def hanging_trial(spec: TrialSpec) -> TrialRecord:
    if spec.seed == BAD_SEED:
        time.sleep(60)
    return ok_trial(spec)


def raising_trial(spec: TrialSpec) -> TrialRecord:
    raise RuntimeError("not a TrialRecord")


def specs(n: int = 4) -> list[TrialSpec]:
    return [TrialSpec("open_microwave", seed) for seed in range(1, n + 1)]


def test_trials_run_in_spec_order_with_one_record_each():
    seen: list[int] = []
    out = run_pool(specs(), workers=2, trial_fn=ok_trial, on_record=lambda r: seen.append(r.seed))
    assert [r.seed for r in out] == [1, 2, 3, 4]
    assert all(r.success for r in out)
    assert sorted(seen) == [1, 2, 3, 4]
    assert len({r.worker for r in out} - {os.getpid()}) >= 1  # ran in other processes


@pytest.mark.parametrize("trial_fn", [exiting_trial, segfault_trial], ids=["os._exit", "segfault"])
def test_a_worker_crash_is_a_failed_trial_not_a_hung_evaluation(trial_fn):
    t0 = time.monotonic()
    out = run_pool(specs(), workers=2, timeout_s=60, trial_fn=trial_fn)
    assert time.monotonic() - t0 < 60
    crashed = [r for r in out if r.failure == "worker crashed"]
    assert [r.seed for r in crashed] == [BAD_SEED]
    assert not crashed[0].success and not crashed[0].executable
    assert all(r.success for r in out if r.seed != BAD_SEED)  # its neighbours ran again, alone


def test_a_trial_past_the_timeout_is_a_failed_trial_and_the_rest_still_run():
    t0 = time.monotonic()
    out = run_pool(specs(), workers=2, timeout_s=4, trial_fn=hanging_trial)
    assert time.monotonic() - t0 < 40  # not the 60 s the trial sleeps
    timed_out = [r for r in out if r.failure == "timeout"]
    assert [r.seed for r in timed_out] == [BAD_SEED]
    assert timed_out[0].wall_s >= 4
    assert all(r.success for r in out if r.seed != BAD_SEED)


def test_a_trial_function_that_raises_is_an_error_record():
    out = run_pool(specs(2), workers=1, trial_fn=raising_trial)
    assert [r.failure for r in out] == ["error", "error"]
    assert "not a TrialRecord" in out[0].detail


def test_the_suite_is_seven_tasks_times_n_plus_table_twos_basic_trials():
    all_specs = trial_specs(EvalConfig(trials=3, without_hrc_trials=1), TrialSettings())
    assert len(all_specs) == 7 * 3 + 2
    assert {s.seed for s in all_specs} == {1, 2, 3}
    hrc = {(s.task, s.hrc) for s in all_specs}
    assert ("roast_apple", True) in hrc and ("open_oven", False) in hrc and ("open_cabinet", False) in hrc
    assert ("roast_apple", False) not in hrc and ("put_stack", True) not in hrc


def test_only_the_needed_sub_tasks_are_taught():
    assert teach_needed(["put_stack", "warm_up_apple"]) == ()
    assert teach_needed(["roast_apple"]) == ("open_oven", "close_oven")
    assert teach_needed(["open_cabinet", "open_oven", "roast_apple"]) == ("open_oven", "open_cabinet", "close_oven")


def test_ray_runs_the_trials_on_two_local_workers_and_reports_a_crash():
    ray = pytest.importorskip("ray")
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray's workers do not import tests/
    try:
        out = run_ray(specs(3), "local", workers=2, timeout_s=60, trial_fn=exiting_trial)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
        ray.shutdown()
    assert [r.seed for r in out] == [1, 2, 3]
    assert [r.failure for r in out] == ["", "worker crashed", ""]
    assert out[0].success and out[2].success


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--tasks", "put_stack,make_coffee"], "make_coffee"), (["--detector", "sonar"], "sonar")],
)
def test_eval_rejects_bad_options_before_running_anything(args, message):
    import typer
    from typer.testing import CliRunner

    from llmhrc.cli.evaluate import eval_command

    app = typer.Typer()
    app.command()(eval_command)
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2
    assert message in result.output
