"""Marker and fixtures of the analyze tests (helpers in anhelpers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "data_examples"


def pytest_configure(config):
    config.addinivalue_line("markers", "browser: renders report.html in headless Chromium (skipped without "
                                       "/usr/bin/chromium)")


@pytest.fixture(scope="session")
def examples() -> Path:
    return EXAMPLES
