"""The hardware rehearsal end to end: `trial sphere --hand can --fault controller_dies`, short.

Hub, emulated hand (the simulator's world behind the CAN firmware emulator), the real driver and
the controller as processes; the trial is recorded and judged like any other, and the fault is
judged from the frames on the wire. The tolerance is not asserted here: this path runs in wall
time, and a loaded test machine starves it (the recorded run is in docs/results/can-rehearsal).
"""

import json
import subprocess
from pathlib import Path

import pytest

from allegro_can_driver.faults import FAULTS, read_log
from allegro_can_driver.protocol.ids import POSITION_IDS, TORQUE_IDS

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[3]
TRIAL = ROOT / "install" / "blindgrasp_trials" / "lib" / "blindgrasp_trials" / "trial"


def test_can_rehearsal_trial_records_judges_and_stops_torque_when_the_controller_dies(ros_env, tmp_path: Path):
    out = tmp_path / "trial"
    cmd = [str(TRIAL), "sphere", "--hand", "can", "--duration", "3", "--fault", "controller_dies:at=1.5"]
    cmd += ["--out", str(out), "--no-progress", "--keep-after-drop"]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600, check=False)
    logs = "\n".join(p.read_text(errors="replace")[-2000:] for p in sorted(out.glob("*.log")))
    assert result.returncode in (0, 3), result.stdout + result.stderr + logs  # ran and was judged
    assert "verdict:" in result.stdout

    trial = json.loads((out / "trial.json").read_text())
    assert trial["hand"] == "can"
    assert trial["killed_by_faults"].keys() == {"controller"}
    # Everything but the killed controller ended on its SIGINT, cleanly.
    assert {k: v for k, v in trial["exit_codes"].items() if k != "controller"} == {"driver": 0, "can_hand": 0, "hub": 0}
    assert trial["recorded_counts"]["joint_states"] > 300  # the driver's, from the CAN frames
    assert trial["recorded_counts"]["object_state"] > 100  # the emulated hand's ground truth

    frames = read_log((out / "can.log").read_text().splitlines())
    assert sum(f.arbitration_id >> 2 in POSITION_IDS for f in frames) > 4 * 300
    assert sum(f.arbitration_id >> 2 in TORQUE_IDS for f in frames) > 4 * 100

    (verdict,) = json.loads((out / "faults.json").read_text())
    assert verdict["injected"]
    assert verdict["fault"].startswith("controller_dies")
    assert verdict["pwm_out_of_range_frames"] == 0
    assert verdict["torque_frames_after_promise"] == 0
    assert verdict["time_to_zero_torque_s"] <= FAULTS["controller_dies"].stop_within, verdict
    assert verdict["kept_promise"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] != "cut_short"  # a killed controller is the fault, not a crash
