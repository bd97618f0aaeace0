"""tools/fast_trial.py: the shared in-process trial (protocol, metrics), summarised, with the study switches."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_trials.campaigns.suites import TrialSpec, get_suite
from blindgrasp_trials.orchestration.inprocess import run_inprocess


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


def test_candidate_tilts_replace_the_scenarios(fast_trial, monkeypatch: pytest.MonkeyPatch):
    demo = get_suite("paper-demos").trials[0]
    monkeypatch.setattr(fast_trial, "TILTS", (0.6,))
    hand = fast_trial.StudyHand(demo)
    try:
        assert hand.scenario.grasp.tilts == (0.6,)
        assert hand.plan.tilt == 0.6
    finally:
        hand.close()


SHORT = TrialSpec(
    name="short", scenario="sphere", reference=(0.0, 0.0, 0.004, 0.0, 0.0, 0.0), duration=2.0, ramp_time=0.3,
    hold_time=0.2, tolerance=(0.002, 0.002, 0.002, 0.05, 0.05, 0.05),
)  # fmt: skip


@pytest.fixture(scope="module")
def short_summary(fast_trial):
    return fast_trial.run(SHORT)


def test_the_summary_is_the_shared_in_process_trials_metrics(short_summary):
    # The same protocol and metrics as run_inprocess (what the sweep runs its trials with):
    # the same numbers to the bit, so the tool has no trial sequence of its own.
    metrics = run_inprocess(SHORT)
    vf = metrics["virtual_frame"]
    assert short_summary.final_error == vf["final_error"]
    assert short_summary.first_in == vf["first_in_tolerance"]
    assert short_summary.settled == vf["settling_time"]
    assert short_summary.peak_abs_error == [a["peak_abs"] for a in vf["axes"].values()]
    assert short_summary.min_contacts == metrics["min_contacts"]
    assert short_summary.dropped_at == metrics["drop_time_after_reference"]


def test_a_short_trial_takes_the_reference_through_the_law_and_holds(short_summary):
    spec, summary = SHORT, short_summary
    assert summary.dropped_at is None
    assert summary.min_contacts >= 2
    # The error is taken against x(0) + Δr: at the first tick it is −Δr, so the peak is at least that.
    assert summary.peak_abs_error[2] >= 0.004 - 1e-4
    assert -0.5 < summary.min_limit_margin < 0.5  # a used joint's distance to its limit [rad]
    assert np.all(np.isfinite(summary.final_error))
    # The outcome: it moved toward the goal on the commanded axis (2 s is too short to close the
    # paper law's gravity offset there) and every axis not commanded ends inside its band.
    assert summary.tolerance == list(spec.tolerance)
    assert abs(summary.final_error[2]) < 0.004, summary.line()
    others = [0, 1, 3, 4, 5]
    assert np.all(np.abs(np.asarray(summary.final_error)[others]) <= np.asarray(spec.tolerance)[others]), summary.line()
    assert 0.0 <= summary.saturated_fraction <= 1.0
    assert "held" in summary.line()
