"""One short real trial end to end: simulator and controller processes, bag, metrics, figures."""

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[3]
TRIAL = ROOT / "install" / "blindgrasp_trials" / "lib" / "blindgrasp_trials" / "trial"


def test_short_lockstep_trial_end_to_end(ros_env, tmp_path: Path) -> None:
    out = tmp_path / "trial"
    reference = ["--reference", "0", "0", "0", "0", "0", "0.1", "--ramp", "0.5"]
    cmd = [str(TRIAL), "sphere", "--mass", "0.2", *reference, "--duration", "1.5"]
    # No --domain: the trial claims a free one itself, as a user's run does.
    cmd += ["--out", str(out), "--no-progress", "--keep-after-drop"]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600, check=False)
    logs = "\n".join(p.read_text(errors="replace")[-3000:] for p in sorted(out.glob("*.log")))
    assert result.returncode in (0, 3), result.stdout + result.stderr + logs

    # The bag: rosbag2 MCAP, metadata version 9, trial metadata in custom_data.
    info = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    spec = json.loads(info["custom_data"]["blindgrasp.spec"])
    assert spec["scenario"] == "sphere"
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    for topic in (
        "/joint_states",
        "/effort_commands",
        "/controller_state",
        "/object_state",
        "/contact_state",
        "/clock",
    ):
        assert counts[topic] > 0, counts
    # At 333 Hz, 1.5 s after the command plus the start-up hold: at least 500 control cycles.
    assert counts["/controller_state"] >= 500, counts

    # Readable by a plain rosbags AnyReader (types rebuilt from the bag).
    with AnyReader([out / "bag"]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/controller_state")
        _, _, raw = next(iter(reader.messages(connections=[conn])))
        assert reader.deserialize(raw, conn.msgtype).controller == "proposed"

    # The service sequence as a user would run it: HOLD through the simulator's start-up hold, the
    # reference one tick after the release, then TRACK.
    t0 = json.loads(info["custom_data"]["blindgrasp.reference_time"])
    release = json.loads(info["custom_data"]["blindgrasp.release_time"])
    assert t0 == pytest.approx(release)
    assert 0.45 <= t0 <= 0.55  # the sphere scenario's 0.5 s hold
    with AnyReader([out / "bag"]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/controller_state")
        modes = []
        for _, _, raw in reader.messages(connections=[conn]):
            msg = reader.deserialize(raw, conn.msgtype)
            modes.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, msg.mode))
    assert all(mode == 1 for t, mode in modes if 0.01 < t < t0 - 1e-6)
    assert all(mode == 2 for t, mode in modes if t > t0 + 0.0035)

    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("virtual_frame", "object", "torque", "dropped", "min_contacts", "tolerance", "goal"):
        assert key in metrics
    assert metrics["virtual_frame"]["duration"] == pytest.approx(1.5, abs=0.05)
    assert metrics["torque"]["peak"] <= 0.65 + 1e-9
    assert (out / "errors.png").is_file()
    assert (out / "torques.png").is_file()
    assert "verdict" in result.stdout


def _child_pid(parent: int, executable: str) -> int | None:
    """PID of the parent's child process whose command line runs ``executable``."""
    children = Path(f"/proc/{parent}/task/{parent}/children")
    for pid in children.read_text().split() if children.exists() else []:
        with contextlib.suppress(OSError):
            if executable in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
                return int(pid)
    return None


def test_a_crashed_controller_cuts_the_trial_short(ros_env, tmp_path: Path) -> None:
    out = tmp_path / "trial"
    # 60 s of simulated time: the trial is still running when the controller is killed.
    cmd = [str(TRIAL), "sphere", "--duration", "60", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed = None
    try:
        log = out / "controller.log"
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and "set_mode: TRACK" in log.read_text(errors="replace"):
                break
            time.sleep(0.1)
        time.sleep(1.0)  # TRACK was answered: the manipulation is under way
        killed = _child_pid(proc.pid, "lib/blindgrasp_controller/controller")
        assert killed is not None, "the controller process was not found"
        os.kill(killed, signal.SIGKILL)  # a crash the runner did not cause
        output, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 4, output
    assert "CUT SHORT by a crashed process: controller was killed by SIGKILL (exit code -9)" in output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "cut_short"
    assert metrics["success"] is False
    crash = metrics["cut_short"]
    assert (crash["process"], crash["exit_code"], crash["signal"]) == ("controller", -9, "SIGKILL")
    assert 0.0 <= crash["time_after_reference"] < 60.0
    # The partial recording is kept and judged; the bag says why it ends early.
    info = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(info["custom_data"]["blindgrasp.crashed"])["process"] == "controller"
    assert json.loads(info["custom_data"]["blindgrasp.exit_codes"])["controller"] == -9
    assert metrics["virtual_frame"]["samples"] > 0
