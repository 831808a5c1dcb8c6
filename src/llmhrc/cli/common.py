"""What every ``llmhrc`` verb shares, defined once: the consoles, the progress bar, the bounds on numbers
and the LLM provider's options.

A seed is 0 … 2³²−1 (numpy's range; one scene each); a count of trials, scenes, images or examples at most
:data:`COUNT_MAX`, so that a typo of a few zeros is an error rather than days of work; floats must be finite.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from llmhrc.core.scene import SEED_MAX

if TYPE_CHECKING:
    from llmhrc.planner.examples import Similarity

__all__ = [
    "COUNT_MAX",
    "SEED_MAX",
    "SHOTS_MAX",
    "THREADS_MAX",
    "TOKENS_MAX",
    "WORKERS_MAX",
    "ApiKey",
    "BaseUrl",
    "Examples",
    "Gguf",
    "Lora",
    "MaxTokens",
    "Mode",
    "Model",
    "Shots",
    "SimilarityOpt",
    "Threads",
    "check_task",
    "console",
    "fail",
    "finite",
    "out_console",
    "progress_bar",
    "provider_backend",
    "similarity_choice",
]
COUNT_MAX = 100_000
THREADS_MAX = 256
WORKERS_MAX = 256
TOKENS_MAX = 32_768
SHOTS_MAX = 64

console = Console(stderr=True)  # messages, tables and progress: stderr, so that --json output stays clean
out_console = Console()  # what a verb prints as its result


def finite(value: float | None) -> float | None:
    """A Typer callback: refuse NaN and infinities, which pass ``min``/``max`` checks unnoticed."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"must be a finite number, not {value}")
    return value


def progress_bar() -> Progress:
    """The progress bar of long work (kept on screen in CI logs)."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=not os.environ.get("CI"),
    )


def check_task(task: str) -> str:
    """``task`` if the simulator has it, else a bad-parameter error listing the tasks."""
    from llmhrc.robot.sim.tasks import TASKS

    if task not in TASKS:
        raise typer.BadParameter(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")
    return task


def fail(e: Exception) -> typer.Exit:
    """Print ``e`` as one error line; the exit (code 2: bad input) for the caller to raise."""
    console.print(f"[red]error:[/] {escape(str(e))}", highlight=False)
    return typer.Exit(2)


# --- the LLM provider, the same options on every verb that plans
BaseUrl = Annotated[
    str | None,
    typer.Option(help="an OpenAI-compatible server, e.g. http://127.0.0.1:11434/v1 (env LLMHRC_LLM_BASE_URL); "
    "unset: the embedded local model"),
]  # fmt: skip
RobotOpt = Annotated[
    str,
    typer.Option(
        "--robot",
        help="sim: the simulated HSR in this process; ros2: the ROS 2 robot of config.toml's robot.ros2 table "
        "(or `llmhrc sim ros2-bridge`)",
    ),
]
Model = Annotated[str | None, typer.Option(help="model name at that server (env LLMHRC_LLM_MODEL)")]
ApiKey = Annotated[str | None, typer.Option(help="API key (env LLMHRC_LLM_API_KEY)", show_default=False)]
Gguf = Annotated[Path | None, typer.Option(help="embedded model: your own GGUF file (env LLMHRC_LLM_GGUF)")]
Lora = Annotated[
    str | None,
    typer.Option(help="embedded model: a LoRA adapter GGUF, or 'none' (env LLMHRC_LLM_LORA; default: the shipped one)"),
]
Threads = Annotated[int, typer.Option(min=1, max=THREADS_MAX, help="embedded model: CPU threads")]
Mode = Annotated[
    str,
    typer.Option(
        help="goal: the model states the goal and a search plans; skills: it picks sub-task templates; "
        "motions: it writes motion calls"
    ),
]


def provider_backend(
    base_url: str | None, model: str | None, api_key: str | None, gguf: Path | None, threads: int, lora: str | None
):
    """The LLM backend the provider flags choose (the embedded model when none is given)."""
    from llmhrc.planner.backends import make_backend

    return make_backend(base_url, model, api_key, gguf=gguf, threads=threads, lora=lora)


# --- the planner: few-shot examples and the answer budget
Examples = Annotated[
    Path | None,
    typer.Option(help="solved commands for few-shot retrieval (a corpus file); default: the shipped training split"),
]
Shots = Annotated[
    int | None,
    typer.Option(
        min=0,
        max=SHOTS_MAX,
        help="how many nearest examples to show (0: zero-shot; default 0 with the shipped adapter, else 3)",
    ),
]
SimilarityOpt = Annotated[str, typer.Option(help="how examples are ranked: minilm (sentence embedding) or trigram")]
MaxTokens = Annotated[
    int | None,
    typer.Option(
        min=16,
        max=TOKENS_MAX,
        help="answer budget in tokens (default: what the plan schema's bounds need); longer = truncated",
    ),
]


def similarity_choice(name: str) -> Similarity:
    """``--similarity`` checked: ``minilm`` or ``trigram``."""
    from llmhrc.planner.examples import SIMILARITIES

    if name not in SIMILARITIES:
        raise typer.BadParameter(f"--similarity must be one of {', '.join(SIMILARITIES)}, not {name!r}")
    return name  # type: ignore[return-value]


def check_robot(robot: str) -> str:
    """``robot`` if it is ``sim`` or ``ros2``; else a usage error."""
    from llmhrc.runtime.setup import ROBOTS

    if robot not in ROBOTS:
        raise typer.BadParameter(f"unknown robot {robot!r}: use one of {', '.join(ROBOTS)}", param_hint="--robot")
    return robot


def connect_robot(robot: str, task: str | None) -> tuple[object, object] | tuple[None, None]:
    """(robot, task world) for ``--robot ros2``; (None, None) for the simulator the caller makes."""
    if check_robot(robot) == "sim":
        return None, None
    from llmhrc.runtime.setup import ros2_task

    console.print("connecting to the ROS 2 robot…")
    return ros2_task(task)
