import contextlib
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.truth import true_scene


@pytest.fixture
def robot_apple_cup():
    """A robot in a scene with an apple, a plate and two cups; closed after the test."""
    with SimHSR(kitchen.generate(3, required=("apple", "plate", "cup", "cup"))) as r:
        yield r, true_scene(r.world)


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def uvicorn_thread(app, log_level: str = "warning"):
    """``app`` served by a real uvicorn server on a free loopback port in a thread; yields its base URL."""
    import threading
    import time

    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=free_port(), log_level=log_level))
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20.0
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{server.config.port}"
    finally:
        server.should_exit = True
        thread.join(15.0)


def exported_skill(folder: Path, name: str) -> Path:
    """One taught-looking skill (tests/test_dmp_library.py's demonstration) exported as ``folder/export/NAME.json``."""
    from llmhrc.dmp import CartesianDMP
    from llmhrc.skills.dmp_library import DMPLibrary
    from test_dmp_library import _demo, _skill

    demo = _demo()
    with DMPLibrary.open(folder / "seed.sqlite") as seed:
        seed.save(_skill(CartesianDMP(n_basis=15).fit_trajectory(demo), demo, name=name))
        (path,) = seed.export(folder / "export")
    return path


@pytest.fixture
def tab(tmp_path: Path):
    """A fresh headless Chromium page with its own profile (the browser tests' set-up)."""
    from test_ui_browser import CHROMIUM, CHROMIUM_FLAGS, Tab, sync_api

    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_FLAGS,
            viewport={"width": 1440, "height": 960},
        )
        try:
            yield Tab(context.pages[0] if context.pages else context.new_page())
        finally:
            context.close()
