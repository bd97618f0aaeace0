"""`./blindgrasp demo` (the README's main job) and `suite` end to end: verdicts and the files they leave."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from matplotlib.image import imread

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[3]


def _nontrivial_figure(path: Path) -> None:
    image = imread(path)
    assert image.shape[0] > 300, path
    assert image.shape[1] > 500, path
    assert image.std() > 0.01, f"{path} is a blank canvas"


def test_demo_holds_the_sphere_and_leaves_bag_metrics_summary_and_figures(ros_env, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    cmd = [sys.executable, str(ROOT / "blindgrasp"), "demo", "--out", str(out)]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=900, check=False, cwd=ROOT)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    assert "verdict: reached and kept the tolerance" in result.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["outcome"], metrics["success"], metrics["dropped"]) == ("success", True, False)
    assert metrics["trial"]["name"] == "demo1-sphere-0.20kg-rotate"
    assert (out / "bag" / "metadata.yaml").is_file()
    assert sum(p.stat().st_size for p in (out / "bag").glob("*.mcap")) > 100_000
    summary = (out / "summary.txt").read_text()
    assert "verdict: reached and kept the tolerance" in summary
    for name in ("errors.png", "torques.png", "contacts.png"):
        _nontrivial_figure(out / name)


def test_a_suite_restricted_to_one_trial_runs_it_and_writes_the_table(ros_env, tmp_path: Path) -> None:
    out = tmp_path / "suite"
    name = "demo4-sphere-0.20kg-translate"
    cmd = [sys.executable, str(ROOT / "blindgrasp"), "suite", "paper-demos", "--only", name, "--jobs", "1"]
    cmd += ["--out", str(out)]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=900, check=False, cwd=ROOT)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    assert f"  {name}: ok in " in result.stdout
    assert json.loads((out / "suite.json").read_text())["trials"] == [name]
    assert [p.name for p in out.iterdir() if p.is_dir()] == [name]  # only the trial asked for
    metrics = json.loads((out / name / "metrics.json").read_text())
    assert (metrics["outcome"], metrics["success"]) == ("success", True)
    table = (out / "summary.md").read_text()
    assert "# suite paper-demos" in table
    assert "demo 4: sphere 0.20 kg, z 0.04 m" in table
    _nontrivial_figure(out / "comparison.png")
