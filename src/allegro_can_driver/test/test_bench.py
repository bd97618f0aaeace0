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


def test_bench_runs_and_reports_every_figure():
    figures = run(150)
    assert figures["cycles"] >= 150
    # one burst of four per set, except sets caught up within half a period of the previous burst; + stop()
    assert figures["torque_frames_sent"] == 4 * (figures["cycles"] - figures["skipped_torque_sets"]) + 4
    assert figures["skipped_torque_sets"] < figures["cycles"] / 2
    for key in ("processing_p50_ms", "processing_p99_ms", "latency_p50_ms", "latency_p99_ms", "host_cycle_p50_ms"):
        assert math.isfinite(figures[key]), key
        assert figures[key] > 0.0, key
    assert figures["processing_p50_ms"] <= figures["processing_p99_ms"]
