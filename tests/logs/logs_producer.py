"""A stand-alone loop process for the crash tests: logs a closed-loop run paced at 1 kHz.

Usage: python logs_producer.py LOG.mcap. Prints "writer PID" once logging has started and
"t T" whenever a further 0.1 s of cycles is committed. SIGTERM ends the run the way the service
does: the handler raises, and the ``finally`` closes the log with the signal as stop reason.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import numpy as np
from logs_synth import DT, N, fill_and_commit, plant_step, reference, start_logger

from umac_ctrl.control import IdentityModel, make_controller


class Terminated(Exception):
    pass


def _on_term(signum, frame):
    raise Terminated("SIGTERM")


def main() -> int:
    signal.signal(signal.SIGTERM, _on_term)
    ctrl = make_controller("ftstsmc", N, IdentityModel(N), DT)
    logger = start_logger(Path(sys.argv[1]), ctrl, flush_interval_s=0.2)
    print(f"writer {logger.writer_pid}", flush=True)
    q, dq = reference(0.0)[0] + 0.01, np.zeros(N)
    reason = "completed"
    start = time.monotonic()
    try:
        for k in range(600_000):
            # real-time pacing in batches: commit every cycle whose deadline has passed
            while (k + 1) * DT > time.monotonic() - start:
                time.sleep(0.002)
            plant_step(k, q, dq, fill_and_commit(logger, k, ctrl, q, dq))
            if k % 100 == 99:
                print(f"t {k * DT:.3f}", flush=True)
    except Terminated as exc:
        reason = str(exc)
    finally:
        logger.close(reason)
    return 0


if __name__ == "__main__":
    sys.exit(main())
