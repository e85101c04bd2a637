"""Where a live Foxglove stream is served: ``[HOST:]PORT`` parsing and the SDK check.

Kept apart from ``live`` so that the config and the loop process never import the Foxglove
SDK (it starts threads of its own): only the writer process and ``log serve`` do.
"""

from __future__ import annotations

import importlib.util
import ipaddress
from typing import NamedTuple

from umac_ctrl.errors import UsageError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
EXPECTED = "[HOST:]PORT with PORT in 0..65535 (0: any free port)"
INSTALL_HINT = ("live streaming (--live, logging.live) needs the Foxglove SDK: "
                "pip install '.[live]' (the foxglove-sdk package)")


class LiveAddress(NamedTuple):
    """A host and TCP port to serve the Foxglove WebSocket protocol on."""

    host: str
    port: int

    @property
    def loopback(self) -> bool:
        """True if only this machine can connect (a 127.0.0.0/8 or ::1 address, localhost)."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:  # a host name other than localhost may resolve anywhere
            return False

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


DEFAULT = LiveAddress(DEFAULT_HOST, DEFAULT_PORT)


def _port(text: str) -> int:
    if not text.isdigit() or not 0 <= int(text) <= 65535:
        raise ValueError(text)
    return int(text)


def parse_live(value: object) -> LiveAddress:
    """``value`` (``True``, a port number, ``"PORT"``, ``"HOST:PORT"`` or ``"[V6]:PORT"``) as
    an address; the host defaults to loopback. Raises ValueError naming ``EXPECTED``."""
    try:
        if value is True:
            return DEFAULT
        if isinstance(value, int) and not isinstance(value, bool):
            return LiveAddress(DEFAULT_HOST, _port(str(value)))
        if not isinstance(value, str) or not value or not value.isprintable() or " " in value:
            raise ValueError(value)
        host, sep, port = value.rpartition(":")
        if not sep:
            return LiveAddress(DEFAULT_HOST, _port(value))
        if host.startswith("[") and host.endswith("]"):
            host = host[1:-1]
        elif ":" in host:
            raise ValueError(value)  # an IPv6 host needs brackets
        if not host:
            raise ValueError(value)
        return LiveAddress(host, _port(port))
    except ValueError:
        raise ValueError(f"expected {EXPECTED}, got {value!r}") from None


def sdk_available() -> bool:
    """True if the Foxglove SDK is installed (looked up without importing it)."""
    return importlib.util.find_spec("foxglove") is not None


def require_sdk() -> None:
    """Raise the one-line UsageError that says how to install the SDK, if it is missing."""
    if not sdk_available():
        raise UsageError(INSTALL_HINT)
