"""The cycle's arithmetic: unit conversion, output scaling, saturation, log row, no allocation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from allocations import retained_bytes

from umac_ctrl.control import IdentityModel, make_controller
from umac_ctrl.logs.sample import SampleLayout
from umac_ctrl.runtime.cycle import REFERENCE_TABLE_MAX_BYTES, ControlCycle
from umac_ctrl.runtime.supervisor import AbortCause, Supervisor

N = 3
CPU = np.array([1000.0, 2000.0, 500.0])  # counts per joint unit
SCALE = np.array([100.0, 100.0, 10.0])  # joint force at +100 %
SERVO_HZ = 2000.0


class Hold:
    """A reference that stays at ``q`` (a real, minimal trajectory)."""

    duration = 10.0
    n_joints = N

    def __init__(self, q):
        self.q = np.asarray(q, float)

    def sample_into(self, t, q_d, dq_d, ddq_d):
        q_d[:] = self.q
        dq_d.fill(0.0)
        ddq_d.fill(0.0)


def make(kp=100.0, kd=20.0, ref=(0.2, 0.3, 1.0), law="pd") -> ControlCycle:
    gains = {"kp": kp, "kd": kd} if law == "pd" else {}
    ctrl = make_controller(law, N, IdentityModel(N), 1e-3, **gains)
    sup = Supervisor(["a", "b", "c"], np.array([0.0, 0.0, -5.0]), np.array([1.0, 1.0, 5.0]),
                     np.array([0.05, 0.05, 0.5]), 3, 10)
    return ControlCycle(ctrl, Hold(ref), sup, CPU, SCALE, SERVO_HZ)


def test_counts_become_joint_units():
    c = make()
    c.measure([200.0, 600.0, 500.0], [1.0, -2.0, 0.25])
    assert c.q == [0.2, 0.3, 1.0]
    # counts/servo cycle × servo_hz / counts_per_unit
    np.testing.assert_allclose(c.dq, [2.0, -2.0, 1.0], rtol=1e-15)


def test_pd_output_is_scaled_to_percent_of_ixx69():
    c = make()
    c.measure([210.0, 600.0, 500.0], [0.0] * 3)  # +0.01 on joint a
    c.reference(0.0)
    assert c.control(0.0) is None
    # pd with identity model: τ = −(kp·e + kd·ė) = −1.0 on joint a → −1 % of 100
    np.testing.assert_allclose(c.u_raw, [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(c.pct, [-1.0, 0.0, 0.0], atol=1e-12)
    assert not c.saturated


def test_saturation_clips_and_u_sat_follows():
    c = make(kp=1e5)
    c.measure([210.0, 600.0, 500.0], [0.0] * 3)
    c.reference(0.0)
    assert c.control(0.0) is None
    assert c.saturated == 1
    assert c.pct[0] == -100.0 and c.u_sat[0] == -100.0 and c.u_raw[0] < -100.0


def test_state_abort_leaves_outputs_alone():
    c = make()
    c.pct[:] = [5.0, 6.0, 7.0]
    c.measure([math.nan, 600.0, 500.0], [0.0] * 3)
    c.reference(0.0)
    abort = c.control(0.0)
    assert abort.cause is AbortCause.NON_FINITE_STATE
    assert c.pct == [5.0, 6.0, 7.0]


def test_row_holds_the_cycle():
    c = make()
    layout = SampleLayout(N)
    row = np.zeros(layout.width)
    c.measure([210.0, 600.0, 500.0], [0.0] * 3)
    c.reference(0.0)
    c.control(0.0)
    c.fill_row(row, layout)
    assert row[layout.q].tolist() == c.q
    assert row[layout.e].tolist() == c.e
    assert row[layout.out_pct].tolist() == c.pct
    assert row[layout.q_ref].tolist() == [0.2, 0.3, 1.0]


@pytest.mark.parametrize("law", ["pd", "iftstsmc"])
def test_a_cycle_keeps_only_its_latest_values(law):
    c = make(law=law)
    layout = SampleLayout(N)
    row = np.zeros(layout.width)
    pos = [210.0, 600.0, 500.0]  # what CycleReading holds
    vel = [0.0] * 3

    def cycle():
        c.measure(pos, vel)
        c.reference(0.0)
        c.control(0.0)
        c.fill_row(row, layout)

    # The cycle replaces its lists of floats each time: after 3000 cycles it holds its latest
    # few lists (about 2.5 kB), not a byte per cycle.
    assert retained_bytes(cycle, 3000) < 3000


def _cycle_on_the_coating_trajectory() -> ControlCycle:
    from umac_ctrl.config import default_config_path, load_config
    from umac_ctrl.trajectory import trajectory_from_config

    cfg = load_config(default_config_path())
    ctrl = make_controller("pd", 6, IdentityModel(6), 1e-3)
    sup = Supervisor.from_config(cfg)
    return ControlCycle(ctrl, trajectory_from_config(cfg), sup, np.ones(6), np.ones(6),
                        SERVO_HZ)


def test_a_tabulated_reference_is_the_sampled_one_bit_for_bit():
    dt = 1e-3
    table, sampled = _cycle_on_the_coating_trajectory(), _cycle_on_the_coating_trajectory()
    assert table.tabulate_reference(3000, dt)
    for k in [*range(0, 3000, 7), 999, 1000, 2999, 3000, 3500]:  # past the table: sampled
        t = k * dt
        table.reference(t)
        sampled.reference(t)
        assert (table.q_ref, table.dq_ref, table.ddq_ref) == \
            (sampled.q_ref, sampled.dq_ref, sampled.ddq_ref)
    # A time off the cycle grid is sampled, not taken from the nearest row.
    table.reference(1.0004)
    sampled.reference(1.0004)
    assert table.q_ref == sampled.q_ref and table.ddq_ref == sampled.ddq_ref


def test_a_reference_too_long_to_tabulate_is_sampled():
    c = _cycle_on_the_coating_trajectory()
    too_many = REFERENCE_TABLE_MAX_BYTES // (3 * 6 * 8) + 1
    assert not c.tabulate_reference(too_many, 1e-3)
    c.reference(0.5)
    q_ref, _, _ = c.trajectory.sample(0.5)
    assert c.q_ref == q_ref.tolist()
