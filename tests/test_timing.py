"""One control period for every package: the V4's 3 ms periodic position read (driver, simulator)."""

from __future__ import annotations

from allegro_can_driver.session import SessionConfig
from allegro_description.timing import CONTROL_PERIOD, CONTROL_PERIOD_NS, CONTROL_RATE
from blindgrasp_sim.physics import World


def test_the_period_is_the_v4s_3_ms_periodic_read() -> None:
    assert CONTROL_PERIOD_NS == 3_000_000
    assert CONTROL_PERIOD == 0.003
    assert abs(CONTROL_RATE - 1000.0 / 3.0) < 1e-9


def test_the_driver_asks_the_firmware_for_one_set_per_period() -> None:
    assert SessionConfig().position_period_ms * 1_000_000 == CONTROL_PERIOD_NS


def test_one_simulator_tick_is_one_period() -> None:
    with World() as world:
        world.write([0.0] * 16)
        assert world.time_ns == CONTROL_PERIOD_NS
