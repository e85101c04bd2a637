"""The per-cycle sample row: one flat float64 array with named fields.

The loop fills one row per cycle in place (``row[layout.q] = q``), so nothing is allocated on
the real-time side; the writer process turns rows into the MCAP messages of ``schemas``.
"""

from __future__ import annotations

# Scalar fields before the per-joint blocks, in row order.
HEAD_FIELDS: tuple[str, ...] = ("cycle", "t", "t_wall")
# One block of n_joints values each, in row order.
JOINT_FIELDS: tuple[str, ...] = (
    "q", "dq", "q_ref", "dq_ref", "ddq_ref", "e",
    "u_raw", "u_sat", "out_pct", "s", "w", "fhat", "wnorm",
)
# Scalar fields after the per-joint blocks, in row order.
TAIL_FIELDS: tuple[str, ...] = (
    "lateness_us", "compute_us", "rtt_us", "saturated", "comm_fail",
)


class SampleLayout:
    """Where each field sits in a row of ``width`` float64 values.

    Scalar fields are int indices (``row[layout.t]`` is a float), joint fields are slices of
    ``n_joints`` values in joint order. Field meanings (units as the config's joint units):

    - ``cycle`` loop cycle index k; ``t`` nominal time k·dt (s); ``t_wall`` seconds since the
      run started, on the loop's clock, at the exchange (the cycle's messages are logged at
      the log's start time + t_wall);
    - ``q, dq`` measurement, ``q_ref, dq_ref, ddq_ref`` reference, ``e = q − q_ref``;
    - ``u_raw`` controller output before saturation, ``u_sat`` after, ``out_pct`` the drive
      command in percent of Ixx69; ``s, w, fhat, wnorm`` the controller's terms;
    - ``lateness_us, compute_us, rtt_us`` loop timing; ``saturated`` number of clipped
      outputs, ``comm_fail`` 1.0 when the exchange failed. A cycle in which the controller
      was not stepped must have ``comm_fail`` set or NaN in ``u_raw`` (replay skips it).
    """

    cycle: int
    t: int
    t_wall: int
    q: slice
    dq: slice
    q_ref: slice
    dq_ref: slice
    ddq_ref: slice
    e: slice
    u_raw: slice
    u_sat: slice
    out_pct: slice
    s: slice
    w: slice
    fhat: slice
    wnorm: slice
    lateness_us: int
    compute_us: int
    rtt_us: int
    saturated: int
    comm_fail: int

    def __init__(self, n_joints: int) -> None:
        if not isinstance(n_joints, int) or isinstance(n_joints, bool) or n_joints < 1:
            raise ValueError(f"n_joints must be a positive int, got {n_joints!r}")
        self.n_joints = n_joints
        pos = 0
        for name in HEAD_FIELDS:
            setattr(self, name, pos)
            pos += 1
        for name in JOINT_FIELDS:
            setattr(self, name, slice(pos, pos + n_joints))
            pos += n_joints
        for name in TAIL_FIELDS:
            setattr(self, name, pos)
            pos += 1
        self.width = pos

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SampleLayout) and other.n_joints == self.n_joints

    def __hash__(self) -> int:
        return hash(self.n_joints)

    def __repr__(self) -> str:
        return f"SampleLayout(n_joints={self.n_joints})"

    @staticmethod
    def field_names() -> tuple[str, ...]:
        """Every field name in row order."""
        return HEAD_FIELDS + JOINT_FIELDS + TAIL_FIELDS
