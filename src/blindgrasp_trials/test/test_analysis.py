import json
from pathlib import Path

import numpy as np
import pytest

from allegro_description import JOINT_NAMES
from blindgrasp_trials.analysis.trial import analyse_bag, markdown_table, summary_text
from blindgrasp_trials.bags.bagfile import TrialBagWriter, make_typestore
from blindgrasp_trials.cli import report_main

# A posture with the index, middle and thumb tips spread around a grasp (not collinear).
Q_GRASP = np.array([0.1, 0.8, 0.6, 0.5, 0.0, 0.8, 0.6, 0.5, 0.0, 1.2, 1.2, 1.0, 1.2, 0.4, 0.5, 0.6])


def _joint_states_only_bag(path: Path) -> None:
    """What `ros2 bag record joint_states` gives on hardware: no controller_state, no ground truth."""
    store = make_typestore()
    T = store.types
    with TrialBagWriter(path, topics={"joint_states": "sensor_msgs/msg/JointState"}, typestore=store) as bag:
        for k in range(300):
            t = 5.0 + 0.003 * k
            q = Q_GRASP.copy()
            q[0] += 0.1 * min(1.0, k / 100)  # index abduction moves, then stops
            stamp = T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=round((t - int(t)) * 1e9))
            msg = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
                name=list(JOINT_NAMES),
                position=q,
                velocity=np.zeros(16),
                effort=np.full(16, 0.1),
            )
            bag.write_message("joint_states", int(t * 1e9), msg)


def test_hardware_bag_recomputes_the_virtual_frame_from_joint_states(tmp_path: Path) -> None:
    from blindgrasp_controller.hand_model import HandModel
    from blindgrasp_controller.law import virtual_frame

    bag = tmp_path / "hw"
    _joint_states_only_bag(bag)
    metrics, data = analyse_bag(bag, tmp_path / "out", delta=[0.0] * 6, tolerance=[0.008] * 3 + [0.06] * 3)
    assert metrics["virtual_frame_source"] == "joint_states (recomputed)"
    q_end = Q_GRASP.copy()
    q_end[0] += 0.1
    x_end = virtual_frame(HandModel().fingertip_positions(q_end)[[0, 1, 3]])
    assert data.controller is not None
    np.testing.assert_allclose(data.controller.x[-1], x_end, atol=1e-12)
    # Regulation to x(0): the final error is the frame's motion caused by the index abduction.
    np.testing.assert_allclose(metrics["virtual_frame"]["final_error"], x_end - data.controller.x[0], atol=1e-9)
    assert metrics["object"] is None
    assert metrics["torque"]["source"] == "joint_states.effort"
    written = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert written["virtual_frame"]["samples"] == 300
    assert (tmp_path / "out" / "errors.png").is_file()
    assert "no ground truth" in summary_text(metrics)


def test_report_cli_on_our_bag_writes_metrics_next_to_it(tmp_path: Path, synthetic_bag, capsys) -> None:
    trial = tmp_path / "trial"
    synthetic_bag(trial / "bag")
    assert report_main([str(trial)]) == 0
    out = capsys.readouterr().out
    assert "virtual frame final" in out
    m = json.loads((trial / "metrics.json").read_text())
    assert m["virtual_frame"]["settling_time"] == pytest.approx(0.2 * np.log(10), abs=0.004)
    assert {p.name for p in trial.glob("*.png")} == {"errors.png", "torques.png", "contacts.png"}


def test_report_cli_refuses_what_is_not_a_bag(tmp_path: Path, capsys) -> None:
    assert report_main([str(tmp_path)]) == 2
    assert report_main([str(tmp_path / "missing")]) == 2
    assert "no such directory" in capsys.readouterr().err


def test_markdown_table_marks_failed_runs(tmp_path: Path, synthetic_bag) -> None:
    synthetic_bag(tmp_path / "bag")
    metrics, _ = analyse_bag(tmp_path / "bag")
    table = markdown_table([("ok run", metrics, "a"), ("broken run", None, "b")], ["converges", "drops"])
    lines = table.strip().splitlines()
    assert len(lines) == 4
    assert "| ok run | converges | no |" in lines[2]
    assert "run failed: see b" in lines[3]


def test_report_of_a_suite_directory_writes_table_and_figure(tmp_path: Path, synthetic_bag, capsys) -> None:
    from blindgrasp_trials.campaigns.suites import get_suite

    suite_dir = tmp_path / "my-run"
    (suite_dir).mkdir()
    (suite_dir / "suite.json").write_text(json.dumps({"suite": "paper-demos"}))
    names = [t.name for t in get_suite("paper-demos").trials]
    synthetic_bag(suite_dir / names[0] / "bag")
    synthetic_bag(suite_dir / names[1] / "bag")
    (suite_dir / names[2]).mkdir()  # a trial that failed before recording anything
    assert report_main([str(suite_dir)]) == 0
    text = (suite_dir / "summary.md").read_text()
    assert "# suite paper-demos" in text
    assert text.count("| demo ") == 3
    assert "run failed" in text
    assert (suite_dir / "comparison.png").is_file()
    assert "summary.md" in capsys.readouterr().out


def test_report_compare_overlays_runs(tmp_path: Path, synthetic_bag) -> None:
    synthetic_bag(tmp_path / "a" / "bag")
    synthetic_bag(tmp_path / "b" / "bag")
    figure = tmp_path / "cmp.png"
    assert report_main([str(tmp_path / "a"), str(tmp_path / "b"), "--compare", str(figure), "--component", "5"]) == 0
    assert figure.is_file()
    assert figure.with_suffix(".md").read_text().count("| no |") == 2


def test_summary_tells_recording_loss_from_skipped_controller_cycles(tmp_path: Path, synthetic_bag) -> None:
    # The controller answers none of 20 ticks (both of its topics have the gap); 3 joint states and
    # one controller state that were published are missing in the bag.
    lost = {"joint_states": (50, 51, 380), "controller_state": (200,)}
    synthetic_bag(tmp_path / "bag", skipped=range(300, 320), lost=lost)
    metrics, _ = analyse_bag(tmp_path / "bag")
    text = summary_text(metrics)
    assert "missing in gaps" not in text  # was "44 samples missing in gaps": the 20 skipped ticks twice
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("recorded:"))
    assert "lost in the recording: 4 messages (joint_states 3, controller_state 1)" in line
    assert "the controller skipped 20 ticks (not answered by it, not a recording loss)" in line
    assert metrics["recording_loss"]["lost"] == {"joint_states": 3, "object_state": 0, "contact_state": 0,
                                                 "clock": 0, "controller_state": 1, "effort_commands": 0}  # fmt: skip
    assert metrics["recording_loss"]["controller_skipped_cycles"] == 20


def test_summary_and_table_say_a_trial_was_cut_short_by_a_crash(tmp_path: Path, synthetic_bag) -> None:
    crash = {"process": "controller", "exit_code": -11, "signal": "SIGSEGV", "sim_time": 1.0,
             "description": "was killed by SIGSEGV (exit code -11)", "time_after_reference": 0.7}  # fmt: skip
    synthetic_bag(tmp_path / "bag", metadata={"crashed": crash})
    metrics, _ = analyse_bag(tmp_path / "bag", tmp_path)
    text = summary_text(metrics)
    assert "verdict: CUT SHORT by a crashed process: controller was killed by SIGSEGV (exit code -11) at 0.70 s" in text
    assert metrics["outcome"] == "cut_short"
    assert metrics["cut_short"] == crash
    assert not metrics["success"]
    assert json.loads((tmp_path / "metrics.json").read_text())["outcome"] == "cut_short"
    table = markdown_table([("demo 1", metrics, "d")])
    assert "| demo 1 (CUT SHORT: controller was killed by SIGSEGV (exit code -11) at 0.70 s) |" in table
