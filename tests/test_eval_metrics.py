"""The paper's metrics, tables and report on hand-made trial records."""

from __future__ import annotations

import pytest

from llmhrc.evaluation.metrics import failure_counts, rates, table_one, table_two
from llmhrc.evaluation.paper import PAPER_TABLE_I, PAPER_TABLE_I_TOTAL, PAPER_TABLE_II, paper_row
from llmhrc.evaluation.report import read_csv, render_markdown, write_csv, write_report
from llmhrc.evaluation.trials import TrialFailure, TrialRecord, TrialSpec


def rec(task: str, seed: int, e: bool, f: bool, s: bool, failure: str = "", hrc: bool | None = None) -> TrialRecord:
    hrc = task in ("open_oven", "open_cabinet", "roast_apple") if hrc is None else hrc
    return TrialRecord(task, seed, hrc, "yolo", e, f, s, failure, wall_s=2.0 + seed)


def suite() -> list[TrialRecord]:
    """Two trials of each paper task; a few failures of each kind; Table II's basic-library trials."""
    out = []
    for row in PAPER_TABLE_I:
        out += [rec(row.task, 1, True, True, True), rec(row.task, 2, True, True, False, "grasp lost")]
    out[-1] = rec("roast_apple", 2, False, False, False, "plan invalid")
    out[1] = rec("put_stack", 2, True, False, False, "infeasible")
    out += [
        rec("open_oven", 1, True, False, False, "infeasible", hrc=False),
        rec("open_cabinet", 1, True, False, False, "infeasible", hrc=False),
    ]
    return out


def test_rates_are_fractions_of_the_group():
    r = rates([rec("put_stack", 1, True, True, True), rec("put_stack", 2, True, False, False, "infeasible")])
    assert (r.n, r.executable, r.feasible, r.success) == (2, 2, 1, 1)
    assert (r.executability, r.feasibility, r.success_rate) == (1.0, 0.5, 0.5)


def test_rates_of_no_trials_are_zero():
    assert rates([]).success_rate == 0.0


def test_a_trial_the_harness_lost_counts_with_none_of_the_three():
    spec = TrialSpec("put_stack", 3)
    lost = TrialRecord.harness_failure(spec, TrialFailure.WORKER_CRASHED, "died")
    r = rates([rec("put_stack", 1, True, True, True), lost])
    assert (r.n, r.executable, r.feasible, r.success) == (2, 1, 1, 1)
    assert lost.failure == "worker crashed"


def test_table_one_has_the_papers_rows_in_order_then_total():
    rows = table_one(suite())
    assert [r.label for r in rows] == [p.label for p in PAPER_TABLE_I] + ["Total"]
    assert all(r.paper is not None for r in rows)
    assert rows[-1].paper is PAPER_TABLE_I_TOTAL


def test_table_one_uses_the_hrc_trials_for_the_hrc_rows():
    oven = next(r for r in table_one(suite()) if r.task == "open_oven")
    assert oven.hrc and oven.label == "Open oven (HRC)"
    assert oven.rates.n == 2 and oven.rates.feasible == 2  # the basic-library trial is Table II's


def test_total_pools_every_table_one_trial():
    total = table_one(suite())[-1].rates
    assert total.n == 14
    assert total.executable == 13 and total.feasible == 12 and total.success == 7


def test_total_has_no_paper_figure_for_a_subset_of_tasks():
    rows = table_one([rec("put_stack", 1, True, True, True)])
    assert [r.label for r in rows] == ["Put&Stack", "Total"]
    assert rows[-1].paper is None


def test_table_two_compares_the_basic_library_with_hrc():
    rows = table_two(suite())
    assert [r.label for r in rows] == [p.label for p in PAPER_TABLE_II]
    basic_oven = rows[0]
    assert not basic_oven.hrc and basic_oven.rates.n == 1
    assert (basic_oven.rates.executability, basic_oven.rates.feasibility) == (1.0, 0.0)
    assert rows[1].rates.n == 2


def test_a_task_outside_the_paper_gets_its_own_row():
    rows = table_one([rec("close_microwave", 1, True, True, True)])
    assert rows[0].label == "close_microwave" and rows[0].paper is None


def test_failure_counts_count_each_failed_trial_once():
    counts = failure_counts(suite())
    assert counts["grasp lost"] == 5
    assert counts["infeasible"] == 3
    assert counts["plan invalid"] == 1
    assert sum(counts.values()) == 9  # 7 paper tasks x 1 failure + 2 basic-library trials


def test_paper_figures_match_table_one():
    assert paper_row("I", "roast_apple", True).executability == pytest.approx(0.957)
    assert paper_row("I", "warm_up_apple", False).success == pytest.approx(0.609)
    assert paper_row("II", "open_oven", False).feasibility == 0.0
    assert sum(r.trials for r in PAPER_TABLE_I) == PAPER_TABLE_I_TOTAL.trials == 161


def test_csv_rows_read_back_as_the_same_records(tmp_path):
    records = suite()
    records[0].plan = "put the apple on the plate: move_to_position(apple); gripper_control(close) | x: y"
    records[0].detail = 'a "quoted", multi\nline reason'
    path = write_csv(records, tmp_path / "trials.csv")
    assert read_csv(path) == records


def test_report_shows_both_tables_beside_the_papers_figures():
    text = render_markdown(suite(), {"detector": "yolo"}, {})
    assert "## Table I" in text and "## Table II" in text
    assert "| Roast apple (HRC) | 2 (23) | 50.0% (95.7%) |" in text
    assert "| **Total** | 14 (161) |" in text
    assert "| Open oven | 1 (1) | 100.0% (100.0%) | 0.0% (0.0%) | 0.0% (0.0%) |" in text
    assert "grasp lost" in text


@pytest.mark.parametrize("renderer", ["pillow", "auto"])
def test_report_writes_the_csv_the_plots_and_the_markdown(tmp_path, renderer):
    paths = write_report(suite(), tmp_path, {"trials per task": 2}, renderer=renderer)
    for key in ("report", "trials", "success_plot", "failure_plot"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0
    assert paths["success_plot"].read_bytes()[:4] == b"\x89PNG"
    assert "success_rates.png" in paths["report"].read_text()
