"""Transport URLs: ``tcp://host:port``, ``udp://host:port``, ``serial:///dev/X?baud=38400``,
``sim://``. Back-ends are imported only when their scheme is used."""

from __future__ import annotations

import re
from dataclasses import dataclass
from urllib.parse import parse_qs, urlsplit

from umac_ctrl.pmac.errors import TransportUrlError
from umac_ctrl.pmac.sim import SimPeer, SimTransport
from umac_ctrl.pmac.transport import Transport

#: Turbo PMAC baud rates selectable through I54 (0..15); 38400 is the common setting.
SERIAL_BAUDS = (600, 900, 1200, 1800, 2400, 3600, 4800, 7200, 9600, 14400, 19200, 28800,
                38400, 57600, 76800, 115200)
DEFAULT_BAUD = 38400
SCHEMES = ("tcp", "udp", "serial", "sim")
URL_FORMS = "tcp://host:port, udp://host:port, serial:///dev/ttyX?baud=N or sim://"
_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]")


@dataclass(frozen=True)
class Endpoint:
    """A parsed transport URL: host/port for tcp and udp, device/baud for serial."""

    scheme: str
    host: str | None = None
    port: int | None = None
    device: str | None = None
    baud: int | None = None


def parse_url(url: str) -> Endpoint:
    """Parse a transport URL (port 0 is accepted: it is the emulator's placeholder).

    Raises TransportUrlError whose ``expected`` says what the URL should look like.
    """
    if not isinstance(url, str) or "://" not in url:
        raise TransportUrlError(URL_FORMS, url)
    scheme, rest = url.split("://", 1)
    if scheme in ("tcp", "udp"):
        host, sep, port = rest.rpartition(":")
        if not sep or not _HOST.fullmatch(host):
            raise TransportUrlError(f"{scheme}://host:port", url)
        if not port.isdigit() or not 0 <= int(port) <= 65535:
            raise TransportUrlError(f"{scheme}://host:port with a port in 0..65535", url)
        return Endpoint(scheme, host=host.strip("[]"), port=int(port))
    if scheme == "serial":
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
    if scheme == "sim":
        if rest:
            raise TransportUrlError("sim:// with nothing after it", url)
        return Endpoint(scheme)
    raise TransportUrlError(URL_FORMS, url)


def open_transport(url: str, *, timeout_s: float, retries: int = 0,
                   sim_peer: SimPeer | None = None) -> Transport:
    """Open the transport named by ``url``. Bad URLs raise TransportUrlError (a UsageError);
    a controller that cannot be reached raises PmacCommError."""
    endpoint = parse_url(url)
    if endpoint.scheme == "sim":
        if sim_peer is None:
            raise TransportUrlError("sim:// with an in-process peer (the emulator)", url)
        return SimTransport(sim_peer, timeout_s=timeout_s, retries=retries)
    if endpoint.scheme == "serial":
        from umac_ctrl.pmac.serial_link import SerialTransport

        return SerialTransport(endpoint.device, endpoint.baud, timeout_s=timeout_s,
                               retries=retries)
    if endpoint.port == 0:
        raise TransportUrlError("a real port (0 is a placeholder for the emulator's own port)",
                                url)
    if endpoint.scheme == "tcp":
        from umac_ctrl.pmac.tcp import TcpTransport

        return TcpTransport(endpoint.host, endpoint.port, timeout_s=timeout_s, retries=retries)
    from umac_ctrl.pmac.udp import UdpTransport

    return UdpTransport(endpoint.host, endpoint.port, timeout_s=timeout_s, retries=retries)
