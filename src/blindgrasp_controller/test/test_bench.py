"""The benchmark runs and prints both laws' figures (its numbers are not asserted: shared machine)."""

from __future__ import annotations

from blindgrasp_controller.bench import main


def test_bench_prints_p50_and_p99_for_both_laws(capsys):
    main(["--cycles", "30", "--warmup", "5"])
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [line for line in lines if "p50" in line]
    assert len(rows) == 4
    for law in ("proposed", "conventional"):
        assert sum(line.startswith(law) for line in rows) == 2
    for row in rows:
        assert row.count("%") == 4
        assert "p99" in row
