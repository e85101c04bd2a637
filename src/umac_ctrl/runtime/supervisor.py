"""The safety supervisor: per-cycle checks that end a run, and output saturation.

Every check works on preallocated buffers, so a cycle that passes allocates nothing; only an
abort builds its reason string, which names the joint and the values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np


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

    ``limits_lo``/``limits_hi``/``following_error_limit`` are (n,) arrays in joint units.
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
        self._mask = np.zeros(n, dtype=bool)
        self._mask_hi = np.zeros(n, dtype=bool)
        self._abs = np.zeros(n)

    @classmethod
    def from_config(cls, cfg) -> Supervisor:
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

    def _first(self) -> int:
        return int(np.argmax(self._mask))

    def check_state(self, q: np.ndarray, dq: np.ndarray, e: np.ndarray) -> Abort | None:
        """Non-finite q/dq, q outside the joint limits, |e| above the following-error limit."""
        m = self._mask
        for name, x in (("q", q), ("dq", dq)):
            np.isfinite(x, out=m)
            if not m.all():
                np.logical_not(m, out=m)
                i = self._first()
                return Abort(
                    AbortCause.NON_FINITE_STATE,
                    f"{self.names[i]}: {name} = {x[i]!r} is not finite",
                )
        np.less(q, self.lo, out=m)
        np.logical_or(m, np.greater(q, self.hi, out=self._mask_hi), out=m)
        if m.any():
            i = self._first()
            return Abort(
                AbortCause.JOINT_LIMIT,
                f"{self.names[i]}: q = {q[i]:.6g} outside limits "
                f"[{self.lo[i]:.6g}, {self.hi[i]:.6g}]",
            )
        np.abs(e, out=self._abs)
        np.greater(self._abs, self.fe_limit, out=m)
        if m.any():
            i = self._first()
            return Abort(
                AbortCause.FOLLOWING_ERROR,
                f"{self.names[i]}: |e| = {abs(e[i]):.6g} > limit {self.fe_limit[i]:.6g}",
            )
        return None

    def check_output(self, u: np.ndarray) -> Abort | None:
        """A non-finite controller output."""
        m = self._mask
        np.isfinite(u, out=m)
        if m.all():
            return None
        np.logical_not(m, out=m)
        i = self._first()
        return Abort(AbortCause.NON_FINITE_OUTPUT, f"{self.names[i]}: u = {u[i]!r} is not finite")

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

    def check_amps(self, enabled: np.ndarray, motors: Sequence[int]) -> Abort | None:
        """Every amplifier still enabled: a disabled one was killed by the controller (a PLC's
        CMD^K, a terminal's ^K, the watchdog), and the host must not drive it back on."""
        if enabled.all():
            return None
        i = int(np.argmin(enabled))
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

    def saturate(self, pct: np.ndarray) -> int:
        """Clip outputs (percent of Ixx69) to ±100 % in place; return how many were clipped."""
        np.greater(np.abs(pct, out=self._abs), 100.0, out=self._mask)
        if not self._mask.any():
            return 0
        np.clip(pct, -100.0, 100.0, out=pct)
        clipped = int(np.count_nonzero(self._mask))
        self.saturated_cycles += 1
        self.saturated_samples += clipped
        return clipped
