"""The benchmark report: every performance figure the issues set a target for, in one table.

``umac-ctrl bench [--quick] [--only NAME[,NAME…]] [--json]`` (or ``python -m umac_ctrl.bench``)
measures each figure directly with ``time.perf_counter_ns`` through the project's public APIs
and prints one table: figure, target, measured, pass/fail, plus the machine it ran on. A figure
whose prerequisites are missing (a part not installed, a port that cannot be opened) is reported
as ``n/a (reason)``. Exit code 0 when every measured figure meets its target, 1 otherwise (also
when SIGINT or SIGTERM stopped it: the figures measured so far are printed, nothing more runs).

Machines differ 2-3x per Python operation, so the CPU-bound figures are judged against a
calibration measured just before each of them (`calibrate`: a fixed pure-Python workload and a
bare loopback UDP round trip). Micro-benchmarks are reported as a ratio to the workload's time
("cal"), with the target as a ratio; whole-run figures (simulate, Monte Carlo, replay) are
scaled to the reference machine the absolute targets were set on (`REFERENCE_CAL_US`). Real-time
figures (the emulator's clock, the loops) stay absolute: real time is absolute.

Real-time figures (emulator clock, loop) start ``umac-ctrl emulator`` as a separate process on
free loopback ports, exactly as ``dry-run`` does.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import select
import signal
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from umac_ctrl.errors import UsageError

if TYPE_CHECKING:
    from umac_ctrl.config import Config

N_JOINTS = 6
MOTORS = [1, 2, 3, 4, 5, 6]


class Unavailable(Exception):
    """A figure's prerequisite is missing; the reason is printed as ``n/a (reason)``."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: the bench stops at once (not an ``Exception``, so that no
    figure's error handling turns it into an n/a row)."""

    def __init__(self, signame: str) -> None:
        super().__init__(signame)
        self.signame = signame


@dataclass(frozen=True)
class Result:
    """One row of the table. ``value`` is None when the figure could not be measured."""

    name: str
    title: str
    target: str
    value: float | None
    unit: str
    passed: bool | None
    detail: str = ""

    def measured(self) -> str:
        if self.value is None:
            return f"n/a ({self.detail})"
        text = f"{self.value:.4g} {self.unit}".strip()
        return f"{text} ({self.detail})" if self.detail else text

    def verdict(self) -> str:
        return "-" if self.passed is None else "pass" if self.passed else "FAIL"


@dataclass(frozen=True)
class Measurement:
    """What a figure function returns: the value, whether it meets the target, extra text."""

    value: float
    passed: bool
    detail: str = ""


@dataclass(frozen=True)
class Calibration:
    """This machine's speed, measured in the same run as the figures it scales."""

    python_us: float  # median time of `python_workload`
    rtt_us: float  # median bare loopback UDP round trip of the cycle's bytes

    @property
    def slowdown(self) -> float:
        """How many times slower than the reference machine per Python operation."""
        return self.python_us / REFERENCE_CAL_US


@dataclass(frozen=True)
class Figure:
    """A named measurement with its target; ``run(quick, cal)`` returns a Measurement."""

    name: str
    title: str
    target: str
    unit: str
    run: Callable[[bool, Calibration], Measurement]


# ---------------------------------------------------------------------------------------------
# Timing


def median_us(fn: Callable[[], object], n: int, warmup: int | None = None) -> float:
    """Median wall time of one call of ``fn`` in µs over ``n`` timed calls."""
    return medians_us([fn], n, warmup)[0]


def medians_us(fns: Sequence[Callable[[], object]], n: int,
               warmup: int | None = None) -> list[float]:
    """Median wall time in µs of one call of each of ``fns``, called in turn ``n`` times each
    (after ``warmup`` untimed rounds, default n // 10): interleaved, the calls meet the same
    conditions — the host's speed, where the scheduler has put the threads — so their ratio
    holds even when those change within the measurement."""
    for _ in range(n // 10 if warmup is None else warmup):
        for fn in fns:
            fn()
    clock = time.perf_counter_ns
    times: list[list[int]] = [[] for _ in fns]
    for _ in range(n):
        for fn, fn_times in zip(fns, times, strict=True):
            t0 = clock()
            fn()
            fn_times.append(clock() - t0)
    return [statistics.median(fn_times) / 1000.0 for fn_times in times]


def _config():
    from umac_ctrl.config import default_config_path, load_config

    return load_config(default_config_path())


def _at_most(limit: float) -> Callable[[float], bool]:
    return lambda x: x <= limit


# ---------------------------------------------------------------------------------------------
# Calibration

# The workload's median time on the Intel Xeon VM where the absolute targets were set
# (2026-12-14). That machine is gone; the value is estimated from five micro-benchmarks measured
# there and, on 2026-12-17, on a 2-core AMD EPYC VM in the same run as this workload there
# (29 us): that machine was a median 1.7x slower (control steps 1.6-1.7x, plant derivative 1.8x,
# codec 1.75x, emulator cycle 1.7x), hence 29 / 1.7 = 17 us. A ratio target is the old absolute
# target divided by it: e.g. control step ftstsmc <= 15 us -> <= 0.9 cal.
REFERENCE_CAL_US = 17.0


def python_workload() -> float:
    """A fixed mix of what one control cycle does in the interpreter: float arithmetic, list
    and dict access, a branch, number formatting and parsing (about 30 us on the AMD VM)."""
    acc = 0.0
    xs = [0.001 * i for i in range(48)]
    gains = {"k": 1.5}
    for _ in range(4):
        for x in xs:
            acc = acc * 0.999 + x * x - gains["k"] * 1e-3
            if acc > 1e6:
                acc = 0.0
    text = ",".join(f"{x:.3f}" for x in xs[:24])
    return acc + len(text.split(",")) + float(text[:5])


def bare_udp_round_trip_us(n: int) -> float:
    """Median round trip of the cycle's bytes to an in-process loopback UDP echo peer."""
    from umac_ctrl.pmac.codec import encode_getresponse

    peer = EchoPeer("udp")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bare:
            bare.connect(("127.0.0.1", peer.port))
            packet = encode_getresponse(b"P1000")

            def round_trip() -> None:
                bare.send(packet)
                bare.recv(4096)

            return median_us(round_trip, n)
    finally:
        peer.close()


def calibrate(quick: bool = False) -> Calibration:
    """The calibration, measured now (a fraction of a second)."""
    return Calibration(median_us(python_workload, 500 if quick else 3_000),
                       bare_udp_round_trip_us(200 if quick else 1_000))


def _timed_figure(limit_cal: float, make: Callable[[], Callable[[], object]], n_full: int,
                  n_quick: int) -> Callable[[bool, Calibration], Measurement]:
    """A micro-benchmark: the median cost of one call as a ratio to the calibration workload,
    with an upper limit in those units."""

    def run(quick: bool, cal: Calibration) -> Measurement:
        fn = make()
        value_us = median_us(fn, n_quick if quick else n_full)
        ratio = value_us / cal.python_us
        return Measurement(ratio, ratio <= limit_cal, f"{value_us:.1f} us")

    return run


# ---------------------------------------------------------------------------------------------
# In-process figures


def _controller_step(name: str) -> Callable[[], Callable[[], object]]:
    def make():
        from umac_ctrl.control import IdentityModel, make_controller

        ctrl = make_controller(name, N_JOINTS, IdentityModel(N_JOINTS), 1e-3)
        q = np.linspace(0.2, 0.5, N_JOINTS)
        dq = np.full(N_JOINTS, 0.05)
        q_ref = q + np.linspace(-2e-3, 2e-3, N_JOINTS)
        dq_ref, ddq_ref = np.zeros(N_JOINTS), np.full(N_JOINTS, 0.1)
        return lambda: ctrl.step(0.0, q, dq, q_ref, dq_ref, ddq_ref)

    return make


def _plant_derivative() -> Callable[[], object]:
    from hil_sim.plant import Plant
    from umac_ctrl.mechanism import inverse_kinematics

    cfg = _config()
    plant = Plant(cfg.machine, cfg.plant)
    top = list(inverse_kinematics(0.0725, -0.95, 2.0, cfg.machine.geometry)) * 2
    x = np.array([*top, 0.05, -0.04, 1.5, 0.05, -0.04, 1.4])
    tau = np.array([-380.0, -100.0, 2.0, -380.0, -100.0, 2.0])
    return lambda: plant.derivative(4.5, x, tau)


# The reply to one cycle line (CycleExchange): amplifier bits, positions, velocities, the
# heartbeat echo and the heartbeat read back, which must equal the line's own.
CYCLE_HEARTBEAT = 4242
CYCLE_REPLY = ("1\r" * len(MOTORS)
               + "".join(f"{123456789.125 * m:.3f}\r" for m in MOTORS)
               + "".join(f"{-12.3456 * m:.4f}\r" for m in MOTORS)
               + f"{CYCLE_HEARTBEAT}\r{CYCLE_HEARTBEAT}\r\x06").encode()


def _codec_cycle() -> Callable[[], object]:
    from umac_ctrl.pmac import CycleExchange
    from umac_ctrl.pmac.codec import ReplyAssembler, encode_getresponse

    xch = CycleExchange(MOTORS, 1000, 1001)
    asm = ReplyAssembler()
    pct = np.array([12.5, -3.25, 0.0, 99.9, -100.0, 1e-3])

    def cycle():
        encode_getresponse(xch.encode(pct, CYCLE_HEARTBEAT).encode("ascii"))
        asm.reset(xch.expect_lines)
        asm.feed(CYCLE_REPLY)
        return xch.decode(asm.finish("cycle").lines, CYCLE_HEARTBEAT)

    return cycle


def _emulator_cycle() -> Callable[[], object]:
    from hil_sim.emulator import Emulator
    from umac_ctrl.pmac import CycleExchange
    from umac_ctrl.pmac.codec import encode_getresponse

    cfg = _config()
    emu = Emulator(cfg.machine, cfg.plant, realtime=False)
    emu.command("I3=2 I6=1")
    xch = CycleExchange(MOTORS, cfg.safety.heartbeat_var, cfg.safety.heartbeat_echo_var)
    pct = np.array([1.25, -0.5, 0.0, 1.25, -0.5, 0.0])
    packets = [encode_getresponse(xch.encode(pct, k).encode()) for k in range(1000)]
    k = iter(range(1 << 62))
    return lambda: emu.handle_request(packets[next(k) % 1000])


def _log_handoff(limit_cal: float) -> Callable[[bool, Calibration], Measurement]:
    def run(quick: bool, cal: Calibration) -> Measurement:
        from umac_ctrl.logs import RunLogger

        n = 5_000 if quick else 50_000
        with tempfile.TemporaryDirectory(prefix="umac-bench-") as tmp:
            logger = RunLogger.start(Path(tmp) / "bench.mcap", n_joints=N_JOINTS,
                                     joint_names=[f"j{i}" for i in range(N_JOINTS)],
                                     metadata={}, queue_size=2 * n)
            try:
                logger.row()[:] = np.random.default_rng(0).standard_normal(logger.layout.width)
                value_us = median_us(logger.commit, n)
                dropped = logger.dropped
            finally:
                logger.close("benchmark")
        ratio = value_us / cal.python_us
        return Measurement(ratio, ratio <= limit_cal and dropped == 0,
                           f"{value_us:.2f} us, {dropped} dropped")

    return run


def _simulate_cycle(quick: bool, cal: Calibration) -> Measurement:
    from umac_ctrl.simulation import simulate_run

    cfg = _config()
    rounds = 1 if quick else 3
    walls = []
    for _ in range(rounds):
        t0 = time.perf_counter_ns()
        res = simulate_run(cfg, "iftstsmc")
        walls.append((time.perf_counter_ns() - t0) * 1e-9)
    wall = statistics.median(walls)
    scaled = wall / cal.slowdown
    return Measurement(scaled, scaled <= 2.6 and not res.diverged,
                       f"{wall:.2f} s here, " + ("diverged" if res.diverged
                                                 else f"median of {rounds}"))


def _monte_carlo(quick: bool, cal: Calibration) -> Measurement:
    from umac_ctrl.simulation import simulate_batch, study_parts
    from umac_ctrl.trajectory import trajectory_from_config

    cfg = _config()
    runs = 64
    duration = 2.0 if quick else trajectory_from_config(cfg).duration
    t0 = time.perf_counter_ns()
    res = simulate_batch(cfg, "iftstsmc", runs=runs, duration=duration)
    wall = (time.perf_counter_ns() - t0) * 1e-9
    factor = runs * duration / wall
    scaled = factor * cal.slowdown
    diverged = int(np.count_nonzero(res.diverged))
    return Measurement(scaled, scaled >= 100.0 and diverged == 0,
                       f"{factor:.0f}x here; {runs} runs x {duration:g} s in {wall:.1f} s on "
                       f"{len(study_parts(runs))} processes, {diverged} diverged")


def _replay(quick: bool, cal: Calibration) -> Measurement:
    from umac_ctrl.config import override
    from umac_ctrl.logs.reader import read_log
    from umac_ctrl.logs.replay import replay
    from umac_ctrl.runtime.stepped import stepped_run
    from umac_ctrl.trajectory import trajectory_from_config

    cfg = _config()
    duration = 2.0 if quick else trajectory_from_config(cfg).duration
    with tempfile.TemporaryDirectory(prefix="umac-bench-") as tmp:
        cfg = override(cfg, "logging.dir", tmp)
        path = Path(tmp) / "run.mcap"
        run = stepped_run(cfg, duration=duration, log_path=path)
        if not run.completed:
            raise Unavailable(f"the stepped run to replay did not complete: {run.stop_reason}")
        t0 = time.perf_counter()
        log = read_log(path)
        read_s = time.perf_counter() - t0
        result = replay(log)
    speed = result.duration_s / result.replay_s
    scaled = speed * cal.slowdown
    whole = result.duration_s / (read_s + result.replay_s)
    return Measurement(scaled, scaled >= 50.0 and result.identical,
                       f"{speed:.0f}x here; {result.cycles} cycles {result.method}, "
                       + ("bit-identical" if result.identical else "NOT identical")
                       + f"; with reading the log {whole:.0f}x")


# ---------------------------------------------------------------------------------------------
# Socket figures


class EchoPeer:
    """A loopback peer that answers every request with the fixed cycle reply, so that the
    exchange and a bare socket round trip are compared on the same bytes."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        if kind == "tcp":
            self.sock = socket.create_server(("127.0.0.1", 0))
        else:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self._wake_r, self._wake_w = socket.socketpair()
        self._thread = threading.Thread(target=self._serve, name=f"bench-{kind}-peer")
        self._thread.start()

    def _serve(self) -> None:
        conns: list[socket.socket] = []
        try:
            while True:
                ready, _, _ = select.select([self.sock, self._wake_r, *conns], [], [])
                for s in ready:
                    if s is self._wake_r:
                        return
                    if self.kind == "udp":
                        _, addr = s.recvfrom(4096)
                        s.sendto(CYCLE_REPLY, addr)
                    elif s is self.sock:
                        c, _ = s.accept()
                        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                        conns.append(c)
                    elif s.recv(4096):
                        s.sendall(CYCLE_REPLY)
                    else:
                        conns.remove(s)
                        s.close()
        finally:
            for c in conns:
                c.close()

    def close(self) -> None:
        self._wake_w.send(b"x")
        self._thread.join()
        for s in (self.sock, self._wake_r, self._wake_w):
            s.close()


def exchange_vs_bare(kind: str) -> Callable[[bool, Calibration | None], Measurement]:
    """The cycle exchange over loopback ``kind`` (tcp/udp) against an echo peer, as a ratio to a
    bare socket round trip of the same bytes; the measurement also checks one request a cycle."""
    def run(quick: bool, cal: Calibration | None = None) -> Measurement:
        from umac_ctrl.pmac import CycleExchange, Pmac, open_transport
        from umac_ctrl.pmac.codec import encode_getresponse

        n = 1_000 if quick else 5_000
        peer = EchoPeer(kind)
        try:
            xch = CycleExchange(MOTORS, 1000, 1001)
            pct = np.zeros(N_JOINTS)
            packet = encode_getresponse(xch.encode(pct, CYCLE_HEARTBEAT).encode())
            if kind == "tcp":
                bare = socket.create_connection(("127.0.0.1", peer.port))
                bare.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            else:
                bare = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                bare.connect(("127.0.0.1", peer.port))

            def bare_round_trip() -> None:
                bare.send(packet)
                got = 0
                while got < len(CYCLE_REPLY):
                    got += len(bare.recv(4096))

            try:
                with Pmac(open_transport(f"{kind}://127.0.0.1:{peer.port}",
                                         timeout_s=1.0)) as pmac:
                    before = pmac.transport.counters.requests
                    bare_us, ours_us = medians_us(
                        [bare_round_trip, lambda: pmac.exchange(xch, pct, CYCLE_HEARTBEAT)], n)
                    per_cycle = (pmac.transport.counters.requests - before) / (n + n // 10)
            finally:
                bare.close()
        finally:
            peer.close()
        ratio = ours_us / bare_us
        return Measurement(ratio, ratio <= 2.0 and per_cycle == 1.0,
                           f"exchange {ours_us:.1f} us vs bare {bare_us:.1f} us, "
                           f"{per_cycle:g} requests/cycle")

    return run


def _emulator_process(cfg: Config, *, tcp: bool = False, udp: bool = False):
    from umac_ctrl.runtime.emulator_process import EmulatorProcess, EmulatorStartError, beside_loop

    proc = EmulatorProcess(cfg.source, tcp=tcp, udp=udp, cpu=beside_loop(cfg.loop.realtime))
    try:
        proc.start()
    except EmulatorStartError as exc:
        raise Unavailable(f"emulator did not start: {exc}") from None
    return proc


def _control_request(endpoint: str, req: dict) -> dict:
    host, _, port = endpoint.rpartition(":")
    with socket.create_connection((host, int(port)), timeout=5.0) as c, c.makefile("rb") as f:
        c.sendall(json.dumps(req).encode() + b"\n")
        return json.loads(f.readline())


def _emulator_realtime(quick: bool, cal: Calibration) -> Measurement:
    """The emulator's servo clock while 1000 cycle exchanges per second arrive over UDP."""
    from umac_ctrl.pmac import CycleExchange
    from umac_ctrl.pmac.codec import encode_getresponse

    cfg = _config()
    seconds, rate = (2.0 if quick else 10.0), 1000.0
    xch = CycleExchange(MOTORS, cfg.safety.heartbeat_var, cfg.safety.heartbeat_echo_var)
    pct = np.zeros(N_JOINTS)
    proc = _emulator_process(cfg, udp=True)
    try:
        host, _, port = proc.endpoints["udp"].rpartition(":")
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(0.5)
            s.connect((host, int(port)))
            before = _control_request(proc.endpoints["control"], {"cmd": "state"})
            lost = 0
            t0 = time.monotonic()
            for k in range(int(seconds * rate)):
                pause = t0 + k / rate - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
                s.send(encode_getresponse(xch.encode(pct, k).encode()))
                try:
                    s.recv(2048)
                except TimeoutError:
                    lost += 1
            after = _control_request(proc.endpoints["control"], {"cmd": "state"})
            wall = time.monotonic() - t0
    finally:
        proc.stop()
    ticks = after["ticks"] - before["ticks"]
    missed = after["missed_ticks"] - before["missed_ticks"]
    expected = wall * float(cfg.plant.servo_hz)
    kept = ticks / expected
    return Measurement(100.0 * kept, missed <= 0.001 * expected and kept >= 0.99,
                       f"{ticks} ticks of {expected:.0f}, {missed} skipped, {lost} lost")


def _dry_run(kind: str, seconds: float, logging: bool = True, fifo: bool = False):
    """A real-time run on an emulator process: (the run's result, its loop statistics).

    ``fifo`` asks for SCHED_FIFO for the loop and the emulator (granted to root or with
    CAP_SYS_NICE, as on the prototype PC; the run goes on without it otherwise).
    """
    from umac_ctrl.config import override
    from umac_ctrl.runtime.session import run_session

    with tempfile.TemporaryDirectory(prefix="umac-bench-") as tmp:
        cfg = override(override(_config(), "logging.dir", tmp), "logging.enabled", logging)
        cfg = override(cfg, "loop.realtime.sched_fifo", fifo)
        proc = _emulator_process(cfg, tcp=kind == "tcp", udp=kind == "udp")
        try:
            proc.follow_loop(cfg.loop.realtime)  # refused without privileges: the run says so
            result = run_session(cfg, f"{kind}://{proc.endpoints[kind]}",
                                 expect_emulator=True, duration=seconds)
        finally:
            proc.stop()
    if result.stop_reason.startswith("signal "):  # the session took the signal: stop the bench
        raise Interrupted(result.stop_reason.removeprefix("signal "))
    if not result.loop:
        raise Unavailable(f"the run never reached the loop: {result.stop_reason}")
    return result, result.loop


def _logging_cost(quick: bool, cal: Calibration) -> Measurement:
    # Without real-time priority the miss rate of one run swings by several points on a
    # shared machine, so the runs alternate (off, on, off, on) under SCHED_FIFO if permitted.
    seconds, pairs = (5.0, 1) if quick else (20.0, 2)
    missed: dict[bool, list[float]] = {False: [], True: []}
    fifo = "refused"
    for _ in range(pairs):
        for logging in (False, True):
            result, loop = _dry_run("udp", seconds, logging=logging, fifo=True)
            missed[logging].append(100.0 * loop["missed_fraction"])
            fifo = "refused" if result.realtime.get("refused") else "SCHED_FIFO"
    on, off = statistics.mean(missed[True]), statistics.mean(missed[False])
    return Measurement(on - off, on - off <= 0.1,
                       f"{pairs} pairs of {seconds:g}-s runs, {fifo}: missed {on:.2f} % logging, "
                       f"{off:.2f} % not")


def _loop(kind: str) -> Callable[[bool, Calibration], Measurement]:
    def run(quick: bool, cal: Calibration) -> Measurement:
        result, loop = _dry_run(kind, 5.0 if quick else 20.0)
        missed_pct = 100.0 * loop["missed_fraction"]
        p99 = loop["lateness_us"]["p99"]
        ok = result.completed and missed_pct <= 0.5 and p99 <= 200.0
        detail = (f"missed {missed_pct:.2f} % of {loop['cycles']}, "
                  f"{loop['round_trips_per_cycle']:.3f} round trips/cycle")
        if not result.completed:
            detail += f", {result.stop_reason}"
        return Measurement(p99, ok, detail)

    return run


# ---------------------------------------------------------------------------------------------
# The table

# Ratio targets: the old absolute targets (15, 30, 30, 20, 100, 10 us) / REFERENCE_CAL_US.
FIGURES: tuple[Figure, ...] = (
    Figure("control-ftstsmc", "control step, ftstsmc (6 joints)", "<= 0.9 cal", "cal",
           _timed_figure(0.9, _controller_step("ftstsmc"), 20_000, 2_000)),
    Figure("control-iftstsmc", "control step, iftstsmc (6 joints)", "<= 1.8 cal", "cal",
           _timed_figure(1.8, _controller_step("iftstsmc"), 20_000, 2_000)),
    Figure("plant-derivative", "plant derivative, both sides", "<= 1.8 cal", "cal",
           _timed_figure(1.8, _plant_derivative, 20_000, 2_000)),
    Figure("simulate-cycle", "simulate the 26-s cycle, iftstsmc (reference-machine s)",
           "<= 2.6 s", "s", _simulate_cycle),
    Figure("monte-carlo", "Monte Carlo --runs 64 (reference-machine speed)",
           ">= 100x real time", "x", _monte_carlo),
    Figure("codec", "cycle codec encode+decode", "<= 1.2 cal", "cal",
           _timed_figure(1.2, _codec_cycle, 20_000, 2_000)),
    Figure("exchange-tcp", "TCP exchange / bare round trip", "<= 2x", "x",
           exchange_vs_bare("tcp")),
    Figure("exchange-udp", "UDP exchange / bare round trip", "<= 2x", "x",
           exchange_vs_bare("udp")),
    Figure("emulator-cycle", "emulator cycle processing", "<= 5.9 cal", "cal",
           _timed_figure(5.9, _emulator_cycle, 5_000, 500)),
    Figure("emulator-realtime", "emulator servo 2.2586 kHz under 1000 UDP exchanges/s",
           "keeps up (>= 99 % of ticks, <= 0.1 % skipped)", "% of ticks", _emulator_realtime),
    Figure("log-handoff", "log hand-off (commit)", "<= 0.59 cal", "cal", _log_handoff(0.59)),
    Figure("replay", "replay speed (reference-machine speed)", ">= 50x real time", "x",
           _replay),
    Figure("log-missed", "missed cycles added by logging, 1 kHz UDP dry-run",
           "<= 0.1 points (no added misses)", "points", _logging_cost),
    Figure("loop-udp", "loop at 1 kHz over UDP: p99 lateness", "<= 200 us, missed <= 0.5 %",
           "us", _loop("udp")),
    Figure("loop-tcp", "loop at 1 kHz over TCP: p99 lateness", "<= 200 us, missed <= 0.5 %",
           "us", _loop("tcp")),
)
NAMES = tuple(f.name for f in FIGURES)


def measure(figure: Figure, quick: bool, cal: Calibration | None = None) -> Result:
    """Run one figure (calibrated now unless ``cal`` is given); a missing prerequisite or a
    failure of the measurement itself becomes an n/a row naming the reason, so one broken part
    never hides the other figures. ``Interrupted`` passes through."""
    def row(value, passed, detail):
        return Result(figure.name, figure.title, figure.target, value, figure.unit, passed,
                      detail)

    try:
        m = figure.run(quick, cal if cal is not None else calibrate(quick))
    except Unavailable as exc:
        return row(None, None, str(exc))
    except ImportError as exc:
        return row(None, None, f"{exc.name or exc} is not available")
    except Exception as exc:  # a bench report names the failure instead of dying on it
        return row(None, None, f"{type(exc).__name__}: {exc}")
    return row(m.value, m.passed, m.detail)


def machine() -> dict[str, str]:
    """CPU model, cores, Python, numpy and the date of the measurement."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": str(os.cpu_count()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def table(results: list[Result], host: dict[str, str],
          calibrations: list[Calibration]) -> str:
    """The Markdown table, the calibration line and the machine line."""
    header = ("figure", "target", "measured", "result")
    rows = [(r.title, r.target, r.measured(), r.verdict()) for r in results]
    widths = [max(len(x) for x in col) for col in zip(header, *rows, strict=True)]

    def line(cells) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    out = [line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(r) for r in rows]
    out.append("")
    out.append(calibration_line(calibrations))
    out.append("machine: " + ", ".join(f"{k} {v}" for k, v in host.items()))
    return "\n".join(out)


def calibration_line(calibrations: list[Calibration]) -> str:
    """One line: the calibration's range over the run and what it means."""
    if not calibrations:
        return "calibration: none measured"
    py = sorted(c.python_us for c in calibrations)
    rtt = sorted(c.rtt_us for c in calibrations)

    def span(xs: list[float]) -> str:
        return f"{xs[0]:.1f}" if xs[0] == xs[-1] else f"{xs[0]:.1f}-{xs[-1]:.1f}"

    return (f"calibration: 1 cal = {span(py)} us (python workload; reference machine "
            f"{REFERENCE_CAL_US:g} us, so this one is {py[0] / REFERENCE_CAL_US:.2f}-"
            f"{py[-1] / REFERENCE_CAL_US:.2f}x slower), bare UDP round trip {span(rtt)} us")


def select_figures(only: list[str] | None) -> list[Figure]:
    """The figures named by ``--only`` (comma-separated, repeatable), all by default."""
    if not only:
        return list(FIGURES)
    wanted = [n.strip() for item in only for n in item.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in NAMES]
    if unknown:
        raise UsageError(f"--only: unknown figure(s) {', '.join(unknown)}; "
                         f"known: {', '.join(NAMES)}")
    return [f for f in FIGURES if f.name in wanted]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``umac-ctrl bench``."""
    parser.add_argument("--quick", action="store_true",
                        help="fewer repetitions and shorter runs (a minute or two in all)")
    parser.add_argument("--only", action="append", metavar="NAME[,NAME…]",
                        help=f"run only these figures: {', '.join(NAMES)}")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object {machine, figures} instead of the table")


class _StopOnSignal:
    """While entered, SIGINT and SIGTERM raise ``Interrupted`` in the main thread, so a figure
    in progress ends at once (its ``finally`` blocks stop any emulator it started)."""

    def __enter__(self) -> _StopOnSignal:
        def handler(signum: int, _frame: object) -> None:
            raise Interrupted(signal.Signals(signum).name)

        self._previous = {sig: signal.signal(sig, handler)
                          for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc_info: object) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)


def run(args: argparse.Namespace) -> int:
    """Measure, print, and return 0 if every measured figure met its target, else 1 (also
    when a signal stopped the bench: what was measured is printed)."""
    figures = select_figures(args.only)
    host = machine()
    results: list[Result] = []
    calibrations: list[Calibration] = []
    interrupted = None
    with _StopOnSignal():
        try:
            for figure in figures:
                if not args.json:
                    print(f"measuring {figure.name} …", file=sys.stderr, flush=True)
                calibrations.append(calibrate(args.quick))
                results.append(measure(figure, args.quick, calibrations[-1]))
        except Interrupted as exc:
            interrupted = exc.signame
    if args.json:
        print(json.dumps({"machine": host, "quick": args.quick,
                          "calibration": [asdict(c) for c in calibrations],
                          "reference_cal_us": REFERENCE_CAL_US, "interrupted": interrupted,
                          "figures": [asdict(r) for r in results]}))
    else:
        print(table(results, host, calibrations))
    if interrupted:
        print(f"umac-ctrl bench: stopped by {interrupted} after {len(results)} of "
              f"{len(figures)} figures", file=sys.stderr)
        return 1
    return 1 if any(r.passed is False for r in results) else 0


if __name__ == "__main__":
    from umac_ctrl.cli import main

    sys.exit(main(["bench", *sys.argv[1:]]))
