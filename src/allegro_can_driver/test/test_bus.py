import pytest

from allegro_can_driver.bus import FORBIDDEN_INTERFACES, MULTICAST_EXAMPLE, open_bus


def test_network_multicast_interfaces_are_never_opened():
    assert FORBIDDEN_INTERFACES, "python-can's multicast interface should be in the refused set"
    for name in FORBIDDEN_INTERFACES:
        with pytest.raises(ValueError, match="not allowed"):
            open_bus(name, "239.0.0.1")
    assert MULTICAST_EXAMPLE in FORBIDDEN_INTERFACES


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
