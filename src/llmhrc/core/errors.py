"""Errors that name what went wrong and what to do about it."""


class LlmhrcError(Exception):
    """Base class of every error llmhrc raises on purpose."""


class UnknownObjectError(LlmhrcError, KeyError):
    """A command or motion call named an object the scene does not contain."""

    def __init__(self, name: str, known: list[str], hint: str | None = None) -> None:
        self.name = name
        self.known = sorted(known)
        hint = hint or "use one of these names (suffixes _above and _inside are allowed) or 'init'"
        super().__init__(f"unknown object {name!r}: the scene has {', '.join(self.known) or 'no objects'}; {hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class InvalidArgumentError(LlmhrcError, ValueError):
    """A motion function got an argument it cannot use."""


class RenderingUnavailableError(LlmhrcError, RuntimeError):
    """No headless OpenGL backend could be started."""
