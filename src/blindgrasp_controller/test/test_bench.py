"""The benchmark prints both laws' figures, consistent with each other (their size is not asserted: shared machine)."""

from __future__ import annotations

import re

import pytest

from blindgrasp_controller.bench import main

ROW = re.compile(
    r"^(?P<law>proposed|conventional): (?P<what>library step|step \+ message work)\s+"
    r"wall p50\s+(?P<wp50>[\d.]+) us \(\s*(?P<wp50pc>[\d.]+) %\)\s+"
    r"p99\s+(?P<wp99>[\d.]+) us \(\s*(?P<wp99pc>[\d.]+) %\)\s+"
    r"max\s+(?P<wmax>[\d.]+) us \| cpu p50\s+(?P<cp50>[\d.]+) us \(\s*(?P<cp50pc>[\d.]+) %\)\s+"
    r"p99\s+(?P<cp99>[\d.]+) us \(\s*(?P<cp99pc>[\d.]+) %\)$"
)


def test_bench_prints_p50_and_p99_for_both_laws(capsys):
    main(["--cycles", "30", "--warmup", "5", "--no-latency"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert "30 steps each, period 3 ms" in lines[0]
    rows = [ROW.match(line) for line in lines[1:]]
    assert all(rows), lines
    assert [(r["law"], r["what"]) for r in rows] == [
        ("proposed", "library step"),
        ("proposed", "step + message work"),
        ("conventional", "library step"),
        ("conventional", "step + message work"),
    ]
    for r in rows:
        # Order statistics of one sample, and each share of the 3 ms period, whatever the machine's speed.
        assert 0.0 < float(r["wp50"]) <= float(r["wp99"]) <= float(r["wmax"])
        assert 0.0 < float(r["cp50"]) <= float(r["cp99"])
        for key in ("wp50", "wp99", "cp50", "cp99"):
            assert float(r[f"{key}pc"]) == pytest.approx(float(r[key]) / 3000.0 * 100.0, abs=0.006)


LATENCY = re.compile(
    r"^joint_states -> effort_commands, (?P<who>.+?)\s+p50\s+(?P<p50>[\d.]+) us\s+p99\s+(?P<p99>[\d.]+) us\s+"
    r"max\s+(?P<max>[\d.]+) us\s+\((?P<answered>\d+) answered, (?P<lost>-?\d+) not\)$"
)


@pytest.mark.integration
def test_the_latency_rows_time_the_echo_and_the_node_in_their_own_processes(ros_domain, capsys, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain))
    main(["--cycles", "10", "--warmup", "5", "--no-messages", "--latency-cycles", "300"])
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [m for m in (LATENCY.match(line) for line in lines) if m]
    assert [r["who"] for r in rows] == ["bare rclpy echo (same QoS and executor)", "controller node, HOLD"], lines
    for r in rows:
        assert 0.0 < float(r["p50"]) <= float(r["p99"]) <= float(r["max"])
        assert int(r["answered"]) + int(r["lost"]) == 300
        assert int(r["lost"]) >= 0  # never more answers counted than states sent
        assert int(r["answered"]) >= 270, r.group(0)  # all but a few answered: the answerers ran the whole time
    ratio = re.search(r"node p99 / echo p99 = ([\d.]+) \(target <= 1.5\); domain (\d+)$", lines[-1])
    assert ratio, lines[-1]
    assert float(ratio[1]) == pytest.approx(float(rows[1]["p99"]) / float(rows[0]["p99"]), abs=0.006)
    assert int(ratio[2]) == ros_domain
