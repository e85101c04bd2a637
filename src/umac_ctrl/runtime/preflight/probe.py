"""The whole preflight against an open controller: this PC, the link, the verdict.

Order: identify the controller (reads); time the loop's wake-ups without, then with, the
real-time measures the config asks for, each cycle computing a control cycle; with the
measures still applied, time the read-only line at the same rate; undo the measures.
"""

from __future__ import annotations

import os
import platform
from typing import TYPE_CHECKING

from umac_ctrl.pmac import Pmac
from umac_ctrl.pmac.exchange import CycleExchange
from umac_ctrl.pmac.wire import I10_NUMERATOR
from umac_ctrl.runtime.clock import Clock
from umac_ctrl.runtime.preflight.compute import CycleWork
from umac_ctrl.runtime.preflight.link import (
    identify,
    measure_link,
    read_only_line,
    writes_wire_us,
)
from umac_ctrl.runtime.preflight.obstacles import cpu_model, find_obstacles
from umac_ctrl.runtime.preflight.verdict import Verdict, judge
from umac_ctrl.runtime.preflight.wakeups import measure_wakeups
from umac_ctrl.runtime.realtime import RealtimeOptions, apply_realtime

if TYPE_CHECKING:
    from umac_ctrl.config import Config

# The Turbo PMAC's default servo period, I10 = 3713 (2.259 kHz), when I10 cannot be read.
DEFAULT_SERVO_HZ = I10_NUMERATOR * 1000.0 / 3713


def run_preflight(cfg: Config, pmac: Pmac, clock: Clock, duration_s: float,
                  baud: int | None = None) -> tuple[dict, Verdict]:
    """Measure and judge: the ``--json`` object of ``umac-ctrl preflight`` and the verdict.

    ``baud``: a serial link's, whose wire time for the cycle line's writes (not sent here) is
    added to the round trip. Raises PmacCommError when the controller does not answer who it is.
    """
    info = identify(pmac)
    rate = cfg.loop.rate_hz
    opts = RealtimeOptions.from_config(cfg.loop.realtime)
    findings = find_obstacles(opts)
    work = CycleWork(cfg, info.servo_hz or DEFAULT_SERVO_HZ)
    xch = CycleExchange(work.motors, cfg.safety.heartbeat_var, cfg.safety.heartbeat_echo_var)
    plain = measure_wakeups(rate, clock, duration_s, work)
    setup = apply_realtime(opts)
    try:
        measured = measure_wakeups(rate, clock, duration_s, work) if setup.applied else plain
        link = measure_link(pmac, xch, rate, clock, duration_s, cfg.safety.max_comm_failures)
    finally:
        setup.restore()
    writes_us = writes_wire_us(xch, baud) if baud else 0.0
    verdict = judge(rate, link.rtt_us.percentile(0.99), measured.work_us.percentile(0.99),
                    writes_us=writes_us, gave_up_after=link.worst_run if link.gave_up else 0,
                    missed_fraction=measured.missed / measured.deadlines)
    uname = platform.uname()
    pc = {
        "cpu": cpu_model(), "cores": os.cpu_count(), "usable_cores": len(os.sched_getaffinity(0)),
        "kernel": f"{uname.system} {uname.release}", "python": platform.python_version(),
        "rate_hz": rate, "duration_s": duration_s, "controller": work.controller,
        "without_measures": plain.summary(),
        "with_measures": {**measured.summary(), **setup.report()} if setup.applied else None,
        "compute_us": measured.summary()["compute_us"],
        "findings": [{"name": f.name, "ok": f.ok, "text": f.text} for f in findings],
    }
    link_part = {"identity": info.as_dict(), "target": cfg.transport.target,
                 "command": read_only_line(xch).text,
                 "rate_hz": rate, "duration_s": duration_s, "writes_wire_us": writes_us,
                 **link.summary()}
    return {"pc": pc, "link": link_part, "verdict": verdict.as_dict()}, verdict
