"""``umac-ctrl bench``: every benchmark figure in one table (see umac_ctrl.bench)."""

from umac_ctrl.bench import add_arguments, run

__all__ = ["add_arguments", "run"]
