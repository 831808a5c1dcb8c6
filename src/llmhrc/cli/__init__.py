"""The ``llmhrc`` command: ``main`` builds the app from one module per verb group; ``common`` holds what they share."""

from llmhrc.cli.main import app, main

__all__ = ["app", "main"]
