"""The verdict: the highest rate at which a cycle's round trip and computation fit the period.

A cycle must leave room for the wake-up's lateness and the log hand-off, so round trip p99 +
computation p99 has to stay within BUDGET (80 %) of the period: the highest rate that fits is
BUDGET / (rtt + compute), rounded down to a whole hertz.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

BUDGET = 0.8
# The loop's target for missed cycles (the README's loop figures, `umac-ctrl bench`): above
# it the verdict says so.
MISS_TARGET = 0.005


@dataclass(frozen=True)
class Verdict:
    """``ok`` at ``rate_hz`` (the rate tried); ``max_rate_hz`` the highest that fits."""

    ok: bool
    rate_hz: float
    max_rate_hz: float
    reason: str

    def line(self) -> str:
        return f"{'ok' if self.ok else 'not ok'} at {self.rate_hz:g} Hz: {self.reason}"

    def as_dict(self) -> dict:
        return asdict(self)


def max_rate(rtt_p99_us: float, compute_p99_us: float, budget: float = BUDGET) -> float:
    """The highest whole rate in Hz at which rtt + compute ≤ budget · period."""
    need_us = rtt_p99_us + compute_p99_us
    if not need_us > 0:
        raise ValueError(f"a cycle takes time: rtt + compute = {need_us} us")
    return float(math.floor(budget * 1e6 / need_us))


def judge(rate_hz: float, rtt_p99_us: float, compute_p99_us: float, *,
          writes_us: float = 0.0, gave_up_after: int = 0, missed_fraction: float = 0.0,
          budget: float = BUDGET) -> Verdict:
    """The verdict at ``rate_hz``; ``gave_up_after`` > 0: the link failed that many exchanges in
    a row (the loop would abort), which fails the verdict whatever the figures. ``writes_us``:
    what the cycle line's writes add to the measured read-only round trip (serial links).
    ``missed_fraction``, the wake-ups this PC missed at ``rate_hz``, does not change the
    verdict (it is not about the link) but is named in the reason above MISS_TARGET."""
    v = _judge(rate_hz, rtt_p99_us, compute_p99_us, writes_us, gave_up_after, budget)
    if missed_fraction > MISS_TARGET:
        v = Verdict(v.ok, v.rate_hz, v.max_rate_hz,
                    f"{v.reason}; note: this PC missed {100 * missed_fraction:.1f} % of its "
                    f"wake-ups at {rate_hz:g} Hz (the loop's target is "
                    f"{100 * MISS_TARGET:g} %)")
    return v


def _judge(rate_hz: float, rtt_p99_us: float, compute_p99_us: float, writes_us: float,
           gave_up_after: int, budget: float) -> Verdict:
    fits = max_rate(rtt_p99_us + writes_us, compute_p99_us, budget)
    period_us = 1e6 / rate_hz
    writes = f" + the writes' wire time {writes_us:.0f} us" if writes_us else ""
    need = (f"round trip p99 {rtt_p99_us:.0f} us{writes} + computation p99 "
            f"{compute_p99_us:.0f} us = {rtt_p99_us + writes_us + compute_p99_us:.0f} us")
    allowed = f"{100 * budget:.0f} % of the {period_us:.0f}-us period ({budget * period_us:.0f} us)"
    if gave_up_after:
        return Verdict(False, rate_hz, 0.0,
                       f"the link failed {gave_up_after} exchanges in a row "
                       "(safety.max_comm_failures): the loop would abort")
    if rate_hz <= fits:
        return Verdict(True, rate_hz, fits, f"{need} <= {allowed}; fits up to {fits:g} Hz")
    return Verdict(False, rate_hz, fits,
                   f"{need} > {allowed}; fits up to {fits:g} Hz: set loop.rate_hz (or --rate) "
                   f"to {fits:g} or less")
