"""Where the emulator's I-variables deliberately differ from the Turbo PMAC2 factory listing.

The same list, with its reasons, is docs/emulator-factory-state.md; the reference listing is
dls-pmacanalyse's ``factorySettings_pmac.pmc``. Written out here by value, not taken from
hil_sim, so that a change on either side shows.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

# The test extra installs the tools only below Python 3.13 (dls-pmaclib imports telnetlib).
analyse_pmac = pytest.importorskip("dls_pmacanalyse.pmac", reason="dls-pmacanalyse not usable")

FACTORY_LISTING = Path(analyse_pmac.__file__).with_name("factorySettings_pmac.pmc")

# The factory state ($$$***) of the emulator, where it is not the listing's.
FACTORY_DIFFERENCES: dict[int, float] = {
    3: 1,  # the listing was read after its tool set I3=2
    10: 3714074,  # 8388608 / 2.2586 kHz, the emulator's servo clock (listing: 3713991)
    20: 0,  # no MACRO IC (listing: $78400) ...
    4902: 0,  # ... so none reported present (listing: $1)
    4903: 0,  # (listing: $1)
    **{100 * m: 1 for m in range(2, 9)},  # motors 2–8 activated (listing: motor 1 only)
    # Motor hardware: two 4-channel Servo ICs at $078200 and $078300, not MACRO nodes.
    **{100 * m + 2: 0x078202 + 0x100 * ((m - 1) // 4) + 8 * ((m - 1) % 4) for m in range(1, 9)},
    **{100 * m + 24: 0x000001 for m in range(1, 9)},  # listing: $40001 (MACRO flags)
    **{100 * m + 25: 0x078200 + 0x100 * ((m - 1) // 4) + 8 * ((m - 1) % 4) for m in range(1, 9)},
    **{100 * m + 83: 0x078201 + 0x100 * ((m - 1) // 4) + 8 * ((m - 1) % 4) for m in range(1, 9)},
    # Countdown timers Isx11/Isx12: running when the listing was read; zero at power-on.
    **{5000 + 100 * s + k: 0 for s in range(1, 17) for k in (11, 12)},
}
TIMERS = frozenset(5000 + 100 * s + k for s in range(1, 17) for k in (11, 12))

# The saved set-up a freshly started emulator runs with on top: the host framing (I3=2, I6=1)
# and the six plant motors' commissioned loop (hil_sim.servo.commissioned_ivars).
SAVED_SETUP = frozenset(
    {3, 6} | {100 * m + k for m in range(1, 7) for k in (11, 16, 19, 22, 30, 31, 32, 33, 34, 35)}
)


def listing_ivars(path: Path) -> dict[int, float]:
    """Every I-variable of a .pmc listing (``;`` read-only lines too), hex or decimal."""
    out: dict[int, float] = {}
    for m in re.finditer(r"^;?i(\d+)=(\$[0-9a-f]+|[-0-9.e+]+)", path.read_text(), re.I | re.M):
        v = m.group(2)
        out[int(m.group(1))] = float(int(v[1:], 16)) if v[0] == "$" else float(v)
    return out
