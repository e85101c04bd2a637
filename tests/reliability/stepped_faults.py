"""Faults and host loss in virtual time: the stepped full stack (runtime.stepped) with the
emulator's fault injector on its link, a fault applied at a given heartbeat.

The loop, the client, the codec, the emulator and the watchdog PLC are the real ones; the
socket and the wall clock are not there, so a cell is exact and repeatable: the same seed
gives the same cycles, the same stop reason and the same log.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from umac_ctrl.config import default_config_path, load_config, override
from umac_ctrl.logs.reader import RunLog, read_log
from umac_ctrl.pmac.sim import Delivery
from umac_ctrl.runtime.service import RunResult
from umac_ctrl.runtime.stepped import SteppedLink, make_emulator, stepped_run

CFG = load_config(default_config_path())
Inject = Callable[[SteppedLink], None]


class FaultAtCycle(SteppedLink):
    """A link whose fault is applied once the loop has written heartbeat ``after`` (cycle
    ``after`` done): the first cycle it can affect, ``inject_cycle``, is ``after + 1``. With
    ``watch``, the emulator's all-killed flag is recorded after every request from then on."""

    def __init__(self, cfg, inject: Inject, after: int, *, watch: bool = False) -> None:
        super().__init__(make_emulator(cfg), seed=cfg.plant.seed,
                         heartbeat_var=cfg.safety.heartbeat_var)
        self.watch = watch
        self.inject_cycle: int | None = None
        self.states: list[tuple[int, bool]] = []  # (heartbeat, all motors killed)

        def start(link: SteppedLink) -> None:
            self.inject_cycle = link.heartbeat() + 1
            inject(link)

        self.at_cycle(after, start)

    def send(self, packet: bytes) -> list[Delivery]:
        replies = super().send(packet)
        if self.watch and self.inject_cycle is not None and not self.gone:
            self.states.append((self.heartbeat(), all_killed(self.emulator)))
        return replies


def all_killed(emu) -> bool:
    """Every wired motor killed (the emulator's own flag)."""
    return emu.snapshot()["all_killed"]


@dataclass
class VirtualOutcome:
    """What one faulted stepped run did."""

    result: RunResult
    log: RunLog
    link: FaultAtCycle
    motors_killed: bool
    states: list[tuple[int, bool]] = field(default_factory=list)

    @property
    def cycles_to_stop(self) -> int:
        """Logged cycles from the first faulted one to the last of the run."""
        return int((self.log.state["cycle"] >= self.link.inject_cycle).sum())

    @property
    def failures_after_injection(self) -> int:
        cycles = self.log.state["cycle"]
        return int(self.log.loop["comm_fail"][cycles >= self.link.inject_cycle].sum())


def faulted_run(cfg, tmp_path: Path, inject: Inject, after: int, duration: float,
                *, watch: bool = False) -> VirtualOutcome:
    """A stepped run of ``duration`` virtual seconds with ``inject`` applied after cycle
    ``after``."""
    link = FaultAtCycle(cfg, inject, after, watch=watch)
    log_path = tmp_path / "run.mcap"
    result = stepped_run(cfg, link=link, duration=duration, log_path=log_path)
    assert link.inject_cycle is not None, f"the run ended before the fault: {result.stop_reason}"
    return VirtualOutcome(result, read_log(log_path), link, all_killed(link.emulator),
                          link.states)


# ---------------------------------------------------------------------------------------------
# The faults, applied to the link


def set_faults(**knobs) -> Inject:
    return lambda link: link.faults.update(knobs)


def emulator_gone(link: SteppedLink) -> None:
    link.gone = True


PLC_KILL = ["OPEN PLC 9 CLEAR", "CMD^K", "DISABLE PLC 9", "CLOSE", "ENABLE PLC 9"]


def plc_kill(link: SteppedLink) -> None:
    """A PLC on the controller kills every motor on its own (CMD^K), once."""
    replies = link.emulator.commands(PLC_KILL)
    assert len(replies) == len(PLC_KILL) and all(r == b"\x06" for r in replies), replies


# ---------------------------------------------------------------------------------------------
# Host loss


class HostDiesAt(SteppedLink):
    """The host dies ``phase`` of a loop period after it wrote heartbeat ``cycle``: from then
    on nothing it sends reaches the emulator, and the emulator's time stops following the
    host's clock (the test runs it on by itself). ``heartbeat_time`` is the emulator time at
    which the last heartbeat, ``last_heartbeat``, was written."""

    def __init__(self, cfg, cycle: int, phase: float) -> None:
        super().__init__(make_emulator(cfg), seed=cfg.plant.seed,
                         heartbeat_var=cfg.safety.heartbeat_var)
        self.cycle, self.phase = cycle, phase
        self.period_ns = round(1e9 / cfg.loop.rate_hz)
        self.death_ns: int | None = None
        self.last_heartbeat: int | None = None
        self.heartbeat_time: float | None = None

    @property
    def dead(self) -> bool:
        return self.death_ns is not None and self.clock.now_ns() >= self.death_ns

    def send(self, packet: bytes) -> list[Delivery]:
        if self.dead:
            return []
        replies = super().send(packet)
        heartbeat = self.heartbeat()
        if heartbeat != self.last_heartbeat:
            self.last_heartbeat, self.heartbeat_time = heartbeat, self.emulator.time
            if heartbeat == self.cycle:
                self.death_ns = self.clock.now_ns() + round(self.phase * self.period_ns)
        return replies

    def _run_emulator(self, delta_ns: int) -> None:
        if self.death_ns is not None:  # run it only up to the moment of death
            now = self.clock.now_ns()  # the clock has already moved by delta_ns
            delta_ns = max(0, min(now, self.death_ns) - (now - delta_ns))
        if delta_ns:
            super()._run_emulator(delta_ns)


def host_dies(cfg, cycle: int, phase: float) -> HostDiesAt:
    """A stepped run whose host dies as :class:`HostDiesAt` says; the link after the run."""
    link = HostDiesAt(cfg, cycle, phase)
    # Without a log: what is asserted is the emulator's side (and no writer process to start).
    result = stepped_run(override(cfg, "logging.enabled", False), link=link,
                         duration=2 * cycle / cfg.loop.rate_hz)
    assert link.death_ns is not None, result.stop_reason
    # What the host did after its death reached nothing: its stop path's kills were lost.
    assert result.stop_reason.endswith("relying on the watchdog PLC"), result.stop_reason
    return link
