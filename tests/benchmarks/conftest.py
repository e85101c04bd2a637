"""The calibration the micro-benchmarks are judged against (see umac_ctrl.bench): measured
once per test, right before it, so that a ratio compares work done under the same load."""

from __future__ import annotations

import pytest

from umac_ctrl.bench import Calibration, calibrate


@pytest.fixture
def cal() -> Calibration:
    """This machine's calibration, measured now."""
    return calibrate()
