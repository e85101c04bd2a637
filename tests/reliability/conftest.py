"""Fixtures of the reliability tests: a real `umac-ctrl emulator` process and its control link."""

from __future__ import annotations

import pytest
from reliability_helpers import EMULATOR_CONFIG, Control

from umac_ctrl.runtime.emulator_process import EmulatorProcess


@pytest.fixture
def emulator():
    """`umac-ctrl emulator` serving TCP, UDP and a pty on loopback, in its own process."""
    proc = EmulatorProcess(EMULATOR_CONFIG, tcp=True, udp=True, pty=True)
    proc.start()
    yield proc
    proc.stop()


@pytest.fixture
def control(emulator):
    """The emulator's control endpoint."""
    with Control(emulator.endpoints["control"]) as ctl:
        yield ctl
