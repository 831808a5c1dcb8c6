"""A taught skill drawn as a PNG: its demonstration against the DMP's rollout (x, y, z, gripper over time).

Drawn with matplotlib when it is importable, else with Pillow, so that the plot needs no extra.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from llmhrc.dmp import PoseTrajectory
    from llmhrc.skills.dmp_library import StoredSkill

DIMENSIONS = ("x", "y", "z", "gripper")
Curves = list["np.ndarray | None"]  # x, y, z, gripper (None: not recorded)


def _series(traj: PoseTrajectory, t0: float = 0.0) -> tuple[np.ndarray, Curves]:
    return traj.times - t0, [traj.positions[:, 0], traj.positions[:, 1], traj.positions[:, 2], traj.gripper]


def plot_skill(skill: StoredSkill, dest: Path, renderer: str = "auto") -> str:
    """Draw ``skill``'s demonstration vs its rollout into ``dest`` (PNG); returns the renderer used."""
    rollout = skill.dmp.rollout()
    demo_t, demo_y = _series(skill.demo, float(skill.demo.times[0]))
    dmp_t, dmp_y = _series(rollout)
    dest.parent.mkdir(parents=True, exist_ok=True)
    if renderer in ("auto", "matplotlib"):
        try:
            _plot_matplotlib(skill.name, demo_t, demo_y, dmp_t, dmp_y, dest)
            return "matplotlib"
        except ImportError:
            if renderer == "matplotlib":
                raise
    _plot_pillow(skill.name, demo_t, demo_y, dmp_t, dmp_y, dest)
    return "Pillow"


def _plot_matplotlib(
    title: str, demo_t: np.ndarray, demo_y: Curves, dmp_t: np.ndarray, dmp_y: Curves, dest: Path
) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 6), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True)
    for ax, dim, d, r in zip(axes.flat, DIMENSIONS, demo_y, dmp_y):
        if d is None or r is None:
            ax.text(0.5, 0.5, "no gripper recorded", ha="center", va="center", transform=ax.transAxes)
        else:
            ax.plot(demo_t, d, label="demonstration", color="tab:blue")
            ax.plot(dmp_t, r, label="DMP rollout", color="tab:orange", linestyle="--")
            ax.legend(loc="best", fontsize=8)
        ax.set_title(dim)
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(dest, format="png")


def _plot_pillow(title: str, demo_t: np.ndarray, demo_y: Curves, dmp_t: np.ndarray, dmp_y: Curves, dest: Path) -> None:
    import numpy as np
    from PIL import Image, ImageDraw

    w, h, pad = 900, 600, 40
    img = Image.new("RGB", (w, h), "white")
    draw = ImageDraw.Draw(img)
    draw.text((pad, 10), f"{title}: demonstration (blue) vs DMP rollout (orange)", fill="black")
    cell_w, cell_h = (w - pad) // 2, (h - pad) // 2
    for k, (dim, d, r) in enumerate(zip(DIMENSIONS, demo_y, dmp_y)):
        x0, y0 = pad // 2 + (k % 2) * cell_w + 50, pad + (k // 2) * cell_h + 20
        x1, y1 = x0 + cell_w - 80, y0 + cell_h - 60
        draw.rectangle((x0, y0, x1, y1), outline="gray")
        draw.text((x0, y0 - 14), dim, fill="black")
        if d is None or r is None:
            draw.text(((x0 + x1) // 2 - 50, (y0 + y1) // 2), "no gripper recorded", fill="black")
            continue
        lo = float(min(d.min(), r.min()))
        hi = float(max(d.max(), r.max()))
        if hi - lo < 1e-9:
            lo, hi = lo - 1e-3, hi + 1e-3
        t_end = float(max(demo_t[-1], dmp_t[-1])) or 1.0
        draw.text((x0 - 48, y0), f"{hi:.3f}", fill="black")
        draw.text((x0 - 48, y1 - 10), f"{lo:.3f}", fill="black")
        draw.text((x1 - 40, y1 + 4), f"{t_end:.2f} s", fill="black")
        # the demonstration drawn wider, so that it still shows where the rollout lies on top of it
        for t, v, colour, width in ((demo_t, d, (31, 119, 180), 5), (dmp_t, r, (255, 127, 14), 2)):
            px = x0 + (np.asarray(t) / t_end) * (x1 - x0)
            py = y1 - (np.asarray(v) - lo) / (hi - lo) * (y1 - y0)
            draw.line(list(zip(px.tolist(), py.tolist())), fill=colour, width=width)
    img.save(dest, format="PNG")
