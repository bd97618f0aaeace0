import pytest

from allegro_can_driver.protocol.ids import MessageId, arbitration_id, check_device_id, finger_of, split_id

# Wire ids for device 0 from the message table of allegro-v4.md.
WIRE_IDS_DEVICE_0 = {
    MessageId.SERVO_ON: 0x100,
    MessageId.SERVO_OFF: 0x104,
    MessageId.SET_TORQUE_0: 0x180,
    MessageId.SET_TORQUE_1: 0x184,
    MessageId.SET_TORQUE_2: 0x188,
    MessageId.SET_TORQUE_3: 0x18C,
    MessageId.SET_PERIODIC_READ: 0x204,
    MessageId.CONFIG: 0x1A0,
    MessageId.INFORMATION: 0x200,
    MessageId.SERIAL: 0x220,
    MessageId.POSITION_0: 0x080,
    MessageId.POSITION_1: 0x084,
    MessageId.POSITION_2: 0x088,
    MessageId.POSITION_3: 0x08C,
    MessageId.IMU: 0x0C0,
    MessageId.TEMPERATURE_0: 0x0E0,
    MessageId.TEMPERATURE_3: 0x0EC,
    MessageId.STATUS: 0x040,
}


@pytest.mark.parametrize(("message_id", "wire"), WIRE_IDS_DEVICE_0.items())
def test_wire_ids_match_the_protocol_table(message_id, wire):
    assert arbitration_id(message_id, 0) == wire
    assert split_id(wire) == (message_id, 0)


@pytest.mark.parametrize("device", [0, 1, 2, 3])
def test_device_id_goes_into_the_low_two_bits(device):
    wire = arbitration_id(MessageId.SET_TORQUE_2, device)
    assert wire == 0x188 | device
    assert split_id(wire) == (MessageId.SET_TORQUE_2, device)


@pytest.mark.parametrize("bad", [-1, 4, 1.0, True, "0"])
def test_bad_device_ids_are_refused(bad):
    with pytest.raises(ValueError, match="device id"):
        check_device_id(bad)


def test_message_ids_beyond_eleven_bits_are_refused():
    with pytest.raises(ValueError, match="11-bit"):
        arbitration_id(0x200, 0)


def test_finger_of_per_finger_ids():
    assert finger_of(MessageId.POSITION_2, MessageId.POSITION_0) == 2
    with pytest.raises(ValueError, match="per-finger"):
        finger_of(MessageId.IMU, MessageId.POSITION_0)
