"""The packaged emulator config, the reference plant every test here starts from."""

import pytest

from umac_ctrl.config import default_config_path, load_config


@pytest.fixture(scope="session")
def cfg():
    return load_config(default_config_path())
