"""POSTURE and GRAVITY in closed loop with the simulator's pybullet World, in this process (no ROS).

The World forms the sphere grasp at reset; the law then runs at the 333 Hz tick on its joint
states, as the controller node would.
"""

from __future__ import annotations

import numpy as np

from allegro_description.hand import JointReading, close_loop
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.law import ControllerConfig, Mode, ProposedController
from blindgrasp_controller.postures import default_table

INDEX_MIDDLE = list(range(8))


def closed_loop(mode: Mode, posture: str, seconds: float, hold_time: float, coulomb_friction: float):
    """(q at the start, q at the end, the largest |τ|, the largest torque step per tick) of one run."""
    from blindgrasp_sim.parameters import physics_settings, start_scenario
    from blindgrasp_sim.physics import World

    world = World(physics_settings({"coulomb_friction": coulomb_friction}))
    try:
        world.reset(start_scenario({"scenario": "sphere", "hold_time": hold_time}))
        law = ProposedController(ControllerConfig())
        first = world.read()
        commanded = [law.answer(first)]  # OFF: the step into the mode counts too
        if mode != Mode.OFF:
            ok, message = law.set_mode(mode, posture=posture)
            assert ok, message

        def answer(reading: JointReading) -> np.ndarray:
            commanded.append(law.answer(reading))
            return commanded[-1]

        close_loop(world, answer, round(seconds / CONTROL_PERIOD))
        taus = np.array(commanded)
        return first.position, world.read().position, np.max(np.abs(taus)), np.max(np.abs(np.diff(taus, axis=0)))
    finally:
        world.close()


def test_posture_opens_the_hand_from_the_formed_grasp():
    goal = default_table()["open"]
    q_start, q, peak, _ = closed_loop(Mode.POSTURE, "open", 4.5, hold_time=0.5, coulomb_friction=0.02)
    assert np.max(np.abs(q_start - goal)) > 1.0  # a long way to go
    assert np.max(np.abs(q - goal)) < 0.06, np.round(q - goal, 3)
    assert peak <= ControllerConfig().torque_limit[0] + 1e-12


def test_gravity_keeps_the_fingers_nearly_still_where_zero_effort_lets_them_fall():
    # No joint friction: only the compensation holds the fingers (the object stays fixed in the world).
    q_start, q, _, largest_step = closed_loop(Mode.GRAVITY, "", 1.5, hold_time=10.0, coulomb_friction=0.0)
    moved = np.abs(q - q_start)
    assert np.max(moved[INDEX_MIDDLE]) < 0.03, np.round(q - q_start, 3)
    assert np.max(moved) < 0.15, np.round(q - q_start, 3)
    # From OFF the compensation comes in at mode_torque_rate (2 N m/s): 6 mN m per tick.
    assert largest_step <= 2.0 * CONTROL_PERIOD + 1e-9
    q_start, q, _, _ = closed_loop(Mode.OFF, "", 1.5, hold_time=10.0, coulomb_friction=0.0)
    assert np.max(np.abs(q - q_start)) > 0.5


def test_grasp_closes_on_the_sphere_from_ready_and_holds_or_times_out_from_open():
    from blindgrasp_sim.parameters import physics_settings, start_scenario
    from blindgrasp_sim.physics import World

    # The object stays on its fixture throughout (hold_time 30 s): this tests the closing and the
    # contact detection, not the hand-over.
    world = World(physics_settings({"coulomb_friction": 0.02}))
    try:
        world.reset(start_scenario({"scenario": "sphere", "hold_time": 30.0, "friction": 2.0}))
        law = ProposedController(ControllerConfig())
        events: list[str] = []

        def answer(reading: JointReading) -> np.ndarray:
            effort = law.answer(reading)
            if law.last_info is not None and law.last_info.event:
                events.append(law.last_info.event)
            return effort

        def run(seconds: float, until: Mode | None = None) -> None:
            for _ in range(round(seconds / CONTROL_PERIOD)):
                close_loop(world, answer, 1)
                if until is not None and law.mode == until:
                    return

        answer(world.read())  # OFF: a measurement before the first mode command
        assert law.set_mode(Mode.POSTURE, posture="ready")[0]
        run(3.0)
        assert world.object_state().contacts < 3  # opened away from the object
        start = world.time
        assert law.set_mode(Mode.GRASP)[0]
        run(4.0, until=Mode.HOLD)
        assert law.mode == Mode.HOLD, events
        assert world.time - start < 3.0
        assert world.object_state().contacts == 3
        assert "contact after" in events[-1]
        # From open the straight index finger cannot move its tip toward the centroid: a timeout.
        law.config = law.config.with_(grasp_timeout=1.5)
        assert law.set_mode(Mode.POSTURE, posture="open")[0]
        run(3.5)
        assert law.set_mode(Mode.GRASP)[0]
        run(2.0, until=Mode.POSTURE)
        assert law.mode == Mode.POSTURE
        assert law.posture == "open"
        assert "no contact within 1.5 s" in events[-1]
    finally:
        world.close()
