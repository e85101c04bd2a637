"""Transport URLs and the table of transports: ``tcp://host:port``, ``udp://host:port``,
``serial:///dev/X?baud=38400``, ``sim://``. Back-ends are imported only when their scheme is
used (``TRANSPORTS`` names their modules)."""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING
from urllib.parse import parse_qs, urlsplit

from umac_ctrl.pmac.errors import TransportUrlError

if TYPE_CHECKING:
    from umac_ctrl.pmac.sim import SimPeer
    from umac_ctrl.pmac.transport import Transport

#: Turbo PMAC baud rates selectable through I54 (0..15); 38400 is the common setting.
SERIAL_BAUDS = (600, 900, 1200, 1800, 2400, 3600, 4800, 7200, 9600, 14400, 19200, 28800,
                38400, 57600, 76800, 115200)
DEFAULT_BAUD = 38400
_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]")


@dataclass(frozen=True)
class Endpoint:
    """A parsed transport URL: host/port for tcp and udp, device/baud for serial."""

    scheme: str
    host: str | None = None
    port: int | None = None
    device: str | None = None
    baud: int | None = None


def _host_port(scheme: str, url: str, rest: str) -> Endpoint:
    host, sep, port = rest.rpartition(":")
    if not sep or not _HOST.fullmatch(host):
        raise TransportUrlError(f"{scheme}://host:port", url)
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise TransportUrlError(f"{scheme}://host:port with a port in 0..65535", url)
    return Endpoint(scheme, host=host.strip("[]"), port=int(port))


def _serial_device(scheme: str, url: str, rest: str) -> Endpoint:
    parts = urlsplit(url)
    if parts.netloc or not parts.path.startswith("/") or parts.path == "/" or parts.fragment:
        raise TransportUrlError("serial:///dev/ttyX?baud=N (an absolute device path)", url)
    query = parse_qs(parts.query, keep_blank_values=True)
    if set(query) - {"baud"} or len(query.get("baud", [""])) != 1:
        raise TransportUrlError("serial:///dev/ttyX?baud=N (baud is the only option)", url)
    baud_text = query.get("baud", [str(DEFAULT_BAUD)])[0]
    if not baud_text.isdigit() or int(baud_text) not in SERIAL_BAUDS:
        raise TransportUrlError(
            "a baud rate the PMAC supports (I54: 9600, 19200, 38400, 57600, 115200, …)", url)
    return Endpoint(scheme, device=parts.path, baud=int(baud_text))


def _nothing(scheme: str, url: str, rest: str) -> Endpoint:
    if rest:
        raise TransportUrlError(f"{scheme}:// with nothing after it", url)
    return Endpoint(scheme)


def _real_port(endpoint: Endpoint, url: str) -> Endpoint:
    if endpoint.port == 0:
        raise TransportUrlError("a real port (0 is a placeholder for the emulator's own port)",
                                url)
    return endpoint


@dataclass(frozen=True)
class Scheme:
    """One transport: its URL form and parser, the class that speaks it (imported only when
    the scheme is used), how that class is built from an Endpoint, and which endpoint of the
    emulator process `dry-run` opens for it (None: dry-run cannot use it)."""

    url_form: str
    parse: Callable[[str, str, str], Endpoint]  # (scheme, url, text after "://")
    module: str
    cls: str
    build: Callable[..., Transport]  # (cls, endpoint, url, sim_peer, timeout_s=, retries=)
    emulator_endpoint: str | None


#: Every transport, by URL scheme: a new transport is its module plus one line here.
TRANSPORTS: dict[str, Scheme] = {
    "tcp": Scheme("tcp://host:port", _host_port, "umac_ctrl.pmac.tcp", "TcpTransport",
                  lambda cls, ep, url, peer, **kw: cls(ep.host, _real_port(ep, url).port, **kw),
                  "tcp"),
    "udp": Scheme("udp://host:port", _host_port, "umac_ctrl.pmac.udp", "UdpTransport",
                  lambda cls, ep, url, peer, **kw: cls(ep.host, _real_port(ep, url).port, **kw),
                  "udp"),
    "serial": Scheme("serial:///dev/ttyX?baud=N", _serial_device, "umac_ctrl.pmac.serial_link",
                     "SerialTransport",
                     lambda cls, ep, url, peer, **kw: cls(ep.device, ep.baud, **kw), "pty"),
    "sim": Scheme("sim://", _nothing, "umac_ctrl.pmac.sim", "SimTransport",
                  lambda cls, ep, url, peer, **kw: cls(_sim_peer(peer, url), **kw), None),
}
SCHEMES = tuple(TRANSPORTS)
_FORMS = [s.url_form for s in TRANSPORTS.values()]
URL_FORMS = ", ".join(_FORMS[:-1]) + " or " + _FORMS[-1]


def _sim_peer(peer: SimPeer | None, url: str) -> SimPeer:
    if peer is None:
        raise TransportUrlError("sim:// with an in-process peer (the emulator)", url)
    return peer


def parse_url(url: str) -> Endpoint:
    """Parse a transport URL (port 0 is accepted: it is the emulator's placeholder).

    Raises TransportUrlError whose ``expected`` says what the URL should look like.
    """
    if not isinstance(url, str) or "://" not in url:
        raise TransportUrlError(URL_FORMS, url)
    scheme, rest = url.split("://", 1)
    if scheme not in TRANSPORTS:
        raise TransportUrlError(URL_FORMS, url)
    return TRANSPORTS[scheme].parse(scheme, url, rest)


def open_transport(url: str, *, timeout_s: float, retries: int = 0,
                   sim_peer: SimPeer | None = None) -> Transport:
    """Open the transport named by ``url``. Bad URLs raise TransportUrlError (a UsageError);
    a controller that cannot be reached raises PmacCommError."""
    endpoint = parse_url(url)
    scheme = TRANSPORTS[endpoint.scheme]
    cls = getattr(importlib.import_module(scheme.module), scheme.cls)
    return scheme.build(cls, endpoint, url, sim_peer, timeout_s=timeout_s, retries=retries)
