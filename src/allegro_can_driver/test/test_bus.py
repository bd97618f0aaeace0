import pytest

from allegro_can_driver.bus import FORBIDDEN_INTERFACES, MULTICAST_EXAMPLE, open_bus


def test_network_multicast_interfaces_are_never_opened():
    # python-can's multicast interface by its literal name (the refused set is derived from
    # python-can's list in the module: the expectation must not be).
    with pytest.raises(ValueError, match="not allowed"):
        open_bus("udp_multicast", "239.0.0.1")
    assert MULTICAST_EXAMPLE == "udp_multicast"
    assert "udp_multicast" in FORBIDDEN_INTERFACES
    for name in FORBIDDEN_INTERFACES:
        with pytest.raises(ValueError, match="not allowed"):
            open_bus(name, "239.0.0.1")
    assert {"virtual", "socketcan"}.isdisjoint(FORBIDDEN_INTERFACES)


def test_an_empty_channel_is_refused():
    with pytest.raises(ValueError, match="channel"):
        open_bus("virtual", "")


def test_virtual_bus_opens_without_own_messages():
    bus = open_bus("virtual", "bus-test")
    try:
        assert bus.receive_own_messages is False
    finally:
        bus.shutdown()


def test_an_unopenable_channel_is_named_in_the_error():
    # No such interface on any host (and no SocketCAN at all on some): either way the error says which.
    with pytest.raises(OSError, match="channel 'nosuchcan7'"):
        open_bus("socketcan", "nosuchcan7")
