"""The joint-space modes POSTURE and GRAVITY: torque laws, the posture ramp, limits, refusals, the rate limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from allegro_description.geometry import joint_limits
from allegro_description.postures import PARKED_FINGER
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.hand_model import HandModel
from blindgrasp_controller.law import ControllerConfig, Mode, ProposedController
from blindgrasp_controller.postures import check_posture, default_table, load_table, table_from

DT = CONTROL_PERIOD
ZERO = np.zeros(16)
GRAVITY = np.array([0.0, 0.0, -9.81])


def law(**changes: object) -> ProposedController:
    controller = ProposedController(ControllerConfig(**changes))  # type: ignore[arg-type]
    controller.step(0.0, SPHERE_GRASP, ZERO)
    return controller


def run(controller: ProposedController, t0: float, seconds: float, q: np.ndarray = SPHERE_GRASP):
    """Steps at a fixed measurement; (times, torques (n, 16), infos)."""
    times = t0 + DT * np.arange(1, round(seconds / DT) + 1)
    out = [controller.step(t, q, ZERO) for t in times]
    return times, np.array([tau for tau, _ in out]), [info for _, info in out]


def test_default_table_has_home_ready_open_inside_limits_with_the_ring_parked():
    table = default_table()
    assert {"home", "ready", "open"} <= set(table)
    limits = np.array(joint_limits())
    for name, q in table.items():
        assert q.shape == (16,)
        assert np.all(q >= limits[:, 0]), name
        assert np.all(q <= limits[:, 1]), name
        np.testing.assert_array_equal(q[8:12], PARKED_FINGER)
    # open: index and middle straighter than ready, ready straighter than the formed grasp
    flex = [1, 2, 3, 5, 6, 7]
    assert np.all(table["open"][flex] < table["ready"][flex])
    assert np.all(table["ready"][flex] < SPHERE_GRASP[flex])
    assert table_from("").keys() == table.keys()


def test_posture_tables_are_validated(tmp_path: Path):
    with pytest.raises(ValueError, match="outside its limits"):
        check_posture("bad", [2.0] + [0.0] * 11 + [0.5, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="16 joint angles"):
        check_posture("short", [0.0] * 15)
    with pytest.raises(ValueError, match="NaN"):
        check_posture("nan", [float("nan")] + [0.0] * 15)
    named = {f"joint_{i}.0": float(v) for i, v in enumerate(default_table()["open"])}
    np.testing.assert_array_equal(check_posture("named", named), default_table()["open"])
    with pytest.raises(ValueError, match="unknown joint name"):
        check_posture("typo", {**{k: v for k, v in list(named.items())[1:]}, "joint_0": 0.0})
    good = tmp_path / "mine.yaml"
    good.write_text("postures:\n  flat: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.5, 0, 0, 0]\n")
    assert set(load_table(good)) == {"flat"}
    (tmp_path / "bad.yaml").write_text("poses: {}\n")
    with pytest.raises(ValueError, match="'postures:'"):
        load_table(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="cannot read"):
        load_table(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="outside its limits"):
        ControllerConfig(postures={"bad": np.full(16, 3.0)})
    with pytest.raises(ValueError, match="posture_speed"):
        ControllerConfig(posture_speed=0.0)
    with pytest.raises(ValueError, match="mode_torque_rate"):
        ControllerConfig(mode_torque_rate=float("nan"))
    with pytest.raises(ValueError, match="posture_kp"):
        ControllerConfig(posture_kp=-1.0)


def test_refusals_change_nothing():
    controller = ProposedController(ControllerConfig())
    ok, message = controller.set_mode(Mode.POSTURE, posture="open")
    assert not ok
    assert "no joint state" in message
    controller.step(0.0, SPHERE_GRASP, ZERO)
    for name, expected in (("", "needs a posture name"), ("opne", "unknown posture 'opne'")):
        ok, message = controller.set_mode(Mode.POSTURE, posture=name)
        assert not ok
        assert expected in message
        assert "open" in message
        assert controller.mode == Mode.OFF
    ok, message = controller.set_mode(7)
    assert not ok
    assert "3 (POSTURE)" in message
    assert "4 (GRAVITY)" in message
    assert controller.set_mode(Mode.GRAVITY)[0]
    result = controller.set_reference(0, [0.0, 0.0, 0.01], [0.0, 0.0, 0.0])
    assert not result.accepted
    assert "GRAVITY" in result.message
    with pytest.raises(ValueError, match="NaN"):
        controller.step(DT, np.full(16, np.nan), ZERO)
    assert controller.mode == Mode.GRAVITY


def test_gravity_mode_commands_the_hand_gravity_torques_alone():
    controller = law(mode_torque_rate=1e9, hand_gravity_compensation=False)  # compensated in GRAVITY anyway
    assert controller.set_mode(Mode.GRAVITY)[0]
    qdot = np.full(16, 0.3)  # no damping: the fingers float
    tau, info = controller.step(DT, SPHERE_GRASP, qdot)
    np.testing.assert_allclose(tau, HandModel().gravity_torques(SPHERE_GRASP, GRAVITY), atol=1e-12)
    assert np.any(np.abs(tau) > 1e-3)
    assert info.mode == Mode.GRAVITY
    assert not info.rate_limited
    assert info.posture == ""


def test_posture_is_a_joint_pd_with_gravity_compensation_along_a_quintic_ramp():
    kp, kd, speed = 0.4, 0.004, 0.8
    controller = law(posture_kp=kp, posture_kd=kd, posture_speed=speed, mode_torque_rate=1e9)
    goal = default_table()["open"]
    ok, message = controller.set_mode(Mode.POSTURE, posture="open")
    assert ok, message
    duration = 1.875 * np.max(np.abs(goal - SPHERE_GRASP)) / speed
    assert f"{duration:.2f} s" in message
    g = HandModel().gravity_torques(SPHERE_GRASP, GRAVITY)
    # At the start the reference is the measured posture: gravity compensation only (no step).
    tau, info = controller.step(DT, SPHERE_GRASP, ZERO)
    assert info.posture == "open"
    assert info.mode == Mode.POSTURE
    s = DT / duration
    r = SPHERE_GRASP + (goal - SPHERE_GRASP) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    rdot = (goal - SPHERE_GRASP) * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    np.testing.assert_allclose(tau, np.clip(g + kp * (r - SPHERE_GRASP) + kd * rdot, -0.65, 0.65), atol=1e-12)
    # The reference's speed peaks at posture_speed half-way and it ends at the goal, at rest.
    times, _taus, _ = run(controller, DT, duration + 0.1)
    refs = np.array([controller._joint_ramp.evaluate(t - DT)[1] for t in times])
    assert np.max(np.abs(refs)) == pytest.approx(speed, rel=1e-3)
    qdot = np.full(16, 0.1)
    tau, _ = controller.step(times[-1] + DT, goal, qdot)
    np.testing.assert_allclose(tau, np.clip(HandModel().gravity_torques(goal, GRAVITY) - kd * qdot, -0.65, 0.65))


def test_posture_torques_respect_the_torque_limit():
    controller = law(posture_kp=50.0, posture_speed=100.0, mode_torque_rate=1e9, torque_limit=0.3)
    assert controller.set_mode(Mode.POSTURE, posture="open")[0]
    _, taus, infos = run(controller, 0.0, 0.5)
    assert np.max(np.abs(taus)) <= 0.3 + 1e-12
    assert max(info.saturated_joints for info in infos) > 0


def test_posture_re_planned_mid_way_keeps_the_reference_smooth():
    controller = law(mode_torque_rate=1e9)
    assert controller.set_mode(Mode.POSTURE, posture="open")[0]
    run(controller, 0.0, 0.5)
    before = controller._joint_ramp.evaluate(controller._time)
    assert controller.set_mode(Mode.POSTURE, posture="ready")[0]
    after = controller._joint_ramp.evaluate(controller._time)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(controller._joint_ramp.goal, default_table()["ready"])


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ((Mode.HOLD, ""), (Mode.GRAVITY, "")),  # into GRAVITY
        ((Mode.HOLD, ""), (Mode.POSTURE, "open")),  # into POSTURE
        ((Mode.POSTURE, "ready"), (Mode.HOLD, "")),  # out of POSTURE
        ((Mode.GRAVITY, ""), (Mode.TRACK, "")),  # out of GRAVITY
        ((Mode.OFF, ""), (Mode.GRAVITY, "")),  # from zero effort
    ],
)
def test_a_mode_change_into_or_out_of_a_joint_mode_is_rate_limited(first, second):
    rate = 1.5
    controller = law(mode_torque_rate=rate, posture_kp=3.0)
    if first[0] != Mode.OFF:
        assert controller.set_mode(first[0], posture=first[1])[0]
    _, taus, _ = run(controller, 0.0, 1.5)
    assert controller.set_mode(second[0], posture=second[1])[0]
    _, after, infos = run(controller, 1.5, 2.0)
    limited = [info.rate_limited for info in infos]
    assert limited[0]
    assert not limited[-1]
    caught_up = limited.index(False)  # from here on the new mode's own law, continuous in time
    assert not any(limited[caught_up:])
    steps = np.abs(np.diff(np.vstack([taus[-1], after[: caught_up + 1]]), axis=0))
    assert np.max(steps) <= rate * DT * (1 + 1e-9)
    # Without the limiter the same change is a step (the test can fail).
    free = law(mode_torque_rate=1e9, posture_kp=3.0)
    if first[0] != Mode.OFF:
        free.set_mode(first[0], posture=first[1])
    _, free_taus, _ = run(free, 0.0, 1.5)
    free.set_mode(second[0], posture=second[1])
    free_after, _ = free.step(1.5 + DT, SPHERE_GRASP, ZERO)
    assert np.max(np.abs(free_after - free_taus[-1])) > 10 * rate * DT


def test_off_hold_track_are_not_rate_limited_and_off_stops_at_once():
    controller = law(mode_torque_rate=1e-6)
    assert controller.set_mode(Mode.HOLD)[0]
    tau, info = controller.step(DT, SPHERE_GRASP, ZERO)
    assert np.max(np.abs(tau)) > 0.01
    assert not info.rate_limited
    assert controller.set_mode(Mode.GRAVITY)[0]
    tau, info = controller.step(2 * DT, SPHERE_GRASP, ZERO)
    assert info.rate_limited
    assert controller.set_mode(Mode.OFF)[0]
    tau, _ = controller.step(3 * DT, SPHERE_GRASP, ZERO)
    np.testing.assert_array_equal(tau, ZERO)
    # OFF -> HOLD afterwards: the paper's law at once (no limiter left over)
    assert controller.set_mode(Mode.HOLD)[0]
    tau, info = controller.step(4 * DT, SPHERE_GRASP, ZERO)
    assert np.max(np.abs(tau)) > 0.01
    assert not info.rate_limited


def test_hold_after_posture_captures_a_new_grasp():
    controller = law(mode_torque_rate=1e9)
    assert controller.set_mode(Mode.POSTURE, posture="ready")[0]
    run(controller, 0.0, 0.1)
    ok, message = controller.set_mode(Mode.HOLD)
    assert ok
    assert "reset" in message
    _, info = controller.step(0.2, SPHERE_GRASP, ZERO)
    np.testing.assert_allclose(info.x_initial, info.x, atol=1e-12)
    assert controller.set_reference(0, [0.0, 0.0, 0.005], [0.0, 0.0, 0.0]).accepted


def grasp_law(**changes: object) -> ProposedController:
    return law(mode_torque_rate=1e9, **changes)


def test_grasp_pulls_each_tip_toward_a_point_closing_at_grasp_speed_capped_at_the_squeeze():
    stiffness, speed = 200.0, 0.05
    controller = grasp_law(grasp_stiffness=stiffness, grasp_speed=speed, grasp_damping=0.0, posture_kd=0.0)
    ok, message = controller.set_mode(Mode.GRASP)
    assert ok, message
    model = HandModel()
    tips = model.fingertip_positions(SPHERE_GRASP)[[0, 1, 3]]
    centroid = tips.mean(axis=0)
    run(controller, 0.0, 0.099)  # the law's clock advances with the sample intervals
    t = controller._time + DT
    tau, info = controller.step(t, SPHERE_GRASP, ZERO)
    assert info.mode == Mode.GRASP
    way = centroid - tips
    targets = tips + way / np.linalg.norm(way, axis=1, keepdims=True) * speed * t
    np.testing.assert_allclose(info.tip_forces, stiffness * (targets - tips), atol=1e-9)
    jac = model.jacobians(SPHERE_GRASP)
    expected = model.gravity_torques(SPHERE_GRASP, GRAVITY)
    for i, f in enumerate((0, 1, 3)):
        expected[4 * f : 4 * f + 4] += jac[f].T @ info.tip_forces[i]
    expected[8:12] = HandModel().gravity_torques(SPHERE_GRASP, GRAVITY)[8:12]  # the ring parked where it is
    np.testing.assert_allclose(tau, np.clip(expected, -0.65, 0.65), atol=1e-9)
    # Later the pull is capped at the paper's squeeze k_f |p_a - p_t| (80 N/m by default).
    _, _, infos = run(controller, t, 0.5)
    info = infos[-1]
    np.testing.assert_allclose(np.linalg.norm(info.tip_forces, axis=1), 80.0 * np.linalg.norm(way, axis=1))


def test_grasp_enters_hold_when_the_tips_stop_while_the_squeeze_holds():
    controller = grasp_law(grasp_contact_time=0.2)
    assert controller.set_mode(Mode.GRASP)[0]
    events = []
    t = 0.0
    while controller.mode == Mode.GRASP and t < 3.0:
        t += DT
        _, info = controller.step(t, SPHERE_GRASP, ZERO)  # the hand stands still: an object stops it
        events.append(info.event)
    assert controller.mode == Mode.HOLD
    event = next(e for e in events if e)
    assert "contact after" in event
    assert event.endswith("HOLD")
    # The pull saturates once the closing point is k_f |d| / K ahead (about 0.02 m, 0.4 s), then 0.2 s.
    assert 0.45 < t < 1.0
    _, info = controller.step(t + DT, SPHERE_GRASP, ZERO)
    assert info.mode == Mode.HOLD
    assert info.rate_limited is False  # rate 1e9: caught up at once
    np.testing.assert_allclose(info.x_initial, info.x, atol=1e-12)  # HOLD took the grasp afresh


def test_grasp_without_contact_times_out_and_opens():
    controller = grasp_law(grasp_timeout=0.3)
    assert controller.set_mode(Mode.GRASP)[0]
    t, events = 0.0, []
    while controller.mode == Mode.GRASP and t < 3.0:
        t += DT
        qdot = np.full(16, 0.2)  # the fingers keep moving: no contact
        _, info = controller.step(t, SPHERE_GRASP, qdot)
        events.append(info.event)
    assert controller.mode == Mode.POSTURE
    assert controller.posture == "open"
    assert t == pytest.approx(0.3, abs=2 * DT)
    assert "no contact within 0.3 s" in next(e for e in events if e)


def grasp_until_it_ends(controller, limit: float = 3.0):
    """GRASP on a still hand until the controller leaves it (or `limit` s); the last step's info."""
    assert controller.set_mode(Mode.GRASP)[0]
    t = 0.0
    info = None
    while controller.mode == Mode.GRASP and t < limit:
        t += DT
        _, info = controller.step(t, SPHERE_GRASP, ZERO)
    return info


def test_grasp_closed_on_nothing_or_with_a_finger_that_cannot_press_opens():
    # Tips that stop closer together than grasp_min_spread hold nothing.
    controller = grasp_law(grasp_min_spread=0.1)
    info = grasp_until_it_ends(controller)
    assert controller.mode == Mode.POSTURE
    assert "closed on nothing" in info.event
    # A finger whose pull cannot load its joints is not pressing on anything: no HOLD, a timeout.
    controller = grasp_law(grasp_min_torque=10.0, grasp_timeout=1.0)
    info = grasp_until_it_ends(controller)
    assert controller.mode == Mode.POSTURE
    assert "no contact within" in info.event


def test_grasp_refusals():
    controller = ProposedController(ControllerConfig())
    ok, message = controller.set_mode(Mode.GRASP)
    assert not ok
    assert "no joint state" in message
    controller = law(postures={"home": default_table()["home"]})
    ok, message = controller.set_mode(Mode.GRASP)
    assert not ok
    assert "'open'" in message
    with pytest.raises(ValueError, match="grasp_speed"):
        ControllerConfig(grasp_speed=0.0)


def test_the_law_modes_are_the_messages_modes():
    # The trials and the node pass law.Mode values as ControllerState.mode / SetControllerMode.mode.
    from blindgrasp_msgs.msg import ControllerState
    from blindgrasp_msgs.srv import SetControllerMode

    for message in (ControllerState, SetControllerMode.Request):
        declared = {name[len("MODE_") :]: getattr(message, name) for name in dir(message) if name.startswith("MODE_")}
        assert declared == {m.name: m.value for m in Mode}, message
