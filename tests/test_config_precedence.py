"""Every setting: the flag wins, then the environment, then ``config.toml``, then the default."""

from __future__ import annotations

from pathlib import Path

import pytest

from llmhrc.perception.detectors import DEFAULT_WEIGHTS, ENV_WEIGHTS, default_weights
from llmhrc.planner.backends import EmbeddedBackend, OpenAICompatibleBackend, OpenAIConfig, make_backend
from llmhrc.planner.backends.embedded import ENV_GGUF, ENV_LORA, EmbeddedConfig, default_model_path
from llmhrc.planner.backends.openai_compat import ENV_BASE_URL, ENV_MODEL
from llmhrc.skills import dmp_library
from llmhrc.ui.auth import ENV_VAR as ENV_TOKEN
from llmhrc.ui.auth import resolve_token


@pytest.fixture
def config(tmp_path, monkeypatch):
    """A config file under LLMHRC_CONFIG (written by the test) and none of the settings' variables set."""
    for var in (ENV_BASE_URL, ENV_MODEL, ENV_GGUF, ENV_LORA, ENV_WEIGHTS, ENV_TOKEN, dmp_library.ENV_VAR):
        monkeypatch.delenv(var, raising=False)
    path = tmp_path / "config.toml"
    monkeypatch.setenv("LLMHRC_CONFIG", str(path))
    return path


def _gguf(path: Path) -> Path:
    path.write_bytes(b"GGUF" + bytes(12))
    return path


def test_the_llm_server(config, monkeypatch):
    assert isinstance(make_backend(), EmbeddedBackend)  # default: the embedded model
    config.write_text('[llm]\nbase_url = "http://127.0.0.1:9/v1"\nmodel = "file"\n')
    assert OpenAIConfig.from_env().base_url == "http://127.0.0.1:9/v1"
    assert isinstance(make_backend(), OpenAICompatibleBackend)
    monkeypatch.setenv(ENV_BASE_URL, "http://127.0.0.1:8/v1")
    monkeypatch.setenv(ENV_MODEL, "env")
    assert (OpenAIConfig.from_env().base_url, OpenAIConfig.from_env().model) == ("http://127.0.0.1:8/v1", "env")
    flagged = OpenAIConfig.from_env("http://127.0.0.1:7/v1", "flag")
    assert (flagged.base_url, flagged.model) == ("http://127.0.0.1:7/v1", "flag")


def test_the_embedded_model_and_its_adapter(config, monkeypatch, tmp_path):
    assert EmbeddedConfig().model_path() == default_model_path()
    file, env, flag = (_gguf(tmp_path / f"{n}.gguf") for n in ("file", "env", "flag"))
    config.write_text(f'[llm]\ngguf = "{file}"\nlora = "{file}"\n')
    assert EmbeddedConfig().model_path() == file and EmbeddedConfig().lora_path() == file
    monkeypatch.setenv(ENV_GGUF, str(env))
    monkeypatch.setenv(ENV_LORA, str(env))
    assert EmbeddedConfig().model_path() == env and EmbeddedConfig().lora_path() == env
    assert EmbeddedConfig(gguf=flag, lora=flag).model_path() == flag
    assert EmbeddedConfig(gguf=flag, lora=flag).lora_path() == flag
    assert EmbeddedConfig(lora="none").lora_path() is None


def test_the_detector_weights(config, monkeypatch, tmp_path):
    assert default_weights() == DEFAULT_WEIGHTS
    config.write_text(f'[perception]\nweights = "{tmp_path / "file.onnx"}"\n')
    assert default_weights() == tmp_path / "file.onnx"
    monkeypatch.setenv(ENV_WEIGHTS, str(tmp_path / "env.onnx"))
    assert default_weights() == tmp_path / "env.onnx"


def test_the_dmp_library(config, monkeypatch, tmp_path):
    assert dmp_library.default_path().name == dmp_library.DEFAULT_FILE
    config.write_text(f'[dmp]\nlibrary = "{tmp_path / "file.db"}"\n')
    assert dmp_library.default_path() == tmp_path / "file.db"
    monkeypatch.setenv(dmp_library.ENV_VAR, str(tmp_path / "env.db"))
    assert dmp_library.default_path() == tmp_path / "env.db"


def test_the_supervisor_token(config, monkeypatch, tmp_path):
    a, b = resolve_token(), resolve_token()
    assert a != b  # default: a fresh one each start
    config.write_text('[ui]\ntoken = "from-the-file-0123456789"\n')
    assert resolve_token() == "from-the-file-0123456789"
    monkeypatch.setenv(ENV_TOKEN, "from-the-environment-0123")
    assert resolve_token() == "from-the-environment-0123"
    file = tmp_path / "token"
    file.write_text("from-the-token-file-0123\n")
    assert resolve_token(None, file) == "from-the-token-file-0123"
    assert resolve_token("from-the-flag-0123456789") == "from-the-flag-0123456789"
    config.write_text('[ui]\ntoken = "short"\n')
    monkeypatch.delenv(ENV_TOKEN)
    with pytest.raises(ValueError, match=r"\[ui\] token"):
        resolve_token()
