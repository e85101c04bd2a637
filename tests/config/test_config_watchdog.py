"""The watchdog timeout against the loop's period: a heartbeat that comes less often than the
watchdog allows would trip it on the first late cycle, so the config is refused up front."""

from __future__ import annotations

import pytest
from config_helpers import edit, emulator_data, write

from umac_ctrl.config import WATCHDOG_PERIODS, load_config, override
from umac_ctrl.errors import ConfigError


@pytest.mark.parametrize(("rate_hz", "timeout_ms", "ok"), [
    (1000.0, 50.0, True),
    (20.0, 150.0, True),  # exactly three periods
    (20.0, 50.0, False),
    (10.0, 250.0, False),
])
def test_watchdog_timeout_needs_three_loop_periods(tmp_path, rate_hz, timeout_ms, ok):
    data = emulator_data()
    edit(data, "loop.rate_hz", rate_hz)
    edit(data, "safety.watchdog_timeout_ms", timeout_ms)
    path = write(tmp_path, data)
    if ok:
        assert load_config(path).safety.watchdog_timeout_ms == timeout_ms
        return
    with pytest.raises(ConfigError) as info:
        load_config(path)
    shortest = WATCHDOG_PERIODS * 1e3 / rate_hz
    assert str(info.value).splitlines() == [
        f"{path}: safety.watchdog_timeout_ms: expected at least {WATCHDOG_PERIODS} loop periods "
        f"({shortest:g} ms at loop.rate_hz {rate_hz:g}), got {timeout_ms:g}"]


def test_no_watchdog_no_rule(tmp_path):
    data = emulator_data()
    edit(data, "loop.rate_hz", 10.0)
    edit(data, "safety.download_watchdog", False)
    assert load_config(write(tmp_path, data)).loop.rate_hz == 10.0


def test_a_rate_override_is_checked_too(tmp_path):
    cfg = load_config(write(tmp_path, emulator_data()))
    with pytest.raises(ConfigError, match=r"safety\.watchdog_timeout_ms: expected at least"):
        override(cfg, "loop.rate_hz", 20.0)
