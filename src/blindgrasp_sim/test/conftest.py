"""Fixtures of the simulator's tests."""

import pytest


@pytest.fixture(scope="module")
def world():
    """A default World (pybullet DIRECT), shared by the tests of one module and closed after them."""
    from blindgrasp_sim.physics import World

    w = World()
    yield w
    w.close()
