"""Transport URLs: ``tcp://host:port``, ``udp://host:port``, ``serial:///dev/X?baud=38400``,
``sim://``. Back-ends are imported only when their scheme is used."""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit

from umac_ctrl.pmac.errors import TransportUrlError
from umac_ctrl.pmac.sim import SimPeer, SimTransport
from umac_ctrl.pmac.transport import Transport
from umac_ctrl.pmac.wire import DEFAULT_PORT

DEFAULT_BAUD = 38400
SCHEMES = ("tcp", "udp", "serial", "sim")


def _host_port(url: str, parts) -> tuple[str, int]:
    try:
        port = parts.port
    except ValueError:
        raise TransportUrlError(f"{url}: bad port") from None
    if not parts.hostname:
        raise TransportUrlError(f"{url}: no host (expected {parts.scheme}://HOST:PORT)")
    if port == 0:
        raise TransportUrlError(f"{url}: port 0 is a placeholder for the emulator's own port")
    return parts.hostname, DEFAULT_PORT if port is None else port


def _baud(url: str, query: str) -> int:
    options = parse_qs(query, keep_blank_values=True)
    unknown = set(options) - {"baud"}
    if unknown:
        raise TransportUrlError(f"{url}: unknown option(s) {', '.join(sorted(unknown))}")
    values = options.get("baud", [str(DEFAULT_BAUD)])
    try:
        baud = int(values[-1])
    except ValueError:
        raise TransportUrlError(f"{url}: baud must be an integer, got {values[-1]!r}") from None
    if baud <= 0:
        raise TransportUrlError(f"{url}: baud must be > 0")
    return baud


def open_transport(url: str, *, timeout_s: float, retries: int = 0,
                   sim_peer: SimPeer | None = None) -> Transport:
    """Open the transport named by ``url``. Bad URLs raise TransportUrlError (a UsageError);
    a controller that cannot be reached raises PmacCommError."""
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme not in SCHEMES:
        schemes = ", ".join(f"{s}://" for s in SCHEMES)
        raise TransportUrlError(f"{url}: scheme must be one of {schemes}")
    if scheme == "sim":
        if sim_peer is None:
            raise TransportUrlError(f"{url}: sim:// needs an in-process peer (the emulator)")
        return SimTransport(sim_peer, timeout_s=timeout_s, retries=retries)
    if scheme == "serial":
        if not parts.path:
            raise TransportUrlError(f"{url}: no device (expected serial:///dev/ttyX?baud=38400)")
        baud = _baud(url, parts.query)
        from umac_ctrl.pmac.serial_link import SerialTransport

        return SerialTransport(parts.path, baud, timeout_s=timeout_s, retries=retries)
    host, port = _host_port(url, parts)
    if parts.query or parts.path not in ("", "/"):
        raise TransportUrlError(f"{url}: {scheme}:// takes only HOST:PORT")
    if scheme == "tcp":
        from umac_ctrl.pmac.tcp import TcpTransport

        return TcpTransport(host, port, timeout_s=timeout_s, retries=retries)
    from umac_ctrl.pmac.udp import UdpTransport

    return UdpTransport(host, port, timeout_s=timeout_s, retries=retries)
