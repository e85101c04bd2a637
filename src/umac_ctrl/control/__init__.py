"""The control core: sliding-mode laws, the RBF network, fixed-time bounds and metrics.

Pure math, no I/O. Build a law with :func:`make_controller`; see docs/CONTROL.md for the equations.
"""

from umac_ctrl.control.base import Controller, NonFiniteInput
from umac_ctrl.control.model import DynamicsModel, IdentityModel
from umac_ctrl.control.registry import CONTROLLERS, make_controller

__all__ = [
    "CONTROLLERS",
    "Controller",
    "DynamicsModel",
    "IdentityModel",
    "NonFiniteInput",
    "make_controller",
]
