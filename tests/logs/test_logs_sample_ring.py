"""SampleLayout geometry and the shared-memory ring."""

from __future__ import annotations

import os

import numpy as np
import pytest

from umac_ctrl.logs.ring import Ring, RingSpec
from umac_ctrl.logs.sample import JOINT_FIELDS, SampleLayout


@pytest.mark.parametrize("n", [1, 3, 6])
def test_layout_fields_tile_the_row_exactly(n):
    lay = SampleLayout(n)
    covered = np.zeros(lay.width, dtype=int)
    for name in lay.field_names():
        index = getattr(lay, name)
        covered[index] += 1
        if name in JOINT_FIELDS:
            assert isinstance(index, slice) and index.stop - index.start == n
        else:
            assert isinstance(index, int)
    assert (covered == 1).all()
    assert lay.width == 8 + 13 * n


def test_layout_named_slices_write_in_place():
    lay = SampleLayout(6)
    row = np.zeros(lay.width)
    row[lay.q] = np.arange(6.0)
    row[lay.comm_fail] = 1.0
    assert row[lay.q].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert row[lay.comm_fail] == 1.0 and row[lay.dq].sum() == 0.0


@pytest.mark.parametrize("bad", [0, -1, 2.0, True])
def test_layout_rejects_bad_joint_counts(bad):
    with pytest.raises(ValueError):
        SampleLayout(bad)


def _peer(ring: Ring) -> Ring:
    # A second mapping of the same memory through its own descriptor, as the writer has.
    spec = ring.spec
    return Ring.attach(RingSpec(os.dup(spec.fd), spec.capacity, spec.record_size))


def test_rows_wrap_around_and_overflow_is_counted():
    producer = Ring.create(4, 3 * 8)
    consumer = _peer(producer)
    try:
        rows = [np.array([k, k + 0.5, -k], dtype=float) for k in range(10)]
        assert all(producer.put_row(r) for r in rows[:3])
        assert consumer.drain_rows().tolist() == [r.tolist() for r in rows[:3]]
        assert all(producer.put_row(r) for r in rows[3:7])  # wraps past the end
        assert not producer.put_row(rows[7])  # full: dropped, not blocked
        assert producer.dropped == 1 and consumer.dropped == 1
        assert consumer.drain_rows(limit=2).tolist() == [r.tolist() for r in rows[3:5]]
        assert consumer.drain_rows().tolist() == [r.tolist() for r in rows[5:7]]
        assert consumer.drain_rows().shape == (0, 3)
        assert producer.written == 7 and producer.read == 7
    finally:
        consumer.close()
        producer.close()
        producer.close()  # idempotent


def test_byte_records_round_trip_and_refuse_oversize():
    producer = Ring.create(2, 64)
    consumer = _peer(producer)
    try:
        assert producer.put_bytes(b"first") and producer.put_bytes(b"")
        assert not producer.has_room()
        assert not producer.put_bytes(b"third")
        assert consumer.drain_bytes() == [b"first", b""]
        assert producer.has_room()
        with pytest.raises(ValueError, match="exceeds"):
            producer.put_bytes(b"x" * 61)
        assert producer.dropped == 1
    finally:
        consumer.close()
        producer.close()


def test_ring_rejects_bad_geometry():
    with pytest.raises(ValueError):
        Ring.create(0, 8)
    with pytest.raises(ValueError):
        Ring.create(4, 12)
