"""The one error of a labelling request, with the HTTP status the page gets."""

from __future__ import annotations


class LabelError(Exception):
    """A labelling request that cannot be done: ``status`` (4xx) and a message for the page."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
