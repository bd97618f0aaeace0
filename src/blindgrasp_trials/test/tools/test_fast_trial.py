"""tools/fast_trial.py: a trial in one process, with the runner's parameters and start-up sequence."""

from __future__ import annotations

import numpy as np

from blindgrasp_trials.suites import TrialSpec, get_suite


def test_the_world_is_the_one_the_simulator_node_would_build(fast_trial):
    demo = get_suite("paper-demos").trials[0]
    world, scenario = fast_trial.world_for(demo)
    with world:
        assert world.settings.coulomb_friction == demo.sim_params["coulomb_friction"]
        assert world.settings.joint_armature == (0.01,)
        assert scenario.object.mass == demo.mass
    prism = get_suite("paper-sim").trials[0]
    world, scenario = fast_trial.world_for(prism)
    with world:
        assert scenario.object.friction == prism.friction
        assert world.settings.coulomb_friction == 0.0


def test_a_short_trial_takes_the_reference_through_the_law_and_holds(fast_trial):
    delta = (0.0, 0.0, 0.004, 0.0, 0.0, 0.0)
    spec = TrialSpec(
        name="short", scenario="sphere", reference=delta, duration=2.0, ramp_time=0.3, hold_time=0.2,
        tolerance=(0.002, 0.002, 0.002, 0.05, 0.05, 0.05),
    )  # fmt: skip
    summary = fast_trial.run(spec)
    assert summary.dropped_at is None
    assert summary.min_contacts >= 2
    # The error is taken against x(0) + Δr: at the first tick it is −Δr, so the peak is at least that.
    assert summary.peak_abs_error[2] >= 0.004 - 1e-4
    assert np.all(np.isfinite(summary.final_error))
    # The outcome: it moved toward the goal on the commanded axis (2 s is too short to close the
    # paper law's gravity offset there) and every axis not commanded ends inside its band.
    assert summary.tolerance == list(spec.tolerance)
    assert abs(summary.final_error[2]) < 0.004, summary.line()
    others = [0, 1, 3, 4, 5]
    assert np.all(np.abs(np.asarray(summary.final_error)[others]) <= np.asarray(spec.tolerance)[others]), summary.line()
    assert 0.0 <= summary.saturated_fraction <= 1.0
    assert "held" in summary.line()
