"""The web supervisor: ``create_app(session, token)`` serves the page, the JSON API and the event websocket."""

from llmhrc.ui.app import create_app

__all__ = ["create_app"]
