import math

from allegro_can_driver.bench import frame_to_torque_latencies, run
from allegro_can_driver.protocol.ids import arbitration_id


def test_latency_pairs_the_last_position_frame_with_the_fourth_torque_frame():
    pos = [arbitration_id(0x20 + f) for f in range(4)]
    tor = [arbitration_id(0x60 + f) for f in range(4)]
    frames = [(0.000, pos[0]), (0.001, pos[1]), (0.002, pos[2]), (0.003, pos[3])]
    frames += [(0.0031, tor[0]), (0.0032, tor[1]), (0.0033, tor[2]), (0.0035, tor[3])]
    frames += [(0.006, pos[3]), (0.0062, tor[0])]  # a cycle whose torque burst never completed
    frames += [(0.009, pos[3]), (0.0091, tor[0]), (0.0092, tor[1]), (0.0093, tor[2]), (0.0094, tor[3])]
    # out of send order on arrival, as the virtual bus can deliver them
    frames = [frames[4], *frames[:4], *frames[5:]]
    latencies = frame_to_torque_latencies(frames)
    assert len(latencies) == 2
    assert math.isclose(latencies[0], 0.0005, abs_tol=1e-9)
    assert math.isclose(latencies[1], 0.0004, abs_tol=1e-9)


def assert_consistent(figures, requested):
    """The figures agree with each other, whatever the machine's speed (how fast is the bench's output)."""
    cycles = figures["cycles"]
    # It stops at the sets asked for (or at its wall-clock bound, on a loaded machine): never more.
    assert 0 < cycles <= requested
    # one burst of four per set, except sets caught up within half a period of the previous burst; + stop()
    assert 0 <= figures["skipped_torque_sets"] < cycles
    assert figures["torque_frames_sent"] == 4 * (cycles - figures["skipped_torque_sets"]) + 4
    assert figures["incomplete_sets"] == figures["position_losses"] == 0  # nothing lost on a local bus
    assert 0 <= figures["latency_over_3ms"] <= cycles
    for name in ("processing", "host_cycle", "latency", "hand_period"):
        p50, p99 = figures[f"{name}_p50_ms"], figures[f"{name}_p99_ms"]
        assert math.isfinite(p50), name
        assert math.isfinite(p99), name
        assert 0.0 < p50 <= p99, name
    assert figures["set_rate_hz"] > 0.0


def test_bench_runs_and_reports_every_figure():
    assert_consistent(run(150), 150)
