"""The embedded default: llama.cpp's server with the packaged small model, started and stopped by llmhrc."""

import urllib.request

import pytest

from llmhrc.planner.backends import EmbeddedBackend, EmbeddedConfig
from llmhrc.planner.planner import Planner, PlanResult
from llmhrc.planner.validate import validate
from llmhrc.robot.sim.tasks import instance


def test_the_embedded_model_answers_a_schema_valid_plan_that_validates():
    inst = instance("put_stack", 0)
    backend = EmbeddedBackend(EmbeddedConfig(threads=2))
    with backend:
        # tight bounds so the small model's answer always closes within the token budget
        planner = Planner(backend, max_tokens=700, max_subtasks=1, max_calls=7)
        out = planner.plan("put the apple on the plate", inst.scene, inst.goal[:1])
        url = backend.server.base_url
        assert backend.server.running
    assert isinstance(out, PlanResult), out
    assert 1 <= len(out.plan.calls()) <= 7
    assert validate(out.plan, inst.scene) == []
    assert out.verdict is not None  # feasibility judged, whatever the small model chose
    assert not backend.server.running
    with pytest.raises(OSError):
        urllib.request.urlopen(url.removesuffix("/v1") + "/health", timeout=2)


def test_the_adapter_setting_is_a_file_none_or_the_shipped_one_for_the_packaged_model(tmp_path, monkeypatch):
    from llmhrc.planner.backends.base import LLMUnavailableError
    from llmhrc.planner.backends.embedded import ENV_LORA, shipped_adapter

    monkeypatch.delenv(ENV_LORA, raising=False)
    monkeypatch.setenv("LLMHRC_CONFIG", str(tmp_path / "absent.toml"))
    assert EmbeddedConfig(lora="none").lora_path() is None
    with pytest.raises(LLMUnavailableError, match=r"adapter .*missing\.gguf does not exist"):
        EmbeddedConfig(lora=tmp_path / "missing.gguf").lora_path()
    own = tmp_path / "own.gguf"
    own.write_bytes(b"GGUF")
    assert EmbeddedConfig(gguf=own).lora_path() is None  # the shipped adapter fits the packaged model only
    monkeypatch.setenv(ENV_LORA, str(own))
    assert EmbeddedConfig().lora_path() == own
    monkeypatch.delenv(ENV_LORA)
    default = EmbeddedConfig().lora_path()
    assert default == (shipped_adapter() if shipped_adapter().is_file() else None)


def test_any_adapter_gets_the_zero_shot_prompts_it_was_trained_on_and_no_adapter_gets_examples(tmp_path, monkeypatch):
    from llmhrc.planner.backends import EmbeddedBackend
    from llmhrc.planner.backends.embedded import ENV_LORA
    from llmhrc.planner.defaults import SHOTS_WITHOUT_ADAPTER, default_shots

    monkeypatch.delenv(ENV_LORA, raising=False)
    monkeypatch.setenv("LLMHRC_CONFIG", str(tmp_path / "absent.toml"))
    retrained = tmp_path / "retrained.gguf"  # `llmhrc planner train --gguf-out` writes one like it
    retrained.write_bytes(b"GGUF")
    assert default_shots(EmbeddedBackend(EmbeddedConfig(lora=retrained))) == 0  # nothing started
    assert default_shots(EmbeddedBackend(EmbeddedConfig(lora=retrained)), mode="skills") == SHOTS_WITHOUT_ADAPTER
    assert default_shots(EmbeddedBackend(EmbeddedConfig(lora="none"))) == SHOTS_WITHOUT_ADAPTER


def test_a_killed_llmhrc_leaves_no_server_behind(tmp_path):
    import contextlib
    import os
    import signal
    import subprocess
    import sys
    import time

    script = (
        "import signal, time\n"
        "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})  # as some threads have it\n"
        "from llmhrc.planner.backends import EmbeddedBackend, EmbeddedConfig\n"
        "b = EmbeddedBackend(EmbeddedConfig(threads=1)).start()\n"
        "print(b.server._proc.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    server = 0
    try:
        server = int(parent.stdout.readline())
        with open(f"/proc/{server}/status") as f:
            blocked = int(next(line for line in f if line.startswith("SigBlk:")).split()[1], 16)
        assert not blocked & (1 << (signal.SIGTERM - 1))  # so that stop()'s SIGTERM ends it
        parent.send_signal(signal.SIGKILL)  # no close, no atexit: the process is gone at once
        parent.wait(10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            try:
                os.kill(server, 0)
            except ProcessLookupError:
                break
            with open(f"/proc/{server}/stat") as f:  # a zombie has ended too (init reaps it)
                if f.read().split(") ")[-1].startswith("Z"):
                    break
            time.sleep(0.2)
        else:
            pytest.fail("llama-server outlived the process that started it")
    finally:
        parent.kill()
        if server:
            with contextlib.suppress(ProcessLookupError):
                os.kill(server, signal.SIGKILL)  # whatever failed, no server is left behind
