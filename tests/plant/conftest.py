"""The packaged configs: the reference plant every test here starts from, and the asymmetric
study plant (config/asymmetric.yaml, installed as package data like the emulator config)."""

import pytest

from umac_ctrl.config import default_config_path, load_config


@pytest.fixture(scope="session")
def cfg():
    return load_config(default_config_path())


@pytest.fixture(scope="session")
def asym_cfg():
    return load_config(default_config_path().with_name("asymmetric.yaml"))
