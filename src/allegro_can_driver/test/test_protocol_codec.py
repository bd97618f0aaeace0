import can
import pytest

from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.codec import DecodeError, FrameDecoder, decode
from allegro_can_driver.protocol.ids import MessageId


def _frame(can_id, data=b"", remote=False, extended=False, dlc=None):
    return can.Message(
        arbitration_id=can_id,
        data=None if remote else data,
        is_remote_frame=remote,
        is_extended_id=extended,
        dlc=len(data) if dlc is None else dlc,
    )


# ---- vectors from the protocol table ------------------------------------------------------------
def test_servo_on_off_are_empty_frames():
    on, off = codec.encode_servo_on(), codec.encode_servo_off()
    assert (on.arbitration_id, on.dlc, bytes(on.data)) == (0x100, 0, b"")
    assert (off.arbitration_id, off.dlc, bytes(off.data)) == (0x104, 0, b"")
    assert not on.is_extended_id


def test_set_torque_is_four_int16_little_endian():
    msg = codec.encode_set_torque(2, [1, -1, 300, -32768])
    assert msg.arbitration_id == 0x188
    assert bytes(msg.data) == bytes.fromhex("0100ffff2c010080")


def test_set_periodic_read_vendor_and_manual_lengths():
    msg = codec.encode_set_periodic_read(3, 0, 1000)
    assert msg.arbitration_id == 0x204
    assert bytes(msg.data) == bytes.fromhex("03000000e803")
    long = codec.encode_set_periodic_read(3, 0, 0, 100, length=8)
    assert bytes(long.data) == bytes.fromhex("0300000000006400")
    with pytest.raises(ValueError, match="8-byte"):
        codec.encode_set_periodic_read(3, 0, 0, 100, length=6)


def test_requests_are_remote_frames_with_dlc_0_as_the_vendor_sends_them():
    info = codec.encode_request(MessageId.INFORMATION)
    serial = codec.encode_request(MessageId.SERIAL, device_id=1)
    position = codec.encode_request(MessageId.POSITION_2)
    assert (info.arbitration_id, info.is_remote_frame, info.dlc) == (0x200, True, 0)
    assert (serial.arbitration_id, serial.is_remote_frame, serial.dlc) == (0x221, True, 0)
    assert (position.arbitration_id, position.is_remote_frame, position.dlc) == (0x088, True, 0)


def test_a_request_with_any_dlc_is_decoded_as_the_request():
    # Vendor traffic uses DLC 0; other hosts send the answer's length. Both are the same request.
    for dlc in (0, 7, 8):
        assert decode(_frame(0x200, remote=True, dlc=dlc)) == codec.Request(MessageId.INFORMATION)
    with pytest.raises(ValueError, match="RTR"):
        codec.encode_request(MessageId.SET_TORQUE_0)


def test_decode_position_vector():
    frame = decode(_frame(0x08C, bytes.fromhex("e80318fc0000ff7f")))
    assert frame == codec.Position(3, (1000, -1000, 0, 32767))


def test_decode_information_vector():
    frame = decode(_frame(0x200, bytes.fromhex("0004020100e711")))
    assert frame == codec.Information(0x0400, 0x0102, True, -25, codec.StatusBits(0x11))
    assert frame.status.servo_on
    assert frame.status.palm_high_temperature
    assert frame.status.faults == ("palm_high_temperature",)


def test_decode_temperature_is_four_int8_not_one_int32():
    frame = decode(_frame(0x0E4, bytes([30, 31, 0xFE, 127])))
    assert frame == codec.Temperature(1, (30, 31, -2, 127))


def test_status_bits():
    bits = decode(_frame(0x040, bytes([0b11110]))).bits
    assert not bits.servo_on
    assert bits.faults == (
        "joint_high_temperature",
        "throttling_or_internal_fault",
        "joint_comm_timeout",
        "palm_high_temperature",
    )


def test_decode_serial_strips_padding():
    assert decode(_frame(0x220, b"AH4R0123")) == codec.Serial("AH4R0123")
    assert decode(_frame(0x220, b"SN12\0\0\0\0")) == codec.Serial("SN12")


# ---- round trips, both directions ------------------------------------------------------------
@pytest.mark.parametrize("device", [0, 3])
def test_round_trips_of_every_frame(device):
    cases = [
        (codec.encode_servo_on(device), codec.ServoOn()),
        (codec.encode_servo_off(device), codec.ServoOff()),
        (codec.encode_set_torque(1, [5, -6, 7, -8], device), codec.SetTorque(1, (5, -6, 7, -8))),
        (codec.encode_set_periodic_read(3, 0, 500, device_id=device), codec.SetPeriodicRead(3, 0, 500, 0)),
        (codec.encode_set_periodic_read(3, 1, 2, 4, device_id=device, length=8), codec.SetPeriodicRead(3, 1, 2, 4)),
        (codec.encode_request(MessageId.POSITION_2, device), codec.Request(MessageId.POSITION_2)),
        (codec.encode_position(0, [1, 2, 3, -4], device), codec.Position(0, (1, 2, 3, -4))),
        (codec.encode_temperature(3, [40, 41, -5, 0], device), codec.Temperature(3, (40, 41, -5, 0))),
        (codec.encode_status(0x09, device), codec.Status(codec.StatusBits(0x09))),
        (
            codec.encode_information(0x400, 0x101, False, 35, 1, device_id=device),
            codec.Information(0x400, 0x101, False, 35, codec.StatusBits(1)),
        ),
        (codec.encode_serial("EMU1", device), codec.Serial("EMU1")),
        (codec.encode_imu([0, 0, 0, 16384], device), codec.Imu((0, 0, 0, 16384))),
    ]
    for msg, expected in cases:
        assert msg.arbitration_id & 0x3 == device
        assert decode(msg, device) == expected


def test_there_is_no_encoder_for_the_config_message():
    # Never send 0x068 (it rewrites the non-volatile device id): the codec cannot build it.
    assert not [name for name in dir(codec) if name.startswith("encode") and "config" in name.lower()]
    assert decode(_frame(0x1A0, b"\x01\x02")) == codec.Config(b"\x01\x02")


# ---- malformed frames ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("msg", "reason"),
    [
        (_frame(0x080, b"\x00" * 7), "wrong_length"),
        (_frame(0x0E0, b"\x00" * 8), "wrong_length"),
        (_frame(0x188, b"\x00" * 6), "wrong_length"),
        (_frame(0x204, b"\x00" * 4), "wrong_length"),
        (_frame(0x100, b"\x00"), "wrong_length"),
        (_frame(0x3FC, b"\x00" * 8), "unknown_id"),
        (_frame(0x0E0 + 0x10 * 4, b""), "unknown_id"),
        (_frame(0x081, b"\x00" * 8), "other_device"),
        (_frame(0x080, b"\x00" * 8, extended=True), "extended_id"),
        (_frame(0x180, remote=True, dlc=8), "unexpected_remote"),
        (_frame(0x200, bytes.fromhex("0004020107e711")), "out_of_range"),
        (_frame(0x220, b"\xff" * 8), "out_of_range"),
    ],
)
def test_malformed_frames_are_rejected_with_a_reason(msg, reason):
    with pytest.raises(DecodeError, match=rf"^{reason}: .") as info:
        decode(msg)
    assert info.value.reason == reason
    assert reason in codec.DECODE_REASONS


def test_frame_decoder_counts_and_never_raises():
    decoder = FrameDecoder(0)
    frames = [
        _frame(0x080, b"\x00" * 8),
        _frame(0x080, b"\x00" * 3),
        _frame(0x3FC, b""),
        _frame(0x3FC, b""),
        can.Message(arbitration_id=0x20000080, is_error_frame=True),
    ]
    decoded = [decoder.decode(f) for f in frames]
    assert decoded[0] == codec.Position(0, (0, 0, 0, 0))
    assert decoded[1:] == [None] * 4
    assert decoder.decoded == 1
    assert decoder.rejected == {"wrong_length": 1, "unknown_id": 2, "error_frame": 1}
    assert decoder.last_error == "error_frame: CAN error frame"  # the last frame's reason and detail


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: codec.encode_set_torque(4, [0, 0, 0, 0]), "finger"),
        (lambda: codec.encode_set_torque(0, [0, 0, 0, 40000]), "int16"),
        (lambda: codec.encode_set_torque(0, [0, 0, 0]), "4 values"),
        (lambda: codec.encode_set_periodic_read(70000), "65535"),
        (lambda: codec.encode_serial("TOO-LONG-SERIAL"), "8 ASCII"),
        (lambda: codec.encode_temperature(0, [200, 0, 0, 0]), "int8"),
    ],
)
def test_encoders_refuse_values_that_do_not_fit(build, match):
    with pytest.raises(ValueError, match=match):
        build()
