"""Settings: CLI flags first, then environment variables, then ``~/.config/llmhrc/config.toml``.

The file is optional; ``LLMHRC_CONFIG`` points at another one. Example::

    [llm]
    base_url = "http://127.0.0.1:11434/v1"
    model = "llama3.1"
    api_key = "..."
    timeout_s = 120
"""

from __future__ import annotations

import os
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from llmhrc.core.errors import LlmhrcError


class ConfigError(LlmhrcError):
    """The configuration file cannot be read."""


def config_path() -> Path:
    env = os.environ.get("LLMHRC_CONFIG")
    return Path(env).expanduser() if env else Path.home() / ".config" / "llmhrc" / "config.toml"


@cache
def _load(path: Path, mtime: float) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"cannot read the configuration {path}: {e}; fix or remove it") from None


def load_config() -> dict[str, Any]:
    """The configuration file's contents; empty when there is none."""
    path = config_path()
    if not path.is_file():
        return {}
    return _load(path, path.stat().st_mtime)


def setting(section: str, key: str, env: str | None = None, flag: Any = None) -> Any:
    """``flag`` if given, else the environment variable ``env``, else ``[section] key`` of the file."""
    if flag is not None:
        return flag
    if env and os.environ.get(env):
        return os.environ[env]
    value = load_config().get(section, {})
    if not isinstance(value, dict):
        raise ConfigError(f"[{section}] in {config_path()} must be a table")
    return value.get(key)
