from dataclasses import fields, replace

import numpy as np
import pytest

from blindgrasp_trials.analysis.metrics import (
    AXES,
    MetricsConfig,
    axis_metrics,
    compute_metrics,
    object_frame_error,
    torque_metrics,
    tracking_metrics,
)
from blindgrasp_trials.analysis.rotations import matrix_from_euler_xyz, quaternion_from_matrix
from blindgrasp_trials.bags.trialdata import ContactSeries, ControllerSeries, JointSeries, ObjectSeries, TrialData

DT = 0.003


def test_first_order_step_has_known_times() -> None:
    # e(t) = -Δ exp(-t/τ): inside a band b once t > τ ln(Δ/b); never overshoots.
    t = np.arange(0.0, 5.0, 0.001)
    tau, delta, band = 0.5, 0.6, 0.06
    e = -delta * np.exp(-t / tau)
    m = axis_metrics(t, e, band, delta)
    expected = tau * np.log(delta / band)
    assert m["first_in_tolerance"] == pytest.approx(expected, abs=0.002)
    assert m["settling_time"] == pytest.approx(expected, abs=0.002)
    assert m["overshoot"] == 0.0
    assert m["final"] == pytest.approx(e[-1])
    # Mean of the last second of −Δ e^{−t/τ}.
    exact = -delta * tau * (np.exp(-4.0 / tau) - np.exp(-5.0 / tau)) / 1.0
    assert m["steady_state"] == pytest.approx(exact, rel=0.01)
    assert m["in_tolerance_at_end"]


def test_underdamped_step_overshoot_and_settling() -> None:
    # Second-order step response, ζ = 0.2: overshoot exp(-ζπ/sqrt(1-ζ²)) of the step.
    zeta, wn, delta = 0.2, 6.0, 0.02
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.arange(0.0, 6.0, 0.0005)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    e = delta * (y - 1)  # x - goal
    m = axis_metrics(t, e, 0.05 * delta, delta)
    assert m["overshoot_percent"] == pytest.approx(100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=1e-3)
    assert m["first_in_tolerance"] < m["settling_time"]  # it first passes through the band, then rings
    # Settling time from the envelope: e^{-ζ ωn t} sqrt(1/(1-ζ²)) ≤ 0.05, bounded above by that.
    bound = np.log(0.05 * np.sqrt(1 - zeta**2)) / (-zeta * wn)
    assert 0.7 * bound < m["settling_time"] <= bound + 1e-3
    # Negative steps overshoot the other way; the sign convention is by direction of travel.
    m_neg = axis_metrics(t, -e, 0.05 * delta, -delta)
    assert m_neg["overshoot"] == pytest.approx(m["overshoot"])


def test_regulation_axis_has_no_overshoot_and_ending_outside_never_settles() -> None:
    t = np.linspace(0.0, 3.0, 301)
    e = 0.01 * np.sin(2 * np.pi * t)
    m = axis_metrics(t, e, 0.005, 0.0)
    assert m["overshoot"] is None
    assert m["peak_abs"] == pytest.approx(0.01, rel=1e-3)
    ramp = np.linspace(0.0, 1.0, 301)
    m2 = axis_metrics(t, ramp, 0.5, 0.0)
    assert m2["settling_time"] is None
    assert m2["first_in_tolerance"] == 0.0
    assert not m2["in_tolerance_at_end"]


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        axis_metrics([0.0, 1.0], [0.0, 0.0], 0.0, 1.0)
    with pytest.raises(ValueError, match="equal length"):
        axis_metrics([0.0, 1.0], [0.0], 0.1, 1.0)
    with pytest.raises(ValueError, match="6 finite"):
        MetricsConfig(tolerance=(0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="6 finite"):
        MetricsConfig(goal=(0.0, 0.0, np.nan, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="positive"):
        MetricsConfig(tolerance=(0.1, 0.1, -0.1, 0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="torque_limit"):
        MetricsConfig(torque_limit=float("inf"))
    with pytest.raises(ValueError, match="no samples"):
        tracking_metrics(np.zeros(0), np.zeros((0, 6)), np.ones(6), np.zeros(6))


def test_all_axes_settle_when_the_last_one_does() -> None:
    t = np.arange(0.0, 4.0, DT)
    err = np.zeros((t.size, 6))
    err[:, 2] = -0.02 * np.exp(-t / 0.2)  # settles into 1 mm at 0.2 ln 20 ≈ 0.60 s
    err[:, 5] = -0.6 * np.exp(-t / 0.5)  # into 0.06 rad at 0.5 ln 10 ≈ 1.15 s
    m = tracking_metrics(t, err, [1e-3] * 3 + [0.06] * 3, [0, 0, 0.02, 0, 0, 0.6])
    assert m["axes"]["z"]["settling_time"] == pytest.approx(0.2 * np.log(20), abs=DT)
    assert m["axes"]["yaw"]["settling_time"] == pytest.approx(0.5 * np.log(10), abs=DT)
    assert m["settling_time"] == pytest.approx(0.5 * np.log(10), abs=DT)
    assert m["axes"]["x"]["settling_time"] == 0.0


def test_torque_metrics() -> None:
    tau = np.zeros((100, 16))
    tau[:, 0] = 0.3
    tau[:10, 1] = 0.65  # 10 % of the cycles at the limit
    tau[50, 8] = 5.0  # a ring joint, not part of the manipulation set
    m = torque_metrics(tau, 0.65, joints=(0, 1, 2, 3))
    assert m["peak"] == pytest.approx(0.65)
    assert m["at_limit_fraction"] == pytest.approx(0.1)
    assert m["rms_per_joint"][0] == pytest.approx(0.3)
    assert m["rms"] == pytest.approx(np.sqrt((100 * 0.09 + 10 * 0.65**2) / 400))
    flagged = np.zeros(100, dtype=bool)
    flagged[:25] = True
    assert torque_metrics(tau, 0.65, (0, 1), saturated=flagged)["saturated_fraction"] == pytest.approx(0.25)


def test_object_frame_follows_the_object_rigidly() -> None:
    # The object turns about z around its centre, which is off the grasp centroid: the attached
    # frame's origin must swing around the centre, and its yaw must follow.
    t = np.linspace(0.0, 1.0, 11)
    centre = np.array([0.0, 0.0, 0.1])
    x0 = np.array([0.02, 0.0, 0.1, 0.1, -0.2, 0.3])
    yaw = 0.5 * t
    quats = np.array([[0.0, 0.0, np.sin(y / 2), np.cos(y / 2)] for y in yaw])
    pos = np.tile(centre, (t.size, 1))
    goal = x0.copy()
    goal[5] += 0.5
    err = object_frame_error(t, pos, quats, t0=0.0, x0=x0, goal=goal)
    np.testing.assert_allclose(err[0, :3], x0[:3] - goal[:3], atol=1e-12)
    # At the end the attached point has swung 0.5 rad around the centre.
    swung = centre + 0.02 * np.array([np.cos(0.5), np.sin(0.5), 0.0])
    np.testing.assert_allclose(err[-1, :3], swung - goal[:3], atol=1e-12)
    # Orientation: R = Rz(0.5) R(γ0); compare against that directly.
    r_end = matrix_from_euler_xyz([0, 0, 0.5]) @ matrix_from_euler_xyz(x0[3:])
    goal_r = matrix_from_euler_xyz(goal[3:])
    # Rz(0.5) R(γ0) differs from R(γ0 + 0.5 ẑ) because z is the last XYZ axis: only the error
    # against the matching goal is near zero when γ0 has no roll/pitch.
    assert np.linalg.norm(r_end - goal_r) > 0.01
    x0_flat = x0.copy()
    x0_flat[3:5] = 0.0
    goal_flat = x0_flat.copy()
    goal_flat[5] += 0.5
    err_flat = object_frame_error(t, pos, quats, t0=0.0, x0=x0_flat, goal=goal_flat)
    np.testing.assert_allclose(err_flat[-1, 3:], 0.0, atol=1e-12)


def _synthetic_trial(drop_at: float | None = None) -> tuple[TrialData, np.ndarray]:
    """Virtual frame converges exponentially to a 0.6 rad yaw; the object turns half as much."""
    t_abs = 10.0 + np.arange(0.0, 6.0, DT)  # stack clock; the reference is set at 11 s
    t0 = 11.0
    x0 = np.array([0.01, 0.02, 0.1, 0.0, 0.0, 0.2])
    delta = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.6])
    goal = x0 + delta
    s = np.clip(t_abs - t0, 0.0, None)
    x = np.tile(x0, (t_abs.size, 1))
    x[:, 5] = x0[5] + 0.6 * (1 - np.exp(-s / 0.4))
    ref_goal = np.where((t_abs >= t0)[:, None], goal, x0)
    tol = np.tile([0.008] * 3 + [0.06] * 3, (t_abs.size, 1))
    n = t_abs.size
    ctrl = ControllerSeries(
        t=t_abs,
        x=x,
        reference=ref_goal,
        reference_goal=ref_goal,
        tolerance=tol,
        saturated=(t_abs >= t0) & (t_abs < t0 + 0.3),
        mode=np.where(t_abs >= t0, 2, 1).astype(np.uint8),
        x_initial=np.tile(x0, (n, 1)),
    )
    yaw_obj = 0.3 * (1 - np.exp(-s / 0.4))
    quats = np.array([quaternion_from_matrix(matrix_from_euler_xyz([0, 0, y])) for y in yaw_obj])
    dropped = np.zeros(n, dtype=bool)
    drop_time = np.full(n, -1.0)
    contacts = np.full(n, 3)
    if drop_at is not None:
        dropped = t_abs >= drop_at
        drop_time = np.where(dropped, drop_at, -1.0)
        contacts = np.where(dropped, 0, 3)
    obj = ObjectSeries(
        t=t_abs,
        position=np.tile(x0[:3], (n, 1)),
        quaternion=quats,
        held=t_abs < 10.5,
        dropped=dropped,
        drop_time=drop_time,
        contacts=contacts,
    )
    effort = np.zeros((n, 16))
    effort[:, 0] = 0.2
    effort[t_abs < t0 + 0.3, 1] = 0.65
    cmds = JointSeries(t=t_abs, position=np.zeros((n, 0)), velocity=np.zeros((n, 0)), effort=effort)
    in_contact = np.tile([True, True, False, True], (n, 1))
    contact = ContactSeries(
        t=t_abs, in_contact=in_contact, normal_force=np.where(in_contact, 2.0, 0.0), slip_speed=np.zeros((n, 4))
    )
    data = TrialData(controller=ctrl, commands=cmds, object=obj, contacts=contact, metadata={"reference_time": t0})
    return data, goal


def test_compute_metrics_on_a_synthetic_trial() -> None:
    data, goal = _synthetic_trial()
    m = compute_metrics(data)
    assert m["reference_time"] == 11.0
    np.testing.assert_allclose(m["goal"], goal)
    vf = m["virtual_frame"]
    assert vf["axes"]["yaw"]["first_in_tolerance"] == pytest.approx(0.4 * np.log(10), abs=DT)
    assert vf["settling_time"] == pytest.approx(0.4 * np.log(10), abs=DT)
    assert m["success"]
    # The object turned 0.3 of the 0.6 rad: it stays 0.3 rad short, never in tolerance.
    # The attached frame starts at x(t0) (first controller sample at/after t0, 2 ms late here)
    # and follows the object's rotation from that instant on.
    s0 = m["x_at_reference_time"][5] - 0.2
    expected = m["x_at_reference_time"][5] + (0.3 - 0.5 * s0) - goal[5]
    assert m["object"]["axes"]["yaw"]["final"] == pytest.approx(expected, abs=1e-5)
    assert m["object"]["settling_time"] is None
    assert m["virtual_frame_object_gap_max"][5] == pytest.approx(0.3, abs=3e-3)
    assert m["dropped"] is False
    assert m["min_contacts"] == 3
    assert m["torque"]["saturated_fraction"] == pytest.approx(0.3 / 5.0, abs=0.002)
    assert m["torque"]["at_limit_fraction"] == pytest.approx(0.3 / 5.0, abs=0.002)
    assert m["contacts"]["fingers"]["index"]["normal_force_mean"] == 2.0
    assert set(vf["axes"]) == set(AXES)


def test_a_drop_is_reported_and_fails_the_trial() -> None:
    data, _ = _synthetic_trial(drop_at=12.94)
    m = compute_metrics(data)
    assert m["dropped"] is True
    assert m["drop_time"] == pytest.approx(12.94)
    assert m["drop_time_after_reference"] == pytest.approx(1.94)
    assert not m["success"]
    assert m["object"]["settling_time"] is None
    # Judged up to the drop only.
    assert m["object"]["duration"] == pytest.approx(1.94, abs=DT)
    assert m["contacts"]["min_contacts"] == 3
    assert m["min_contacts"] == 0


def test_reference_time_is_found_without_metadata() -> None:
    data, _ = _synthetic_trial()
    data.metadata = {}
    assert compute_metrics(data)["reference_time"] == pytest.approx(11.0, abs=DT)
    override = compute_metrics(data, MetricsConfig(reference_time=12.0, tolerance=(0.01,) * 6))
    assert override["reference_time"] == 12.0
    assert override["tolerance"] == [0.01] * 6
    # The judgement window ends at t0 + duration (the simulator runs a few ticks past the end).
    windowed = compute_metrics(data, MetricsConfig(duration=2.0))
    assert windowed["virtual_frame"]["duration"] == pytest.approx(2.0, abs=0.004)


def test_missing_controller_series_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="virtual-frame"):
        compute_metrics(TrialData())


def test_lost_samples_are_counted() -> None:
    from blindgrasp_trials.analysis.metrics import recording_gaps

    data, _ = _synthetic_trial()
    assert data.controller is not None
    keep = np.ones(data.controller.t.size, dtype=bool)
    keep[100:110] = False  # ten consecutive samples lost
    keep[500] = False
    c = data.controller
    data.controller = ControllerSeries(
        c.t[keep], c.x[keep], c.reference[keep], c.reference_goal[keep], c.tolerance[keep], c.saturated[keep],
        c.mode[keep], c.x_initial[keep],
    )  # fmt: skip
    gaps = recording_gaps(data)
    assert gaps["controller_state"] == {"samples": int(keep.sum()), "gaps": 2, "missing_estimate": 11}
    assert gaps["object_state"]["gaps"] == 0


def _with_skips_and_losses() -> TrialData:
    """The synthetic trial with 10 ticks the controller skipped and 4 messages lost in recording."""
    data, _ = _synthetic_trial()
    c, cmds = data.controller, data.commands
    assert c is not None
    assert cmds is not None
    n = c.t.size
    skipped = np.zeros(n, dtype=bool)
    skipped[100:110] = True  # the controller answered none of these ticks
    cycle = np.cumsum(~skipped)  # its cycle number counts the states it published
    ctrl_rec = ~skipped
    ctrl_rec[500] = False  # published, lost in recording
    cmd_rec = ~skipped
    cmd_rec[900] = False  # published, lost in recording
    data.controller = ControllerSeries(
        c.t[ctrl_rec], c.x[ctrl_rec], c.reference[ctrl_rec], c.reference_goal[ctrl_rec], c.tolerance[ctrl_rec],
        c.saturated[ctrl_rec], c.mode[ctrl_rec], c.x_initial[ctrl_rec], cycle=cycle[ctrl_rec],
    )  # fmt: skip
    data.commands = JointSeries(cmds.t[cmd_rec], cmds.position[cmd_rec], cmds.velocity[cmd_rec], cmds.effort[cmd_rec])
    joints = np.ones(n, dtype=bool)
    joints[700:702] = False  # two joint states lost in recording
    data.joints = JointSeries(c.t[joints], np.zeros((joints.sum(), 16)), np.zeros((joints.sum(), 16)),
                              np.zeros((joints.sum(), 16)))  # fmt: skip
    return data


def test_skipped_controller_cycles_are_counted_once_and_not_as_recording_loss() -> None:
    from blindgrasp_trials.analysis.metrics import recording_loss

    data = _with_skips_and_losses()
    loss = recording_loss(data)
    assert loss["lost"] == {"joint_states": 2, "object_state": 0, "contact_state": 0, "controller_state": 1,
                            "effort_commands": 1}  # fmt: skip
    assert loss["lost_total"] == 4
    assert loss["controller_skipped_cycles"] == 10
    assert loss["tick"] == pytest.approx(DT)
    m = compute_metrics(data)
    assert m["recording_loss"] == loss
    # The stamp gaps stay as they were: the skipped ticks show in both controller topics.
    assert m["recording"]["controller_state"]["missing_estimate"] == 11
    assert m["recording"]["effort_commands"]["missing_estimate"] == 11


def test_world_topics_published_every_third_tick_are_not_counted_as_lost() -> None:
    """The emulated CAN hand publishes object_state and contact_state every 3rd period (truth_every)."""
    from blindgrasp_trials.analysis.metrics import recording_loss

    data = _with_skips_and_losses()
    assert data.object is not None
    every_third = np.arange(data.object.t.size) % 3 == 0
    every_third[300] = False  # and one of them lost in the recording
    data.object = replace(data.object, **{f.name: getattr(data.object, f.name)[every_third] for f in fields(data.object)
                                           if isinstance(getattr(data.object, f.name), np.ndarray)})  # fmt: skip
    loss = recording_loss(data)
    assert loss["lost"]["object_state"] == 1
    assert loss["lost"]["joint_states"] == 2  # still judged on the tick


def test_without_cycle_numbers_controller_gaps_count_as_lost() -> None:
    from blindgrasp_trials.analysis.metrics import recording_loss

    data = _with_skips_and_losses()
    assert data.controller is not None
    data.controller.cycle = None
    loss = recording_loss(data)
    assert loss["controller_skipped_cycles"] is None
    assert loss["lost"]["controller_state"] == 11
    assert loss["lost"]["effort_commands"] == 1  # the command missing where a controller state is


def test_outcomes_name_a_crash_a_drop_and_a_tolerance_not_kept() -> None:
    crash = {"process": "controller", "exit_code": -11, "signal": "SIGSEGV", "sim_time": 13.8,
             "description": "was killed by SIGSEGV (exit code -11)", "time_after_reference": 2.8}  # fmt: skip
    data, _ = _synthetic_trial()
    ok = compute_metrics(data)
    assert (ok["outcome"], ok["success"], ok["cut_short"]) == ("success", True, None)
    data.metadata = {**data.metadata, "crashed": crash}
    cut = compute_metrics(data)
    assert cut["outcome"] == "cut_short"
    assert cut["cut_short"] == crash
    assert cut["virtual_frame"]["settling_time"] is not None  # settled, but the run did not finish
    assert not cut["success"]
    dropped, _ = _synthetic_trial(drop_at=12.94)
    assert compute_metrics(dropped)["outcome"] == "dropped"
    tight = compute_metrics(_synthetic_trial()[0], MetricsConfig(tolerance=(1e-6,) * 6))
    assert tight["outcome"] == "tolerance_not_kept"


def test_under_the_object_pose_frame_the_verdict_judges_the_object() -> None:
    """The virtual frame settles but the object stays 0.3 rad short: a success blind, a failure with a camera."""
    from blindgrasp_trials.analysis.trial import summary_text

    data, _ = _synthetic_trial()
    blind = compute_metrics(data)
    assert (blind["judged"], blind["task_frame"], blind["success"]) == ("virtual_frame", "fingertips", True)
    data.metadata = {**data.metadata, "spec": {"controller_params": {"task_frame": "object_pose"}}}
    seen = compute_metrics(data)
    assert (seen["judged"], seen["task_frame"]) == ("object", "object_pose")
    assert not seen["success"]
    assert seen["outcome"] == "tolerance_not_kept"
    assert "judged: the object; task frame object_pose" in summary_text(seen)


def test_a_drop_before_the_controllers_next_state_gives_metrics_without_a_frame_object_gap() -> None:
    # A starved controller (the CAN path on a loaded host) reports nothing for 0.2 s after the
    # command while the object drops 0.05 s into it: no frame sample overlaps the judged object.
    data, _ = _synthetic_trial(drop_at=11.05)
    c = data.controller
    keep = (c.t < 11.0) | (c.t > 11.2)
    fields = {f: getattr(c, f) for f in c.__dataclass_fields__}
    data = replace(
        data,
        controller=ControllerSeries(**{f: v if not isinstance(v, np.ndarray) else v[keep] for f, v in fields.items()}),
    )
    m = compute_metrics(data)
    assert m["dropped"] is True
    assert not m["success"]
    assert "virtual_frame_object_gap_max" not in m
    assert m["object"]["in_tolerance_at_end"] is False


def test_object_frame_error_measures_the_angles_from_the_controllers_attitude_base() -> None:
    # attitude_frame grasp: x(0) has γ = 0 and R_0 is the frame's palm orientation; the object turning
    # about the frame's own z axis by 0.3 rad is then the goal (0, 0, 0.3) exactly.
    t = np.linspace(0.0, 1.0, 5)
    base = matrix_from_euler_xyz([3.1, -1.17, 3.1])
    turn = [base @ matrix_from_euler_xyz([0.0, 0.0, 0.3 * s]) @ base.T for s in t]
    quats = np.array([quaternion_from_matrix(r) for r in turn])
    pos = np.tile([0.0, 0.0, 0.1], (t.size, 1))
    x0 = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    goal = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.3])
    err = object_frame_error(t, pos, quats, t0=0.0, x0=x0, goal=goal, base=base)
    np.testing.assert_allclose(err[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(err[0, 3:], [0.0, 0.0, -0.3], atol=1e-9)
    # Read as palm-frame angles the same turn is no (0, 0, 0.3) step.
    assert np.abs(object_frame_error(t, pos, quats, t0=0.0, x0=x0, goal=goal)[-1, 3:]).max() > 0.05
