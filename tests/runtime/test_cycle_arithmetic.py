"""The cycle's arithmetic: unit conversion, output scaling, saturation, log row, no allocation."""

from __future__ import annotations

import math

import numpy as np
from allocations import retained_bytes

from umac_ctrl.control import IdentityModel, make_controller
from umac_ctrl.logs.sample import SampleLayout
from umac_ctrl.runtime.cycle import ControlCycle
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


def make(kp=100.0, kd=20.0, ref=(0.2, 0.3, 1.0)) -> ControlCycle:
    ctrl = make_controller("pd", N, IdentityModel(N), 1e-3, kp=kp, kd=kd)
    sup = Supervisor(["a", "b", "c"], np.array([0.0, 0.0, -5.0]), np.array([1.0, 1.0, 5.0]),
                     np.array([0.05, 0.05, 0.5]), 3, 10)
    return ControlCycle(ctrl, Hold(ref), sup, CPU, SCALE, SERVO_HZ)


def test_counts_become_joint_units():
    c = make()
    c.measure(np.array([200.0, 600.0, 500.0]), np.array([1.0, -2.0, 0.25]))
    assert c.q.tolist() == [0.2, 0.3, 1.0]
    # counts/servo cycle × servo_hz / counts_per_unit
    np.testing.assert_allclose(c.dq, [2.0, -2.0, 1.0], rtol=1e-15)


def test_pd_output_is_scaled_to_percent_of_ixx69():
    c = make()
    c.measure(np.array([210.0, 600.0, 500.0]), np.zeros(3))  # +0.01 on joint a
    c.reference(0.0)
    assert c.control(0.0) is None
    # pd with identity model: τ = −(kp·e + kd·ė) = −1.0 on joint a → −1 % of 100
    np.testing.assert_allclose(c.u_raw, [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(c.pct, [-1.0, 0.0, 0.0], atol=1e-12)
    assert not c.saturated


def test_saturation_clips_and_u_sat_follows():
    c = make(kp=1e5)
    c.measure(np.array([210.0, 600.0, 500.0]), np.zeros(3))
    c.reference(0.0)
    assert c.control(0.0) is None
    assert c.saturated == 1
    assert c.pct[0] == -100.0 and c.u_sat[0] == -100.0 and c.u_raw[0] < -100.0


def test_state_abort_leaves_outputs_alone():
    c = make()
    c.pct[:] = [5.0, 6.0, 7.0]
    c.measure(np.array([math.nan, 600.0, 500.0]), np.zeros(3))
    c.reference(0.0)
    abort = c.control(0.0)
    assert abort.cause is AbortCause.NON_FINITE_STATE
    assert c.pct.tolist() == [5.0, 6.0, 7.0]


def test_row_holds_the_cycle():
    c = make()
    layout = SampleLayout(N)
    row = np.zeros(layout.width)
    c.measure(np.array([210.0, 600.0, 500.0]), np.zeros(3))
    c.reference(0.0)
    c.control(0.0)
    c.fill_row(row, layout)
    assert row[layout.q].tolist() == c.q.tolist()
    assert row[layout.e].tolist() == c.e.tolist()
    assert row[layout.out_pct].tolist() == c.pct.tolist()
    assert row[layout.q_ref].tolist() == [0.2, 0.3, 1.0]


def test_a_cycle_keeps_no_memory():
    c = make()
    layout = SampleLayout(N)
    row = np.zeros(layout.width)
    pos = np.array([210.0, 600.0, 500.0])
    vel = np.zeros(3)

    def cycle():
        c.measure(pos, vel)
        c.reference(0.0)
        c.control(0.0)
        c.fill_row(row, layout)

    assert retained_bytes(cycle, 3000) == 0
