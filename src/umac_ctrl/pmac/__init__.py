"""Talking to a Turbo PMAC2: wire codec, transports, typed commands and the guard, programs.

The public surface used by the rest of umac_ctrl::

    t = open_transport("udp://10.0.0.5:1025", timeout_s=0.02, retries=1)
    pmac = Pmac(t)
    pmac.identify(); pmac.command(commands.positions([1, 2]))
    xch = CycleExchange(motors, heartbeat_var, echo_var)
    for cmd in xch.setup_commands(): pmac.command(cmd)   # once, before the first cycle
    reading = pmac.exchange(xch, outputs_pct, k)         # .amp_enabled False: killed
"""

from umac_ctrl.pmac import commands
from umac_ctrl.pmac.codec import Framing, Reply
from umac_ctrl.pmac.device import (
    DownloadError,
    DownloadSummary,
    Identity,
    Pmac,
    VerifyError,
)
from umac_ctrl.pmac.errors import (
    GuardError,
    PmacBusy,
    PmacCommError,
    PmacError,
    PmacProtocolError,
    PmacTimeout,
    TransportUrlError,
)
from umac_ctrl.pmac.exchange import CycleExchange, CycleReading
from umac_ctrl.pmac.programs import ProgramError, watchdog_defines
from umac_ctrl.pmac.transport import Counters, Transport
from umac_ctrl.pmac.urls import open_transport

__all__ = [
    "Counters",
    "CycleExchange",
    "CycleReading",
    "DownloadError",
    "DownloadSummary",
    "Framing",
    "GuardError",
    "Identity",
    "Pmac",
    "PmacBusy",
    "PmacCommError",
    "PmacError",
    "PmacProtocolError",
    "PmacTimeout",
    "ProgramError",
    "Reply",
    "Transport",
    "TransportUrlError",
    "VerifyError",
    "commands",
    "open_transport",
    "watchdog_defines",
]
