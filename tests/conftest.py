"""Shared fixtures: the shipped machines, loaded once."""

import pytest

from postproc import machine


@pytest.fixture(scope="session")
def paper():
    return machine.load("paper")


@pytest.fixture(scope="session")
def table2():
    return machine.load("paper-table2")
