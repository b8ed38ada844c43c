"""Fixtures of the fitting tests."""

import pytest


@pytest.fixture(scope="module")
def simdir(tmp_path_factory):
    return tmp_path_factory.mktemp("sim")
