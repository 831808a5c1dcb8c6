"""The figures the paper reports for its task suite, transcribed from ``reference/paper.tex``.

Table I (``tab:success_rates``, "Executability, Feasibility, and Success Rates of LLM-based
Autonomy and Human-Robot Collaboration") and Table II (``tab:comparison``, "Comparison of
Executability, Feasibility, and Success Rates for Sub-Tasks With and Without HRC"). Rates are
fractions (the paper prints percentages with one decimal).
"""

from __future__ import annotations

from dataclasses import dataclass

TABLE_I = "I"
TABLE_II = "II"


@dataclass(frozen=True)
class PaperRow:
    """One row of one of the paper's tables.

    Attributes:
        table: ``"I"`` or ``"II"``.
        label: the row's name as the paper prints it.
        task: our task id (``robot.sim.tasks.TASKS``); empty for the Total row.
        hrc: the row uses skills taught by demonstration.
        trials: the paper's "Num of trials".
        executability, feasibility, success: the paper's rates (fractions).
    """

    table: str
    label: str
    task: str
    hrc: bool
    trials: int
    executability: float
    feasibility: float
    success: float

    @property
    def source(self) -> str:
        return f"paper Table {self.table}, row '{self.label}'"


def _row(table: str, label: str, task: str, hrc: bool, trials: int, e: float, f: float, s: float) -> PaperRow:
    return PaperRow(table, label, task, hrc, trials, e / 100.0, f / 100.0, s / 100.0)


# Table I, in the paper's order; the Total row pools all 161 trials
PAPER_TABLE_I: tuple[PaperRow, ...] = (
    _row(TABLE_I, "Put&Stack", "put_stack", False, 23, 100.0, 100.0, 91.3),
    _row(TABLE_I, "Open microwave", "open_microwave", False, 23, 100.0, 100.0, 82.6),
    _row(TABLE_I, "Open oven (HRC)", "open_oven", True, 23, 100.0, 100.0, 91.3),
    _row(TABLE_I, "Open cabinet (HRC)", "open_cabinet", True, 23, 100.0, 100.0, 87.0),
    _row(TABLE_I, "Clean table", "clean_table", False, 23, 100.0, 95.7, 87.0),
    _row(TABLE_I, "Warm up apple", "warm_up_apple", False, 23, 100.0, 100.0, 60.9),
    _row(TABLE_I, "Roast apple (HRC)", "roast_apple", True, 23, 95.7, 87.0, 56.5),
)
PAPER_TABLE_I_TOTAL = _row(TABLE_I, "Total", "", False, 161, 99.4, 97.5, 79.5)

# Table II: the two one-shot sub-tasks with the basic library only, then with HRC
PAPER_TABLE_II: tuple[PaperRow, ...] = (
    _row(TABLE_II, "Open oven", "open_oven", False, 1, 100.0, 0.0, 0.0),
    _row(TABLE_II, "Open oven (HRC)", "open_oven", True, 23, 100.0, 100.0, 91.3),
    _row(TABLE_II, "Open cabinet", "open_cabinet", False, 1, 100.0, 0.0, 0.0),
    _row(TABLE_II, "Open cabinet (HRC)", "open_cabinet", True, 23, 100.0, 100.0, 87.0),
)

# the task ids that need taught skills in the paper (its "(HRC)" rows)
# the tasks Table II also runs with the basic library only
WITHOUT_HRC_TASKS = tuple(r.task for r in PAPER_TABLE_II if not r.hrc)


def paper_row(table: str, task: str, hrc: bool) -> PaperRow | None:
    """The paper's row for ``task`` (with or without HRC) in ``table``, if it has one."""
    rows = PAPER_TABLE_I if table == TABLE_I else PAPER_TABLE_II
    return next((r for r in rows if r.task == task and r.hrc == hrc), None)


def row_label(task: str, hrc: bool) -> str:
    """The paper's name for a task (``Open oven (HRC)``), or the task id when it has none."""
    row = paper_row(TABLE_I, task, hrc) or paper_row(TABLE_II, task, hrc)
    return row.label if row else (f"{task} (HRC)" if hrc else task)
