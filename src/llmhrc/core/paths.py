"""Where llmhrc keeps its data: ``LLMHRC_HOME`` or ``~/.local/share/llmhrc``."""

from __future__ import annotations

import os
from pathlib import Path


def data_home() -> Path:
    env = os.environ.get("LLMHRC_HOME")
    return Path(env).expanduser() if env else Path.home() / ".local" / "share" / "llmhrc"
