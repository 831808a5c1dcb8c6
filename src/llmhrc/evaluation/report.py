"""What an evaluation writes: ``report.md`` (Tables I and II beside the paper's), ``trials.csv``, plots.

Plots are PNG, drawn with matplotlib when it is importable, else with Pillow (as ``skills.plot``).
"""

from __future__ import annotations

import csv
import datetime as dt
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from llmhrc.evaluation.metrics import (
    FAILURE_ORDER,
    TableRow,
    by_group,
    failure_counts,
    table_one,
    table_two,
    timing,
)
from llmhrc.evaluation.paper import row_label
from llmhrc.evaluation.trials import TrialRecord

COLUMNS = tuple(f.name for f in fields(TrialRecord))
OURS_COLOR = (31, 119, 180)
PAPER_COLOR = (180, 180, 180)
FAILURE_COLORS = {
    "perception miss": (214, 39, 40),
    "plan invalid": (148, 103, 189),
    "infeasible": (140, 86, 75),
    "grasp lost": (255, 127, 14),
    "unreachable": (31, 119, 180),
    "DMP failed": (44, 160, 44),
    "goal not reached": (188, 189, 34),
    "worker crashed": (0, 0, 0),
    "timeout": (127, 127, 127),
    "error": (227, 119, 194),
}


def write_csv(records: Iterable[TrialRecord], path: Path) -> Path:
    """Every trial, one row each (``TrialRecord.to_row``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in records:
            w.writerow(r.to_row())
    return path


def read_csv(path: Path) -> list[TrialRecord]:
    """The records of a ``trials.csv``."""
    with path.open(newline="") as f:
        return [TrialRecord.from_row(row) for row in csv.DictReader(f)]


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _table(rows: Sequence[TableRow]) -> list[str]:
    lines = [
        "| Task | Trials (paper) | Executability (paper) | Feasibility (paper) | Success rate (paper) |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for row in rows:
        r, p = row.rates, row.paper

        def cell(ours: float, paper: float | None) -> str:
            return f"{_pct(ours)} ({_pct(paper)})" if paper is not None else f"{_pct(ours)} (–)"

        label = f"**{row.label}**" if row.label == "Total" else row.label
        lines.append(
            f"| {label} | {r.n} ({p.trials if p else '–'}) "
            f"| {cell(r.executability, p.executability if p else None)} "
            f"| {cell(r.feasibility, p.feasibility if p else None)} "
            f"| {cell(r.success_rate, p.success if p else None)} |"
        )
    return lines


def _failure_table(records: list[TrialRecord]) -> list[str]:
    groups = by_group(records)
    counts = {g: failure_counts(rs) for g, rs in groups.items()}
    used = [c for c in FAILURE_ORDER if any(cnt[c] for cnt in counts.values())]
    if not used:
        return ["No trial failed."]
    lines = ["| Task | Trials | Failed | " + " | ".join(used) + " |", "| --- " * (3 + len(used)) + "|"]
    total = failure_counts(records)
    for g, rs in groups.items():
        c = counts[g]
        cells = " | ".join(str(c[u]) if c[u] else "" for u in used)
        lines.append(f"| {row_label(*g)} | {len(rs)} | {sum(c.values())} | {cells} |")
    cells = " | ".join(str(total[u]) for u in used)
    lines.append(f"| **All** | {len(records)} | {sum(total.values())} | {cells} |")
    return lines


def _timing_table(records: list[TrialRecord]) -> list[str]:
    lines = [
        "| Task | Trials | Median wall s | Max wall s | Median perceive s | Median plan s | Median execute s "
        "| Median sim s |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]

    def med(rs: list[TrialRecord], attr: str) -> str:
        vs = sorted(getattr(r, attr) for r in rs)
        return f"{vs[len(vs) // 2]:.1f}" if vs else "–"

    for g, rs in by_group(records).items():
        t = timing(rs)
        lines.append(
            f"| {row_label(*g)} | {t.n} | {t.median_s:.1f} | {t.max_s:.1f} | {med(rs, 'perceive_s')} "
            f"| {med(rs, 'plan_s')} | {med(rs, 'execute_s')} | {med(rs, 'sim_s')} |"
        )
    return lines


def _examples(records: list[TrialRecord], limit: int = 3) -> list[str]:
    lines = []
    for g, rs in by_group(records).items():
        failed = [r for r in rs if not r.success][:limit]
        for r in failed:
            detail = r.detail.replace("|", "/").replace("\n", " ")[:240]
            lines.append(f"- {row_label(*g)}, seed {r.seed}: **{r.failure or '?'}** — {detail}")
    return lines or ["(none)"]


def render_markdown(records: Sequence[TrialRecord], meta: Mapping[str, Any], plots: Mapping[str, str]) -> str:
    """The text of ``report.md``."""
    rs = list(records)
    one, two = table_one(rs), table_two(rs)
    lines = ["# llmhrc evaluation: the paper's task suite in simulation", ""]
    lines.append(f"Written {dt.datetime.now().astimezone().isoformat(timespec='seconds')}.")
    lines.append("")
    for k, v in meta.items():
        lines.append(f"- {k}: {v}")
    lines += [
        "",
        "Each cell is ours, with the paper's figure in brackets (paper Tables I and II, section IV; "
        "the paper ran a real HSR with GPT-4 and YOLOv5). Executability: the plan parses and validates. "
        "Feasibility: it reaches the goal in the symbolic checker on the simulator's true scene (perfect "
        "motion and perception). Success: the goal holds in the simulator at the end.",
        "",
        "## Table I — executability, feasibility and success",
        "",
    ]
    lines += _table(one) if one else ["(no trials)"]
    lines += ["", "## Table II — the one-shot sub-tasks without and with HRC", ""]
    lines += _table(two) if two else ["(Table II's rows were not run)"]
    lines += ["", "## Failure reasons", "", "Each failed trial counts once, under its first cause.", ""]
    lines += _failure_table(rs)
    lines += ["", "## Time per trial", ""]
    lines += _timing_table(rs)
    lines += ["", "## Plots", ""]
    for title, name in plots.items():
        lines.append(f"![{title}]({name})")
        lines.append("")
    lines += ["## Some failed trials", ""]
    lines += _examples(rs)
    lines += ["", "Every trial, with its plan, failure reason and times: [trials.csv](trials.csv).", ""]
    return "\n".join(lines)


def write_report(
    records: Sequence[TrialRecord], out: Path, meta: Mapping[str, Any] | None = None, renderer: str = "auto"
) -> dict[str, Path]:
    """Write ``trials.csv``, the plots and ``report.md`` into ``out``; their paths by name."""
    out.mkdir(parents=True, exist_ok=True)
    rs = list(records)
    paths = {"trials": write_csv(rs, out / "trials.csv")}
    plots: dict[str, str] = {}
    one = [r for r in table_one(rs) if r.label != "Total"]
    if one:
        plot_success(one, out / "success_rates.png", renderer)
        paths["success_plot"] = out / "success_rates.png"
        plots["success rate per task vs the paper's"] = "success_rates.png"
    if any(not r.success for r in rs):
        plot_failures(rs, out / "failure_reasons.png", renderer)
        paths["failure_plot"] = out / "failure_reasons.png"
        plots["failure reasons per task"] = "failure_reasons.png"
    report = out / "report.md"
    report.write_text(render_markdown(rs, meta or {}, plots))
    paths["report"] = report
    return paths


# ---------------------------------------------------------------------------------------------- plots


def _failure_matrix(records: Sequence[TrialRecord]) -> tuple[list[str], list[str], list[list[int]]]:
    """(group labels, categories used, counts[group][category])."""
    groups = by_group(records)
    counts = [failure_counts(rs) for rs in groups.values()]
    used = [c for c in FAILURE_ORDER if any(cnt[c] for cnt in counts)]
    return [row_label(*g) for g in groups], used, [[cnt[c] for c in used] for cnt in counts]


def plot_success(rows: Sequence[TableRow], dest: Path, renderer: str = "auto") -> str:
    """Bars of our success rate per task beside the paper's; returns the renderer used."""
    labels = [r.label for r in rows]
    ours = [100 * r.rates.success_rate for r in rows]
    paper = [100 * r.paper.success if r.paper else 0.0 for r in rows]
    return _render(
        lambda: _success_matplotlib(labels, ours, paper, dest),
        lambda: _bars_pillow("success rate (%): ours (blue) vs the paper (grey)", labels, [ours, paper],
                             [OURS_COLOR, PAPER_COLOR], 100.0, dest, stacked=False),
        renderer,
    )  # fmt: skip


def plot_failures(records: Sequence[TrialRecord], dest: Path, renderer: str = "auto") -> str:
    """Stacked bars of failure reasons per task; returns the renderer used."""
    labels, used, m = _failure_matrix(records)
    series = [[row[k] for row in m] for k in range(len(used))]
    top = float(max((sum(row) for row in m), default=1) or 1)
    colors = [FAILURE_COLORS.get(c, (100, 100, 100)) for c in used]
    return _render(
        lambda: _failures_matplotlib(labels, used, series, colors, dest),
        lambda: _bars_pillow("failed trials per task, by reason: " + ", ".join(used), labels, series, colors,
                             top, dest, stacked=True, legend=used),
        renderer,
    )  # fmt: skip


def _render(with_matplotlib: Any, with_pillow: Any, renderer: str) -> str:
    if renderer not in ("auto", "matplotlib", "pillow"):
        raise ValueError(f"renderer must be auto, matplotlib or pillow, not {renderer!r}")
    if renderer in ("auto", "matplotlib"):
        try:
            with_matplotlib()
            return "matplotlib"
        except ImportError:
            if renderer == "matplotlib":
                raise
    with_pillow()
    return "Pillow"


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _rgb(c: tuple[int, int, int]) -> tuple[float, float, float]:
    return (c[0] / 255, c[1] / 255, c[2] / 255)


def _success_matplotlib(labels: list[str], ours: list[float], paper: list[float], dest: Path) -> None:
    import numpy as np

    fig = _figure(10, 4.8)
    ax = fig.subplots()
    x = np.arange(len(labels))
    ax.bar(x - 0.2, ours, 0.4, label="ours (simulation)", color=_rgb(OURS_COLOR))
    ax.bar(x + 0.2, paper, 0.4, label="paper (real HSR)", color=_rgb(PAPER_COLOR))
    for xi, v in zip(x, ours):
        ax.text(xi - 0.2, v + 1, f"{v:.0f}", ha="center", fontsize=8)
    ax.set_xticks(x, labels, rotation=20, ha="right")
    ax.set_ylim(0, 110)
    ax.set_ylabel("success rate (%)")
    ax.set_title("Success rate per task: ours vs the paper's Table I")
    ax.legend(loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(dest, format="png")


def _failures_matplotlib(
    labels: list[str], used: list[str], series: list[list[int]], colors: list[tuple[int, int, int]], dest: Path
) -> None:
    import numpy as np

    fig = _figure(10, 4.8)
    ax = fig.subplots()
    x = np.arange(len(labels))
    bottom = np.zeros(len(labels))
    for name, values, color in zip(used, series, colors):
        ax.bar(x, values, 0.6, bottom=bottom, label=name, color=_rgb(color))
        bottom += np.asarray(values, dtype=float)
    ax.set_xticks(x, labels, rotation=20, ha="right")
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("failed trials")
    ax.set_title("Why trials failed (first cause)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(dest, format="png")


def _bars_pillow(
    title: str,
    labels: list[str],
    series: list[list[float]],
    colors: list[tuple[int, int, int]],
    top: float,
    dest: Path,
    *,
    stacked: bool,
    legend: list[str] | None = None,
) -> None:
    from PIL import Image, ImageDraw

    w, h, left, bottom_pad, top_pad = 1000, 480, 50, 90, 40
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    d.text((left, 10), title, fill="black")
    x0, y0, x1, y1 = left, top_pad, w - 20, h - bottom_pad
    d.line((x0, y1, x1, y1), fill="black")
    d.line((x0, y0, x0, y1), fill="black")
    # counts get whole-number ticks; rates quarters
    ticks = range(0, int(top) + 1, max(1, math.ceil(top / 5))) if stacked else [top * k / 4 for k in range(5)]
    for v in ticks:
        y = y1 - (y1 - y0) * v / top
        d.line((x0 - 4, y, x1, y), fill=(225, 225, 225))
        d.text((5, y - 6), f"{v:.0f}", fill="black")
    n = max(len(labels), 1)
    slot = (x1 - x0) / n
    for i, label in enumerate(labels):
        cx = x0 + slot * (i + 0.5)
        base = 0.0
        for k, values in enumerate(series):
            v = float(values[i])
            if stacked:
                bx0, bx1 = cx - slot * 0.3, cx + slot * 0.3
                ya, yb = y1 - (y1 - y0) * (base + v) / top, y1 - (y1 - y0) * base / top
                base += v
            else:
                bw = slot * 0.7 / len(series)
                bx0 = cx - slot * 0.35 + k * bw
                bx1 = bx0 + bw
                ya, yb = y1 - (y1 - y0) * v / top, y1
            if yb > ya:
                d.rectangle((bx0, ya, bx1, yb), fill=colors[k])
        d.text((cx - slot * 0.45, y1 + 6), label[:22], fill="black")
    if legend:
        lx = left
        for name, color in zip(legend, colors):
            d.rectangle((lx, h - 30, lx + 12, h - 18), fill=color)
            d.text((lx + 16, h - 30), name, fill="black")
            lx += 20 + 7 * len(name)
    dest.parent.mkdir(parents=True, exist_ok=True)
    img.save(dest, format="PNG")
