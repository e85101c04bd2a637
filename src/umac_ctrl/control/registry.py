"""The controllers by name, and the factory the rest of the service uses."""

from __future__ import annotations

from typing import Any

from umac_ctrl.control.base import Controller
from umac_ctrl.control.ftsmc import Ftsmc
from umac_ctrl.control.ftstsmc import Ftstsmc
from umac_ctrl.control.ftstsmc1 import Ftstsmc1
from umac_ctrl.control.iftstsmc import Iftstsmc
from umac_ctrl.control.model import DynamicsModel
from umac_ctrl.control.pd import Pd

#: name -> class, in the column order of the paper's Table I, then the PD baseline. A new law is
#: its module plus one entry here: its config section, checks and tests follow from its PARAMS.
CONTROLLERS: dict[str, type[Controller]] = {
    cls.name: cls for cls in (Ftsmc, Ftstsmc1, Ftstsmc, Iftstsmc, Pd)
}


def make_controller(name: str, n_joints: int, model: DynamicsModel, dt: float,
                    **gains: Any) -> Controller:
    """Build controller ``name`` for ``n_joints`` joints with the nominal ``model``, period ``dt``.

    ``gains`` are named as in that law's ``PARAMS`` (docs/CONTROL.md; scalars or (n,) arrays);
    missing ones take the paper's defaults. Raises ValueError for an unknown name or gain, or
    an invalid value.
    """
    cls = CONTROLLERS.get(name)
    if cls is None:
        raise ValueError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    return cls(n_joints, model, dt, gains)
