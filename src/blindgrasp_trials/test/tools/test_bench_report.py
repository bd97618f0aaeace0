"""tools/bench_report.py: the long synthetic bag and the report run it measures."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from blindgrasp_trials.bags.bagfile import read_trial


def test_the_synthetic_bag_is_a_trial_that_report_judges(bench_report, tmp_path: Path) -> None:
    trial = tmp_path / "trial"
    size = bench_report.write_long_bag(trial, seconds=1.0)
    assert size == sum(p.stat().st_size for p in (trial / "bag").iterdir())
    info = yaml.safe_load((trial / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts["/joint_states"] == counts["/controller_state"] == counts["/clock"] == 333
    assert counts["/diagnostics"] == 1
    data = read_trial(trial / "bag")
    assert data.controller is not None
    assert data.controller.cycle is not None
    assert data.controller.cycle[0] == 1
    result = bench_report.measure(trial, traced=False)
    assert result["exit_code"] == 0
    assert set(result) == {"exit_code", "seconds", "rss_after_imports", "peak_rss"}
    metrics = json.loads((trial / "metrics.json").read_text())
    assert metrics["recording_loss"]["lost_total"] == 0
    assert metrics["recording_loss"]["controller_skipped_cycles"] == 0
    assert {p.name for p in trial.glob("*.png")} == {"errors.png", "torques.png", "contacts.png"}
