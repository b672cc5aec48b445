"""The bag package's one error."""

from __future__ import annotations

__all__ = ['BagError']


class BagError(ValueError):
    """A bag that cannot be written or read (the message names its path)."""
