"""Exceptions of the PMAC client.

``PmacCommError`` is the base of everything that goes wrong while talking to a controller, so the
loop can count communication failures with one ``except``. ``GuardError`` is separate: a refused
command never reached the wire.
"""

from __future__ import annotations

from umac_ctrl.errors import UsageError
from umac_ctrl.pmac.wire import ERROR_MEANINGS


class PmacCommError(Exception):
    """Base of every communication failure."""


class PmacTimeout(PmacCommError):
    """No complete reply within the request's timeout."""


class PmacProtocolError(PmacCommError):
    """Garbage or broken framing in a reply (bytes that docs/PMAC.md does not allow)."""


class PmacBusy(PmacCommError):
    """The controller answered NUL: busy, or the connection behind it is lost."""


class PmacError(PmacCommError):
    """The controller refused a command with ``<BEL>ERRnnn``."""

    def __init__(self, code: int, command: str) -> None:
        self.code = code
        self.meaning = ERROR_MEANINGS.get(code, "unknown error code")
        self.command = command
        super().__init__(f"ERR{code:03d} ({self.meaning}) in reply to {command!r}")


class GuardError(ValueError):
    """The command guard refused to build or send a command; nothing was sent."""


class TransportUrlError(UsageError, ValueError):
    """A transport URL that cannot be opened as written (bad scheme, host, port or option)."""

    def __init__(self, expected: str, url: object) -> None:
        self.expected = expected
        self.url = url
        super().__init__(f"transport URL: expected {expected}, got {url!r}")
