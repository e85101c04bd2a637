"""Whatever the document, loading either succeeds or raises ConfigError, one line per problem."""

from __future__ import annotations

import copy

import yaml
from config_helpers import EMULATOR, emulator_data
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from umac_ctrl.config import Config, config_from_text
from umac_ctrl.errors import ConfigError

SOURCE = "fuzz.yaml"

scalars = (st.none() | st.booleans() | st.integers(-(10**30), 10**30)
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20))
keys = st.text(max_size=12) | st.sampled_from(["machine", "joints", "k1", "rate_hz", "url"])
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(keys, inner, max_size=6),
    max_leaves=30,
)


def outcome(text: str) -> Config | list[str]:
    """The config, or the problem lines; fails the test on any other exception."""
    try:
        return config_from_text(text, SOURCE)
    except ConfigError as exc:
        assert exc.problems, "a ConfigError must name at least one problem"
        for line in exc.problems:
            assert line.startswith(f"{SOURCE}: "), line
            assert len(line.splitlines()) == 1, line
        return exc.problems


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text(text):
    outcome(text)


@settings(max_examples=200, deadline=None)
@given(values)
def test_arbitrary_yaml_documents(document):
    assert isinstance(outcome(yaml.safe_dump(document)), list)


def _paths(node, path=()):
    yield path
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _paths(value, (*path, i))


VALID = emulator_data()
PATHS = [p for p in _paths(VALID) if p]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(PATHS), st.sampled_from(["set", "delete"]), values),
                min_size=1, max_size=4))
def test_random_mutations_of_the_valid_config(mutations):
    data = copy.deepcopy(VALID)
    for path, action, value in mutations:
        node = data
        try:
            for step in path[:-1]:
                node = node[step]
            if action == "delete":
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced this path
    outcome(yaml.safe_dump(data, sort_keys=False))


def test_the_valid_config_is_valid_through_the_same_path():
    assert isinstance(outcome(EMULATOR.read_text(encoding="utf-8")), Config)
