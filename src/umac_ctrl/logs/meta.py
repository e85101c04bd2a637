"""The ``run`` metadata record: what replay and report need to rebuild a run's controller.

The loop builds it with ``run_metadata`` and passes it to ``RunLogger.start``. Keys:
``config_yaml``/``config_source`` (the config text and where it came from), ``controller``
(name), ``controller_dt`` (repr of the period), ``controller_gains`` (the resolved gains,
JSON), ``controller_state`` (the initial internal state, JSON, see ``encode_state``) and
``model`` (``nominal``: ``mechanism.NominalModel`` of the config's machine; ``identity``:
``control.IdentityModel``, for tests).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from umac_ctrl.logs import schemas

MODELS = ("nominal", "identity")


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def encode_gains(gains: Mapping[str, Any]) -> str:
    """Gains as JSON (arrays as nested lists; floats exact)."""
    return schemas.dumps(_plain(gains)).decode()


def decode_gains(text: str) -> dict[str, Any]:
    """The inverse of ``encode_gains``: lists become float arrays, other values stay."""
    out = {}
    for key, value in json.loads(text).items():
        out[key] = np.array(value, dtype=float) if isinstance(value, list) else value
    return out


def encode_state(state: Mapping[str, np.ndarray]) -> str:
    """A controller ``state()`` snapshot as JSON, bit-exact (dtype, shape, flat values)."""
    return schemas.dumps({
        key: {"dtype": str(np.asarray(arr).dtype), "shape": list(np.shape(arr)),
              "data": np.asarray(arr).ravel().tolist()}
        for key, arr in state.items()
    }).decode()


def decode_state(text: str) -> dict[str, np.ndarray]:
    """The inverse of ``encode_state``."""
    return {
        key: np.array(item["data"], dtype=item["dtype"]).reshape(item["shape"])
        for key, item in json.loads(text).items()
    }


def run_metadata(controller, *, config=None, model: str = "nominal") -> dict[str, str]:
    """The ``run`` record for a freshly built (or reset) ``controller``.

    ``config`` is the run's ``umac_ctrl.config.Config`` (its text and source are stored);
    ``model`` says which nominal model the controller was built with (one of ``MODELS``).
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    meta = {
        "controller": controller.name,
        "controller_dt": repr(float(controller.dt)),
        "controller_gains": encode_gains(controller.gains),
        "controller_state": encode_state(controller.state()),
        "model": model,
    }
    if config is not None:
        meta["config_yaml"] = config.text
        meta["config_source"] = str(config.source)
    return meta
