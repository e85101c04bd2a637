"""Stepped full-stack runs: the emulator in-process behind ``sim://``, on a virtual clock.

Every request goes through the real client, codec and emulator interpreter; only the socket
and the wall clock are gone. Each virtual sleep of the loop advances the emulator by exactly
the same time, so a run is deterministic (bit-for-bit for one seed) and as fast as the CPU.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from umac_ctrl.runtime.clock import VirtualClock
from umac_ctrl.runtime.service import RunResult
from umac_ctrl.runtime.session import run_session
from umac_ctrl.trajectory import trajectory_from_config


def make_emulator(cfg):
    """An emulator in stepped mode for ``cfg``, its plant at q_d(0) + initial_error, q̇_d(0)
    (hil_sim is imported only when needed)."""
    from hil_sim.emulator import Emulator

    q_ref, dq_ref, _ = trajectory_from_config(cfg).sample(0.0)
    q0 = q_ref + np.asarray(cfg.trajectory.initial_error, dtype=float)
    return Emulator(cfg.machine, cfg.plant, realtime=False, seed=cfg.plant.seed,
                    q0=q0.tolist(), dq0=dq_ref.tolist())


def stepped_run(cfg, *, emulator=None, duration: float | None = None,
                log_path: Path | None = None, expect_emulator: bool = True,
                on_stats: Callable[[dict], None] | None = None) -> RunResult:
    """Run ``cfg``'s controller against ``emulator`` (a fresh one by default) in virtual time.

    ``on_stats`` is called once a (virtual) second from inside the loop, as in a real run.
    """
    emu = emulator if emulator is not None else make_emulator(cfg)
    # The emulator carries the fraction of a servo tick from one move of the clock to the next.
    clock = VirtualClock(on_advance=lambda delta_ns: emu.advance(delta_ns * 1e-9))
    return run_session(cfg, "sim://", expect_emulator=expect_emulator, clock=clock,
                       duration=duration, log_path=log_path, sim_peer=emu, realtime=False,
                       on_stats=on_stats)
