"""One short real trial end to end: simulator and controller processes, bag, metrics, figures."""

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[3]
TRIAL = ROOT / "install" / "blindgrasp_trials" / "lib" / "blindgrasp_trials" / "trial"


DELTA = (0.0, 0.0, 0.0, 0.0, 0.0, 0.1)
# The short trial lifts 1 cm: it settles within 2.5 s. A 0.1 rad turn of the sphere sticks on the
# joints' static friction for longer than that under the best-known configuration (γ_a from the
# grasp's frame: a pure moment about the frame's z axis; 0.017 rad of it after 5 s in process).
SHORT_DELTA = (0.0, 0.0, 0.01, 0.0, 0.0, 0.0)
TOLERANCE = (0.008, 0.008, 0.008, 0.06, 0.06, 0.06)  # the rotation demo's, the trial's default


def _seconds(stamp) -> float:  # a deserialized builtin_interfaces/Time
    return stamp.sec + 1e-9 * stamp.nanosec


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def test_short_lockstep_trial_end_to_end(ros_env, tmp_path: Path) -> None:
    out = tmp_path / "trial"
    reference = ["--reference", *map(str, SHORT_DELTA), "--ramp", "0.5"]
    cmd = [str(TRIAL), "sphere", "--mass", "0.2", *reference, "--duration", "2.5"]
    # No --domain: the trial claims a free one itself, as a user's run does. No --keep-after-drop:
    # a drop ends the trial, and this one must not drop.
    cmd += ["--out", str(out), "--no-progress"]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600, check=False)
    logs = "\n".join(p.read_text(errors="replace")[-3000:] for p in sorted(out.glob("*.log")))
    # Exit 0 only: reached and kept the tolerance (3 would be "ran, tolerance not kept", or a drop).
    assert result.returncode == 0, result.stdout + result.stderr + logs
    assert "verdict: reached and kept the tolerance" in result.stdout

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
    # Lockstep at 3 ms of simulated time: 2.5 s after the command plus the ~0.5 s start-up hold.
    assert counts["/controller_state"] >= 990, counts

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

    # Judged from the recording itself, not from metrics.json (which must agree): the last 0.5 s of
    # the virtual frame lie inside the tolerance around x(0) + Δr, and the object was never lost.
    with AnyReader([out / "bag"]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        states = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(connections=[by_topic["/controller_state"]])
        ]
        objects = [
            reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=[by_topic["/object_state"]])
        ]
    x_initial = np.array(states[-1].x_initial)
    goal = np.array(states[-1].reference_goal)
    np.testing.assert_allclose(_wrap(goal - x_initial - SHORT_DELTA), 0.0, atol=1e-9)
    end = _seconds(states[-1].header.stamp)
    last = np.array([s.x for s in states if _seconds(s.header.stamp) >= end - 0.5])
    assert len(last) >= 160  # 0.5 s of 3 ms ticks, none lost
    error = np.abs(np.concatenate([last[:, :3] - goal[:3], _wrap(last[:, 3:] - goal[3:])], axis=1))
    assert np.all(error <= np.array(TOLERANCE)), error.max(axis=0)
    assert not any(o.dropped for o in objects)
    assert objects[-1].contacts >= 2
    assert not objects[-1].held

    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["outcome"], metrics["success"], metrics["dropped"]) == ("success", True, False)
    assert metrics["virtual_frame"]["in_tolerance_at_end"] is True
    assert metrics["virtual_frame"]["settling_time"] is not None
    assert metrics["tolerance"] == list(TOLERANCE)
    assert metrics["min_contacts"] >= 2
    assert metrics["recording_loss"]["lost_total"] == 0
    assert metrics["recording_loss"]["controller_skipped_cycles"] == 0
    assert metrics["virtual_frame"]["duration"] == pytest.approx(2.5, abs=0.05)
    assert 0.0 < metrics["torque"]["peak"] <= 0.65 + 1e-9
    for name in ("errors.png", "torques.png", "contacts.png"):
        assert (out / name).stat().st_size > 10_000, name


def test_a_take_grasp_trial_runs_the_lab_sequence_through_the_nodes(ros_env, tmp_path: Path) -> None:
    """--take-grasp: the hand open at the pre-grasp, POSTURE, GRASP, HOLD by itself, the fixture lets go, TRACK."""
    out = tmp_path / "trial"
    reference = ["--reference", *map(str, DELTA), "--ramp", "0.5"]
    cmd = [str(TRIAL), "sphere", "--take-grasp", *reference, "--duration", "2.5", "--out", str(out), "--no-progress"]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600, check=False)
    logs = "\n".join(p.read_text(errors="replace")[-3000:] for p in sorted(out.glob("*.log")))
    # 0 or 3: it ran (2.5 s is short of the settling of a grasp just taken; no drop is asserted below).
    assert result.returncode in (0, 3), result.stdout + result.stderr + logs
    assert "grasp: GRASP -> HOLD in" in result.stdout
    assert "the controller reported a grasp" in (out / "sim.log").read_text()
    # The controller got the simulator's pre-grasp posture in its table.
    postures = yaml.safe_load((out / "postures.yaml").read_text())["postures"]
    assert {"home", "ready", "open", "pregrasp"} <= set(postures)
    trial = json.loads((out / "trial.json").read_text())
    np.testing.assert_allclose(postures["pregrasp"], trial["pregrasp"]["q"])
    assert trial["sim_parameters"]["start"] == "open"

    with AnyReader([out / "bag"]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        modes = [
            (_seconds(m.header.stamp), m.mode)
            for m in (
                reader.deserialize(raw, c.msgtype)
                for c, _, raw in reader.messages(connections=[by_topic["/controller_state"]])
            )
        ]
        held = [
            (_seconds(m.header.stamp), m.held, m.dropped)
            for m in (
                reader.deserialize(raw, c.msgtype)
                for c, _, raw in reader.messages(connections=[by_topic["/object_state"]])
            )
        ]
    # OFF, POSTURE, GRASP, HOLD, TRACK in that order, each once.
    sequence = [mode for i, (_, mode) in enumerate(modes) if i == 0 or mode != modes[i - 1][1]]
    assert sequence == [0, 3, 5, 1, 2], sequence
    metrics = json.loads((out / "metrics.json").read_text())
    taken = metrics["grasp_taken"]
    t_hold = next(t for t, mode in modes if mode == 1)
    assert taken["hold_time"] == pytest.approx(t_hold)
    assert 0.3 < taken["grasp_time"] < 2.0
    # The fixture held the object until the grasp was reported, and let go hold_time (0.5 s) after it.
    t_free = next(t for t, h, _ in held if not h)
    assert t_free == pytest.approx(t_hold + 0.5, abs=0.01)
    assert all(h for t, h, _ in held if t < t_hold)
    assert taken["release_time"] == pytest.approx(t_free)
    assert all(taken["squeeze_at_hold"][f] > 0.5 for f in ("index", "middle", "thumb"))
    assert not any(d for _, _, d in held)
    assert metrics["outcome"] in ("success", "tolerance_not_kept"), metrics["outcome"]
    assert metrics["dropped"] is False
    assert metrics["min_contacts"] == 3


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
