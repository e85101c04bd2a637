"""Stepped full-stack runs: the emulator in-process behind ``sim://``, on a virtual clock.

Every request goes through the real client, codec and emulator interpreter; only the socket
and the wall clock are gone. The emulator runs exactly as far as the virtual clock moves —
the loop's sleeps and its waits for replies alike — so a run is deterministic (bit-for-bit for
one seed) and as fast as the CPU. The link applies the emulator's fault injector
(``hil_sim.faults``) to the replies, with its delays in virtual time: a reply delayed beyond
the transport timeout is a timeout, at the timeout, as over a socket.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from umac_ctrl.pmac.sim import Delivery
from umac_ctrl.runtime.clock import VirtualClock
from umac_ctrl.runtime.service import RunResult
from umac_ctrl.runtime.session import run_session
from umac_ctrl.trajectory import trajectory_from_config

if TYPE_CHECKING:
    from hil_sim.faults import FaultConfig
    from umac_ctrl.config import Config


def make_emulator(cfg: Config):
    """An emulator in stepped mode for ``cfg``, its plant at q_d(0) + initial_error, q̇_d(0)
    (hil_sim is imported only when needed)."""
    from hil_sim.emulator import Emulator

    q_ref, dq_ref, _ = trajectory_from_config(cfg).sample(0.0)
    q0 = q_ref + np.asarray(cfg.trajectory.initial_error, dtype=float)
    return Emulator(cfg.machine, cfg.plant, realtime=False, seed=cfg.plant.seed,
                    q0=q0.tolist(), dq0=dq_ref.tolist())


class SteppedLink:
    """The wire between ``sim://`` and an in-process emulator, on one virtual clock.

    ``emulator`` needs ``handle_request(packet)``, ``advance(seconds)`` and ``get_var``.
    ``faults`` (a ``hil_sim.faults.FaultConfig``, all off by default) may be changed while the
    run goes on; its decisions come from ``random.Random(seed)``. Setting ``gone`` is the
    emulator process dying: nothing answers any more and its clock stops (no watchdog PLC
    scans either). ``heartbeat_var`` is the P-variable :meth:`at_cycle` reads the loop's cycle
    from.
    """

    def __init__(self, emulator: Any, faults: FaultConfig | None = None, seed: int = 0,
                 heartbeat_var: int = 1000) -> None:
        from hil_sim.faults import FaultConfig, FaultInjector

        self.emulator = emulator
        self.faults = faults if faults is not None else FaultConfig()
        self.injector = FaultInjector(self.faults, random.Random(seed))
        self.clock = VirtualClock(on_advance=self._run_emulator)
        self.gone = False
        self.heartbeat_var = heartbeat_var
        self._state: dict[str, Any] = {}  # the injector's per-link memory (previous reply)
        self._due: list[tuple[int, Callable[[SteppedLink], None]]] = []

    def at_cycle(self, cycle: int, action: Callable[[SteppedLink], None]) -> None:
        """Call ``action(link)`` once, before the first request after the loop wrote heartbeat
        ``cycle`` (so the first cycle it can affect is ``cycle + 1``)."""
        self._due.append((cycle, action))

    def heartbeat(self) -> int:
        """The last heartbeat (= loop cycle) the emulator received."""
        return int(self.emulator.get_var("P", self.heartbeat_var))

    def _run_emulator(self, delta_ns: int) -> None:
        # The emulator carries the fraction of a servo tick from one move of the clock to the
        # next, so its time follows the clock's.
        if not self.gone:
            self.emulator.advance(delta_ns * 1e-9)

    def now(self) -> float:
        return self.clock.now_ns() * 1e-9

    def wait_until(self, t: float) -> None:
        self.clock.sleep_until(round(t * 1e9))

    def send(self, packet: bytes) -> list[Delivery]:
        """The emulator executes ``packet`` now; its reply's fate is the injector's."""
        if self._due and not self.gone:
            k = self.heartbeat()
            for item in [d for d in self._due if d[0] <= k]:
                self._due.remove(item)
                item[1](self)
        if self.gone:
            return []
        if self.faults.close_after:
            raise ValueError("close_after needs a connection; the in-process link has none "
                             "(the TCP close is tested over a real socket)")
        out = self.injector.apply(self.emulator.handle_request(packet), self._state)
        at = self.now() + out.delay_s
        return [Delivery(at, p) for p in out.packets if p]


def stepped_run(cfg: Config, *, emulator=None, link: SteppedLink | None = None,
                duration: float | None = None, log_path: Path | None = None,
                expect_emulator: bool = True,
                on_stats: Callable[[dict], None] | None = None) -> RunResult:
    """Run ``cfg``'s controller in virtual time over ``link`` (by default a fault-free link to
    ``emulator``, by default a fresh one).

    ``on_stats`` is called once a (virtual) second from inside the loop, as in a real run.
    """
    if link is None:
        link = SteppedLink(emulator if emulator is not None else make_emulator(cfg),
                           heartbeat_var=cfg.safety.heartbeat_var)
    return run_session(cfg, "sim://", expect_emulator=expect_emulator, clock=link.clock,
                       duration=duration, log_path=log_path, sim_peer=link, realtime=False,
                       on_stats=on_stats)
