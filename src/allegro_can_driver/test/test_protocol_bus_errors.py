from allegro_can_driver.protocol.bus_errors import BusState, error_classes, next_bus_state

# Vectors as SocketCAN delivers them (linux/can/error.h); the CAN_ERR_FLAG bit is not part of the id here.
CRTL_TX_PASSIVE = (0x004, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]))
CRTL_RX_WARNING = (0x004, bytes([0, 0x04, 0, 0, 0, 0, 0, 0]))
CRTL_ACTIVE = (0x004, bytes([0, 0x40, 0, 0, 0, 0, 0, 0]))
BUS_OFF = (0x040, bytes(8))
RESTARTED = (0x100, bytes(8))
NO_ACK = (0x020 | 0x008, bytes(8))


def test_controller_state_sequence():
    state = BusState.ACTIVE
    state = next_bus_state(state, *CRTL_RX_WARNING)
    assert state is BusState.WARNING
    state = next_bus_state(state, *CRTL_TX_PASSIVE)
    assert state is BusState.PASSIVE
    state = next_bus_state(state, *BUS_OFF)
    assert state is BusState.BUS_OFF
    assert next_bus_state(state, *NO_ACK) is BusState.BUS_OFF  # says nothing about the state
    state = next_bus_state(state, *RESTARTED)
    assert state is BusState.ACTIVE
    assert next_bus_state(BusState.PASSIVE, *CRTL_ACTIVE) is BusState.ACTIVE


def test_error_classes_are_named():
    assert error_classes(0x020 | 0x008) == ("protocol", "no_ack")
    assert error_classes(0x040) == ("bus_off",)
    assert error_classes(0) == ()
