"""``llmhrc doctor``: checks that say what to install or set when something is missing."""

from __future__ import annotations

import importlib.metadata as md
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from llmhrc.core.paths import data_home

PINNED = {"mujoco": "4.0.1", "mink": "1.3.0", "openai": "3.51.0", "llama-cpp-bin": "11434.0.0"}

_RENDER_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="box" size=".1 .1 .1"/></worldbody></mujoco>')
r = mujoco.Renderer(m, 32, 32)
r.update_scene(mujoco.MjData(m))
r.render()
r.close()
"""


@dataclass(frozen=True)
class Check:
    name: str
    status: str  # ok | warn | fail
    detail: str


def check_python() -> Check:
    v = sys.version_info
    if v >= (3, 11):
        return Check("python", "ok", sys.version.split()[0])
    return Check("python", "fail", f"{sys.version.split()[0]}: llmhrc needs Python 3.11 or newer")


def check_packages() -> list[Check]:
    out = []
    for pkg, want in PINNED.items():
        try:
            have = md.version(pkg)
        except md.PackageNotFoundError:
            out.append(Check(pkg, "fail", f"not installed: run `make install` (or pip install {pkg}=={want})"))
            continue
        status = "ok" if have == want else "warn"
        out.append(Check(pkg, status, have if status == "ok" else f"{have}, tested with {want}"))
    return out


def check_rendering(timeout: float = 60.0) -> Check:
    """Start an offscreen renderer in a child process with the configured MUJOCO_GL."""
    backend = os.environ.get("MUJOCO_GL", "egl")
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        p = subprocess.run(
            [sys.executable, "-c", _RENDER_PROBE], env=env, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return Check("rendering", "fail", f"MUJOCO_GL={backend}: the renderer did not start within {timeout:.0f} s")
    if p.returncode == 0:
        return Check("rendering", "ok", f"MUJOCO_GL={backend}")
    last = (p.stderr.strip().splitlines() or ["no output"])[-1]
    hint = (
        "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
        if backend == "egl"
        else "apt-get install libosmesa6"
    )
    return Check(
        "rendering",
        "fail",
        f"MUJOCO_GL={backend}: {last}. Install: {hint} "
        "(or try MUJOCO_GL=osmesa); physics runs without it, cameras do not",
    )


def check_data_home() -> Check:
    home = data_home()
    try:
        home.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=home):
            pass
    except OSError as e:
        return Check("data folder", "fail", f"{home} is not writable ({e}); set LLMHRC_HOME to a writable folder")
    return Check("data folder", "ok", str(home))


def check_video() -> Check:
    try:
        import imageio_ffmpeg

        return Check("video", "ok", f"ffmpeg {imageio_ffmpeg.get_ffmpeg_version()}")
    except Exception as e:
        return Check("video", "warn", f"no ffmpeg ({e}); videos fall back to GIF: pip install imageio-ffmpeg")


def check_detector() -> Check:
    """The YOLO weights the default detector loads, and whether onnxruntime opens them."""
    from llmhrc.perception.detection import WeightsError
    from llmhrc.perception.detectors import default_weights, make_detector

    try:
        det = make_detector("yolo", default_weights())
    except WeightsError as e:
        return Check("detector", "warn", f"{e}")
    return Check("detector", "ok", f"{det.weights} ({len(det.classes)} classes)")  # type: ignore[attr-defined]


def check_llm() -> Check:
    """The planner's provider: a configured server, or the embedded llama-server and its model file."""
    from llmhrc.planner.backends.base import LLMUnavailableError
    from llmhrc.planner.backends.embedded import EmbeddedConfig, server_binary
    from llmhrc.planner.backends.openai_compat import ENV_BASE_URL, ENV_MODEL

    if os.environ.get(ENV_BASE_URL):
        model = os.environ.get(ENV_MODEL, "default")
        return Check("planner LLM", "ok", f"{os.environ[ENV_BASE_URL]} (model {model}; not contacted)")
    try:
        binary, model = server_binary(), EmbeddedConfig().model_path()
    except LLMUnavailableError as e:
        return Check("planner LLM", "fail", str(e))
    return Check("planner LLM", "ok", f"embedded: {binary.name} + {model.name}")


def check_env_files() -> list[Check]:
    out = []
    for var in ("LLMHRC_YOLO_WEIGHTS", "LLMHRC_DMP_LIBRARY"):
        v = os.environ.get(var)
        if not v:
            continue
        p = Path(v).expanduser()
        if var == "LLMHRC_YOLO_WEIGHTS" and not p.is_file():
            out.append(Check(var, "fail", f"{p} does not exist: point it at an ONNX model file or unset it"))
        elif var == "LLMHRC_DMP_LIBRARY" and not p.parent.exists():
            out.append(Check(var, "fail", f"folder {p.parent} does not exist: create it or change the path"))
        else:
            out.append(Check(var, "ok", str(p)))
    return out


def run_checks() -> list[Check]:
    return [
        check_python(),
        *check_packages(),
        check_rendering(),
        check_data_home(),
        check_video(),
        check_detector(),
        check_llm(),
        *check_env_files(),
    ]
