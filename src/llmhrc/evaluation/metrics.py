"""The paper's metrics over trial records: per-task rates, failure counts, Table I and Table II rows.

Executability, feasibility and success are each the fraction of a group's trials that have it
(the paper's definitions, section IV-C); a trial the harness lost (worker crashed, timed out)
counts in the group with none of the three. The Total row pools every trial of Table I, as the
paper's does (99.4% = 160/161).
"""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from llmhrc.evaluation.paper import (
    PAPER_TABLE_I,
    PAPER_TABLE_I_TOTAL,
    PAPER_TABLE_II,
    PaperRow,
    row_label,
)
from llmhrc.evaluation.trials import TrialFailure, TrialRecord

Group = tuple[str, bool]  # (task id, hrc)


@dataclass(frozen=True)
class Rates:
    """Counts of one group of trials; the rates are fractions (0 when the group is empty)."""

    n: int
    executable: int
    feasible: int
    success: int

    @property
    def executability(self) -> float:
        return self.executable / self.n if self.n else 0.0

    @property
    def feasibility(self) -> float:
        return self.feasible / self.n if self.n else 0.0

    @property
    def success_rate(self) -> float:
        return self.success / self.n if self.n else 0.0


def rates(records: Iterable[TrialRecord]) -> Rates:
    """Executability, feasibility and success counts of ``records``."""
    rs = list(records)
    return Rates(len(rs), sum(r.executable for r in rs), sum(r.feasible for r in rs), sum(r.success for r in rs))


def group_of(record: TrialRecord) -> Group:
    return (record.task, record.hrc)


def by_group(records: Iterable[TrialRecord]) -> dict[Group, list[TrialRecord]]:
    """Records per (task, hrc), in first-seen order."""
    out: dict[Group, list[TrialRecord]] = {}
    for r in records:
        out.setdefault(group_of(r), []).append(r)
    return out


def failure_counts(records: Iterable[TrialRecord]) -> Counter[str]:
    """How many trials failed for each reason (``TrialFailure`` values; successes are not counted)."""
    return Counter(r.failure for r in records if not r.success and r.failure)


FAILURE_ORDER = tuple(f.value for f in TrialFailure)


@dataclass(frozen=True)
class TableRow:
    """One row of a results table: our figures, and the paper's for the same row when it has one."""

    label: str
    task: str
    hrc: bool
    rates: Rates
    paper: PaperRow | None

    @property
    def n(self) -> int:
        return self.rates.n


def _rows(paper_rows: Sequence[PaperRow], groups: dict[Group, list[TrialRecord]]) -> list[TableRow]:
    out = []
    for p in paper_rows:
        rs = groups.get((p.task, p.hrc))
        if rs:
            out.append(TableRow(p.label, p.task, p.hrc, rates(rs), p))
    return out


def table_one(records: Iterable[TrialRecord]) -> list[TableRow]:
    """Table I: each of the paper's seven tasks that was run (HRC rows with taught skills), then Total.

    Tasks outside the paper's seven follow in first-seen order; Total pools the rows above it.
    """
    groups = by_group(records)
    rows = _rows(PAPER_TABLE_I, groups)
    paper_groups = {(p.task, p.hrc) for p in (*PAPER_TABLE_I, *PAPER_TABLE_II)}
    for (task, hrc), rs in groups.items():
        if (task, hrc) not in paper_groups:
            rows.append(TableRow(row_label(task, hrc), task, hrc, rates(rs), None))
    if rows:
        pooled = [r for row in rows for r in groups[(row.task, row.hrc)]]
        full = {(row.task, row.hrc) for row in rows} == {(p.task, p.hrc) for p in PAPER_TABLE_I}
        rows.append(TableRow("Total", "", False, rates(pooled), PAPER_TABLE_I_TOTAL if full else None))
    return rows


def table_two(records: Iterable[TrialRecord]) -> list[TableRow]:
    """Table II: Open oven and Open cabinet with the basic library only, and with HRC (rows that were run)."""
    return _rows(PAPER_TABLE_II, by_group(records))


@dataclass(frozen=True)
class Timing:
    """Wall-clock seconds per trial of one group."""

    n: int
    median_s: float
    max_s: float
    total_s: float


def timing(records: Iterable[TrialRecord]) -> Timing:
    ws = [r.wall_s for r in records]
    if not ws:
        return Timing(0, 0.0, 0.0, 0.0)
    return Timing(len(ws), statistics.median(ws), max(ws), sum(ws))
