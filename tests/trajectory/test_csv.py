"""CSV trajectories: parsing, validation messages, the spline's smoothness."""

import math

import numpy as np
import pytest

from umac_ctrl.trajectory import TrajectoryError, load_csv


def write(tmp_path, text, name="traj.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def sine_csv(tmp_path, header=True, n=2):
    t = np.linspace(0.0, 4.0, 401)
    lines = ["time," + ",".join(f"j{i}" for i in range(n))] if header else []
    for x in t:
        lines.append(",".join([repr(float(x))] + [repr(math.sin(x + i)) for i in range(n)]))
    return write(tmp_path, "\n".join(lines) + "\n")


def test_spline_follows_smooth_data(tmp_path):
    traj = load_csv(sine_csv(tmp_path), 2)
    assert traj.duration == 4.0 and traj.n_joints == 2
    for t in np.linspace(0.5, 3.5, 37):
        q, dq, ddq = traj.sample(t)
        np.testing.assert_allclose(q, [math.sin(t), math.sin(t + 1)], atol=1e-7)
        np.testing.assert_allclose(dq, [math.cos(t), math.cos(t + 1)], atol=1e-5)
        np.testing.assert_allclose(ddq, [-math.sin(t), -math.sin(t + 1)], atol=1e-3)


def test_spline_is_c2_across_knots(tmp_path):
    path = write(tmp_path, "0,0\n1,1\n2,0\n3,2\n4,2\n")
    traj = load_csv(path, 1)
    for knot in (1.0, 2.0, 3.0):
        left, right = traj.sample(knot - 1e-9), traj.sample(knot + 1e-9)
        for a, b in zip(left, right, strict=True):
            assert a[0] == pytest.approx(b[0], abs=1e-6)
        assert traj.sample(knot)[0][0] == pytest.approx([0, 1, 0, 2, 2][int(knot)])


def test_headerless_and_comments_and_holding(tmp_path):
    path = write(tmp_path, "# made by hand\n0,1.0\n\n2,3.0\n")
    traj = load_csv(path, 1)
    assert traj.sample(1.0)[0][0] == pytest.approx(2.0)  # two knots: a straight line
    assert [a[0] for a in traj.sample(5.0)] == [3.0, 0.0, 0.0]
    assert [a[0] for a in traj.sample(-1.0)] == [1.0, 0.0, 0.0]


@pytest.mark.parametrize(
    "text, message",
    [
        ("t,a\n0,1\n0.5,2\n0.5,3\n", ":4: time must increase strictly"),
        ("0,1\n1,2,3\n", ":2: expected 2 columns"),
        ("0,1\n1,x\n", ":2: expected numbers"),
        ("0,1\n1,nan\n", ":2: non-finite"),
        ("1,1\n2,2\n", ":1: time must start at 0"),
        ("t,a\n0,1\n", "at least 2 data rows"),
    ],
)
def test_bad_files_name_the_file_and_line(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(TrajectoryError) as err:
        load_csv(path, 1)
    assert str(path) in str(err.value) and message in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(TrajectoryError, match="cannot read trajectory"):
        load_csv(tmp_path / "nope.csv", 6)
