"""The safety supervisor: per-cycle checks that end a run, and output saturation.

The checks work on the loop's lists of floats and keep nothing, so a cycle that passes
retains no memory; only an abort builds its reason string, which names the joint and the
values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from operator import gt, lt
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from umac_ctrl.config import Config


class AbortCause(StrEnum):
    """Why the supervisor ended a run."""

    NON_FINITE_STATE = "non_finite_state"
    JOINT_LIMIT = "joint_limit"
    FOLLOWING_ERROR = "following_error"
    NON_FINITE_OUTPUT = "non_finite_output"
    COMM_FAILURES = "comm_failures"
    HEARTBEAT_ECHO = "heartbeat_echo"
    MOTORS_KILLED = "motors_killed"


@dataclass(frozen=True)
class Abort:
    """A decision to stop: the cause and a human-readable reason."""

    cause: AbortCause
    reason: str

    def __str__(self) -> str:
        return f"{self.cause.value}: {self.reason}"


class Supervisor:
    """Checks the state, the controller output and the link every cycle.

    ``limits_lo``/``limits_hi``/``following_error_limit`` are (n,) arrays in joint units. The
    per-cycle checks take lists of n floats (what the loop holds): on six values a loop over
    floats costs a fraction of the numpy calls the same tests take on arrays.
    """

    def __init__(
        self,
        names: list[str],
        limits_lo: np.ndarray,
        limits_hi: np.ndarray,
        following_error_limit: np.ndarray,
        max_comm_failures: int,
        max_echo_lag: int,
    ) -> None:
        n = len(names)
        self.names = list(names)
        self.lo = np.array(limits_lo, dtype=float).reshape(n)
        self.hi = np.array(limits_hi, dtype=float).reshape(n)
        self.fe_limit = np.array(following_error_limit, dtype=float).reshape(n)
        if max_comm_failures < 1 or max_echo_lag < 1:
            raise ValueError("max_comm_failures and max_echo_lag must be >= 1")
        self.max_comm_failures = int(max_comm_failures)
        self.max_echo_lag = int(max_echo_lag)
        self.consecutive_comm_failures = 0
        self.saturated_cycles = 0
        self.saturated_samples = 0
        self._lo, self._hi, self._fe = self.lo.tolist(), self.hi.tolist(), self.fe_limit.tolist()

    @classmethod
    def from_config(cls, cfg: Config) -> Supervisor:
        """From ``cfg.machine.joints`` and ``cfg.safety``."""
        joints = cfg.machine.joints
        return cls(
            names=[j.name for j in joints],
            limits_lo=np.array([j.limits[0] for j in joints]),
            limits_hi=np.array([j.limits[1] for j in joints]),
            following_error_limit=np.asarray(cfg.safety.following_error_limit, dtype=float),
            max_comm_failures=cfg.safety.max_comm_failures,
            max_echo_lag=cfg.safety.heartbeat_echo_max_lag,
        )

    def check_state(self, q: Sequence[float], dq: Sequence[float],
                    e: Sequence[float]) -> Abort | None:
        """Non-finite q/dq, q outside the joint limits, |e| above the following-error limit
        (each of n floats; the first joint that fails is named)."""
        # A sum of finite values is finite unless it overflows; only then look closer.
        if not math.isfinite(sum(q) + sum(dq)):
            for name, x in (("q", q), ("dq", dq)):
                for i, xi in enumerate(x):
                    if not math.isfinite(xi):
                        return Abort(AbortCause.NON_FINITE_STATE,
                                     f"{self.names[i]}: {name} = {xi!r} is not finite")
        # Each test first over all joints at C speed (map), then, only when one fails, joint by
        # joint to name it.
        if any(map(lt, q, self._lo)) or any(map(gt, q, self._hi)):
            for i, (qi, lo, hi) in enumerate(zip(q, self._lo, self._hi, strict=True)):
                if qi < lo or qi > hi:
                    return Abort(
                        AbortCause.JOINT_LIMIT,
                        f"{self.names[i]}: q = {qi:.6g} outside limits [{lo:.6g}, {hi:.6g}]",
                    )
        if any(map(gt, map(abs, e), self._fe)):
            for i, (ei, limit) in enumerate(zip(e, self._fe, strict=True)):
                if abs(ei) > limit:
                    return Abort(
                        AbortCause.FOLLOWING_ERROR,
                        f"{self.names[i]}: |e| = {abs(ei):.6g} > limit {limit:.6g}",
                    )
        return None

    def check_output(self, u: Sequence[float]) -> Abort | None:
        """A non-finite controller output (n floats)."""
        if math.isfinite(sum(u)):
            return None
        for i, ui in enumerate(u):
            if not math.isfinite(ui):
                return Abort(AbortCause.NON_FINITE_OUTPUT,
                             f"{self.names[i]}: u = {ui!r} is not finite")
        return None  # the sum overflowed: every output is finite

    def comm_ok(self) -> None:
        """An exchange succeeded: the failure count starts again."""
        self.consecutive_comm_failures = 0

    def comm_failed(self, error: Exception) -> Abort | None:
        """An exchange failed; abort once ``max_comm_failures`` failed in a row."""
        self.consecutive_comm_failures += 1
        if self.consecutive_comm_failures < self.max_comm_failures:
            return None
        return Abort(
            AbortCause.COMM_FAILURES,
            f"{self.consecutive_comm_failures} consecutive failed exchanges, last: "
            f"{type(error).__name__}: {error}",
        )

    def check_amps(self, enabled: Sequence[bool], motors: Sequence[int]) -> Abort | None:
        """Every amplifier still enabled: a disabled one was killed by the controller (a PLC's
        CMD^K, a terminal's ^K, the watchdog), and the host must not drive it back on."""
        if all(enabled):
            return None
        i = list(enabled).index(False)
        return Abort(AbortCause.MOTORS_KILLED,
                     f"motor #{motors[i]} ({self.names[i]}) killed by the controller "
                     "(amplifier disabled)")

    def check_echo(self, heartbeat: int, echo: int) -> Abort | None:
        """The watchdog PLC's echo of the heartbeat must trail it by at most the allowed lag.

        The service resets the echo variable to −1 before the run, so an echo ahead of the
        heartbeat can only be a fault (a second host, a PLC writing the wrong variable).
        """
        lag = heartbeat - echo
        if 0 <= lag <= self.max_echo_lag:
            return None
        if lag < 0:
            why = f"echo {echo} is ahead of heartbeat {heartbeat}"
        else:
            why = f"echo {echo} lags heartbeat {heartbeat} by {lag} > {self.max_echo_lag} cycles"
        return Abort(AbortCause.HEARTBEAT_ECHO, f"watchdog PLC {why}")

    def saturate(self, pct: list[float]) -> int:
        """Clip outputs (percent of Ixx69) to ±100 % in place; return how many were clipped."""
        # max/min skip NaN unless it comes first (then they give NaN and the loop runs): either
        # way a NaN is neither clipped nor counted, as in the loop.
        if max(pct) <= 100.0 and min(pct) >= -100.0:
            return 0
        clipped = 0
        for i, x in enumerate(pct):
            if x > 100.0:
                pct[i] = 100.0
            elif x < -100.0:
                pct[i] = -100.0
            else:
                continue
            clipped += 1
        if clipped:
            self.saturated_cycles += 1
            self.saturated_samples += clipped
        return clipped
