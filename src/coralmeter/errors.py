"""Errors meant for users: the CLI prints their message on one line and exits with status 2."""


class CoralmeterError(Exception):
    """A problem with the user's input or environment, with a message saying what to do."""


class RefusedCoral(CoralmeterError):
    """A generator backend made a coral that no repair turns into a trustworthy volume."""


class MissingExtraError(CoralmeterError):
    """An optional dependency is not installed."""

    def __init__(self, package: str, extra: str, purpose: str = ""):
        what = f" (needed for {purpose})" if purpose else ""
        super().__init__(f"{package} is not installed{what}: pip install \"coralmeter[{extra}]\"")
