"""``llmhrc serve``: the web supervisor on a simulated robot."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from llmhrc.cli_planner import ApiKey, BaseUrl, Gguf, Lora, Model, Threads, provider_backend

console = Console(stderr=True)
DETECTORS = ("yolo", "segmentation", "truth")


def serve(
    host: Annotated[str, typer.Option(help="address to listen on; keep the default unless you know why not")] = (
        "127.0.0.1"
    ),
    port: Annotated[int, typer.Option(min=1, max=65535, help="TCP port")] = 8765,
    task: Annotated[str, typer.Option(help="the simulated scene's task (see `llmhrc sim tasks`)")] = "warm_up_apple",
    seed: Annotated[int, typer.Option(help="scene seed")] = 0,
    detector: Annotated[str, typer.Option(help="yolo, segmentation (simulator reference) or truth")] = "yolo",
    library: Annotated[
        Path | None,
        typer.Option("--library", help="DMP library file (default: LLMHRC_DMP_LIBRARY, or LLMHRC_HOME's)"),
    ] = None,
    realtime: Annotated[
        float, typer.Option(min=0.0, help="simulated seconds per wall second (1: real time; 0: as fast as it can)")
    ] = 1.0,
    token: Annotated[
        str | None, typer.Option(help="the access token (default: LLMHRC_TOKEN, else a new random one)")
    ] = None,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    lora: Lora = None,
    threads: Threads = 2,
) -> None:
    """Serve the web supervisor: chat, plan tree, head camera, pause / stop / e-stop, teaching, the skill library.

    Open the address it prints (it carries the token). Every API call needs the token; the API is
    documented at /docs.
    """
    from llmhrc.core.errors import LlmhrcError
    from llmhrc.ui.auth import resolve_token

    if detector not in DETECTORS:
        raise typer.BadParameter(f"unknown detector {detector!r}; choose one of: {', '.join(DETECTORS)}")
    _check_task(task)
    try:
        secret = resolve_token(token)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    if not _is_loopback(host):
        console.print(
            f"[yellow]warning:[/] listening on {host}: anyone who can reach it and has the token can move the robot, "
            "and the token travels in plain HTTP; prefer 127.0.0.1 with an SSH tunnel"
        )

    import uvicorn

    from llmhrc.runtime.session import Session, SessionConfig
    from llmhrc.ui import create_app

    console.print(f"starting the session: task {task}, scene {seed}, detector {detector} …")
    from llmhrc.planner.defaults import make_planner

    try:
        backend = provider_backend(base_url, model, api_key, gguf, threads, lora)
    except (LlmhrcError, ValueError) as e:
        console.print(f"[red]cannot start the planner:[/] {e}", highlight=False)
        raise typer.Exit(1) from None
    try:
        cfg = SessionConfig(task=task, seed=seed, detector=detector, library=library, realtime=realtime)
        session = Session(cfg, planner=make_planner(backend))
    except LlmhrcError as e:
        backend.close()
        console.print(f"[red]cannot start the session:[/] {e}", highlight=False)
        raise typer.Exit(1) from None
    try:
        app = create_app(session, secret)
        shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
        base = f"http://{_url_host(shown)}:{port}"
        console.print(f"supervisor: [bold]{base}/?token={secret}[/]", highlight=False, soft_wrap=True)
        console.print(f"API docs:   {base}/docs (Authorize with the token)", highlight=False, soft_wrap=True)
        uvicorn.run(app, host=host, port=port, log_level="warning")
    finally:
        session.close()
        backend.close()


def _check_task(task: str) -> None:
    from llmhrc.robot.sim.tasks import TASKS

    if task not in TASKS:
        raise typer.BadParameter(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
