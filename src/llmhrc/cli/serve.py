"""``llmhrc serve``: the web supervisor on a simulated robot."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from llmhrc.cli.common import (
    SEED_MAX,
    ApiKey,
    BaseUrl,
    Gguf,
    Lora,
    Model,
    RobotOpt,
    Threads,
    check_task,
    connect_robot,
    console,
    finite,
    provider_backend,
)


def serve(
    host: Annotated[str, typer.Option(help="address to listen on; keep the default unless you know why not")] = (
        "127.0.0.1"
    ),
    port: Annotated[int, typer.Option(min=1, max=65535, help="TCP port")] = 8765,
    task: Annotated[str, typer.Option(help="the simulated scene's task (see `llmhrc sim tasks`)")] = "warm_up_apple",
    seed: Annotated[int, typer.Option(min=0, max=SEED_MAX, help="scene seed")] = 0,
    detector: Annotated[str, typer.Option(help="yolo, segmentation (simulator reference) or truth")] = "yolo",
    library: Annotated[
        Path | None,
        typer.Option("--library", help="DMP library file (default: LLMHRC_DMP_LIBRARY, or LLMHRC_HOME's)"),
    ] = None,
    realtime: Annotated[
        float,
        typer.Option(
            min=0.0, max=100.0, callback=finite, help="simulated seconds per wall second (1: real time; 0: fast)"
        ),
    ] = 1.0,
    token: Annotated[
        str | None,
        typer.Option(help="the access token (≥ 16 characters); visible to other users in `ps`: prefer --token-file"),
    ] = None,
    token_file: Annotated[
        Path | None,
        typer.Option(help="a file holding the access token (default: LLMHRC_TOKEN, else a new random one)"),
    ] = None,
    allow_host: Annotated[
        list[str] | None,
        typer.Option(help="another Host name to answer to (e.g. robot-pc.lan); repeat for more"),
    ] = None,
    base_url: BaseUrl = None,
    model: Model = None,
    api_key: ApiKey = None,
    gguf: Gguf = None,
    robot: RobotOpt = "sim",
    lora: Lora = None,
    threads: Threads = 2,
    https: Annotated[
        bool,
        typer.Option(
            "--https",
            help="serve over HTTPS (a headset's browser needs it for VR): a self-signed certificate made on "
            "first use under the data folder, or --cert/--key",
        ),
    ] = False,
    cert: Annotated[Path | None, typer.Option(help="with --https: your certificate (PEM)")] = None,
    key: Annotated[Path | None, typer.Option(help="with --https: its private key (PEM)")] = None,
) -> None:
    """Serve the web supervisor: chat, plan tree, head camera, pause / stop / e-stop, teaching, the skill library.

    Open the address it prints (it carries the token). Every API call needs the token; the API is
    documented at /docs. The server answers only to the localhost names, the --host address, this
    machine's name and --allow-host names, and refuses state changes sent from other sites' pages.
    """
    from llmhrc.core.errors import LlmhrcError
    from llmhrc.runtime.setup import DETECTORS
    from llmhrc.ui.auth import allowed_hosts, resolve_token

    if detector not in DETECTORS:
        raise typer.BadParameter(f"unknown detector {detector!r}; choose one of: {', '.join(DETECTORS)}")
    check_task(task)
    if token is not None and token_file is not None:
        raise typer.BadParameter("give the token once: --token or --token-file, not both")
    try:
        secret = resolve_token(token, token_file)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    if token is not None:
        console.print(
            "[yellow]warning:[/] a token given with --token can be read by other users of this machine (`ps`); "
            "use --token-file or the LLMHRC_TOKEN environment variable instead"
        )
    _check_address(host, port)
    if (cert is not None or key is not None) and not https:
        raise typer.BadParameter("--cert and --key go with --https")
    tls: tuple[Path, Path] | None = None
    if https:
        from llmhrc.ui.tls import CertificateError, certificate

        try:
            tls = certificate(cert, key, host)
        except CertificateError as e:
            raise typer.BadParameter(str(e)) from None
    if not _is_loopback(host):
        console.print(
            f"[yellow]warning:[/] listening on {host}: anyone who can reach it and has the token can move the robot"
            + ("" if tls else ", and the token travels in plain HTTP; prefer --https, or 127.0.0.1 with an SSH tunnel")
        )

    import uvicorn

    from llmhrc.runtime.session import Session
    from llmhrc.runtime.setup import SessionConfig
    from llmhrc.ui import create_app

    console.print(f"starting the session: task {task}, scene {seed}, detector {detector} …")
    from llmhrc.planner.defaults import make_planner

    try:
        backend = provider_backend(base_url, model, api_key, gguf, threads, lora)
    except (LlmhrcError, ValueError) as e:
        console.print(f"[red]cannot start the planner:[/] {escape(str(e))}", highlight=False)
        raise typer.Exit(1) from None
    try:
        bot, world = connect_robot(robot, None)  # over ROS 2 the task is the robot's (the bridge's)
        if world is not None:
            task = getattr(world, "task", None)  # type: ignore[assignment]
        cfg = SessionConfig(task=task, seed=seed, detector=detector, library=library, realtime=realtime)
        session = Session(cfg, planner=make_planner(backend), robot=bot, world=world)  # type: ignore[arg-type]
    except LlmhrcError as e:
        backend.close()
        console.print(f"[red]cannot start the session:[/] {escape(str(e))}", highlight=False)
        raise typer.Exit(1) from None
    try:
        app = create_app(session, secret, hosts=allowed_hosts(host, allow_host or ()))
        shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
        base = f"{'https' if tls else 'http'}://{_url_host(shown)}:{port}"
        console.print(f"supervisor: [bold]{base}/?token={secret}[/]", highlight=False, soft_wrap=True)
        console.print(f"API docs:   {base}/docs (Authorize with the token)", highlight=False, soft_wrap=True)
        if tls is not None:
            console.print(f"certificate: {tls[0]} (self-signed unless yours: the browser asks to trust it once)")
        ssl = {"ssl_certfile": str(tls[0]), "ssl_keyfile": str(tls[1])} if tls else {}
        uvicorn.run(app, host=host, port=port, log_level="warning", **ssl)  # type: ignore[arg-type]
    finally:
        session.close()
        backend.close()


def _check_address(host: str, port: int) -> None:
    """Refuse an address that cannot be listened on, before the session (and the LLM) start."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as e:
        raise typer.BadParameter(f"--host {host!r} is not an address of this machine: {e}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as e:
            raise typer.BadParameter(
                f"cannot listen on {host}:{port} ({e.strerror or e}): is another server using the port? Pass --port N"
            ) from None


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
