"""Fixtures shared by every test package (helpers that are not fixtures are in :mod:`tests.helpers`)."""

from __future__ import annotations

import pytest

from tests.scenarios import write_small_scenario


@pytest.fixture()
def small_scenario_file(tmp_path):
    """A writer of :func:`tests.scenarios.small_scenario` into the test's ``tmp_path``:
    ``small_scenario_file(file_name="scn.toml", **overrides) -> Path``."""

    def write(file_name: str = "scn.toml", **overrides):
        return write_small_scenario(tmp_path / file_name, **overrides)

    return write
