"""Errors that Veg reports to its users.

Every error a user can cause (a bad connection string, a port in use, an invalid mission
file) is a :class:`VegError`: the CLI prints its message as one line and exits with code 2,
without a traceback. Programming errors stay ordinary exceptions.
"""

from __future__ import annotations


class VegError(ValueError):
    """A user-facing error with a message that names what is wrong and how to fix it."""


class ConnectionStringError(VegError):
    """An unknown or malformed MAVLink connection string."""


class EndpointInUseError(VegError):
    """A local address or port that cannot be bound because it is already in use."""
