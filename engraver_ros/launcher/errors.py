"""What a bringup raises: the run failed, or a stop signal ended it."""

from __future__ import annotations

__all__ = ['BringupError', 'BringupInterrupted']


class BringupError(RuntimeError):
    """A node failed to start or died, or the run did not complete."""


class BringupInterrupted(BringupError):
    """bringup stopped the graph on SIGINT or SIGTERM (the message says where the bag is).

    Attributes:
        signum: The signal received.
        exit_code: 128 + signum, as a shell reports a process ended by it (130, 143).
    """

    def __init__(self, signum: int, message: str) -> None:
        super().__init__(message)
        self.signum = signum
        self.exit_code = 128 + signum
