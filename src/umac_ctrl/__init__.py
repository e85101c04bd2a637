"""umac_ctrl: real-time IFTSTSMC controller service for a Turbo PMAC2 / UMAC conveyor."""

__version__ = "0.3.0"
