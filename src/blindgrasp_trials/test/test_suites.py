import pytest

from blindgrasp_trials.campaigns.suites import SUITES, TrialSpec, get_suite


def test_paper_sim_is_the_issue_list() -> None:
    suite = get_suite("paper-sim")
    combos = {(t.mass, t.controller) for t in suite.trials}
    assert combos == {(m, c) for m in (0.05, 0.10, 0.20) for c in ("proposed", "conventional")}
    for t in suite.trials:
        assert t.scenario == "paper-prism"
        assert t.reference == (0.0, -0.01, -0.02, 0.0, 0.0, 0.0)
        assert t.duration == 10.0
        # Ours: μ = 3 for the paper's no-slip contacts; the same null-space posture for both laws.
        assert t.friction == 3.0
        assert t.controller_params["null_space_stiffness"] == 0.05
        assert t.gain_profile == "paper_simulation"
        assert t.mass_estimate == 0.0
        # The simulated hand's armature; the rotational K_d scaled for 333 Hz; no Coulomb friction.
        assert t.sim_params == {"joint_armature": [0.01], "coulomb_friction": 0.0}
        assert t.controller_params["kd_scale"][:3] == [1.0, 1.0, 1.0]
        assert 0.0 < t.controller_params["kd_scale"][3] < 1.0


def test_epsilon_sweep_varies_only_epsilon() -> None:
    trials = get_suite("epsilon-sweep").trials
    assert len({t.epsilon for t in trials}) == len(trials) >= 3
    assert {(t.mass, t.controller, t.scenario) for t in trials} == {(0.20, "proposed", "paper-prism")}


def test_paper_demos_are_the_four_hardware_demonstrations() -> None:
    trials = get_suite("paper-demos").trials
    got = [(t.scenario, t.mass, t.reference) for t in trials]
    rot, lift = (0.0, 0.0, 0.0, 0.0, 0.0, 0.6), (0.0, 0.0, 0.04, 0.0, 0.0, 0.0)
    assert got == [("sphere", 0.20, rot), ("cube", 0.20, rot), ("sphere", 0.09, rot), ("sphere", 0.20, lift)]
    for t in trials:
        assert t.gain_profile == "paper_hardware"
        assert t.mass_estimate == 0.10
        assert t.dither
        assert t.controller == "proposed"
        # The hardware gains unscaled, on the simulated hand with armature and static friction.
        assert "kd_scale" not in t.controller_params
        assert t.sim_params["joint_armature"] == [0.01]
        assert 0.0 < t.sim_params["coulomb_friction"] < 0.064  # below every dither amplitude
        # Ours: a null-space posture for the redundant joints, and time to settle.
        assert t.controller_params["null_space_stiffness"] > 0.0
        assert t.duration >= 12.0
    assert trials[0].tolerance[2] == 0.008
    assert trials[0].tolerance[5] == 0.06
    assert trials[3].tolerance[2] == 0.004
    assert trials[3].tolerance[5] == 0.12


def test_names_are_unique_and_specs_round_trip() -> None:
    for suite in SUITES.values():
        names = [t.name for t in suite.trials]
        assert len(set(names)) == len(names)
        for t in suite.trials:
            assert TrialSpec.from_dict(t.to_dict()) == t


def test_bad_specs_are_refused() -> None:
    with pytest.raises(ValueError, match="controller"):
        TrialSpec(name="a", scenario="sphere", controller="pid")
    with pytest.raises(ValueError, match="6 finite"):
        TrialSpec(name="a", scenario="sphere", reference=(0.0, 0.0, float("nan"), 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="6 finite"):
        TrialSpec(name="a", scenario="sphere", reference=(0.0, 0.0))
    with pytest.raises(ValueError, match="mass"):
        TrialSpec(name="a", scenario="sphere", mass=-0.1)
    with pytest.raises(ValueError, match="duration"):
        TrialSpec(name="a", scenario="sphere", duration=0.0)
    with pytest.raises(ValueError, match="unknown trial fields"):
        TrialSpec.from_dict({"name": "a", "scenario": "sphere", "gain": 3})
    with pytest.raises(ValueError, match="unknown suite"):
        get_suite("nope")


def test_the_sensing_suite_runs_every_demo_and_the_heavy_turn_under_every_task_frame():
    from blindgrasp_trials.campaigns.suites import (
        OTHER_OBJECT_FRAMES,
        SENSING_OTHER_OBJECTS,
        TASK_FRAMES,
        demo_trials,
        get_suite,
    )

    suite = get_suite("sensing")
    frames = [spec.controller_params["task_frame"] for spec in suite.trials]
    assert sorted(set(frames)) == sorted(TASK_FRAMES)
    assert len(suite.trials) == (len(demo_trials()) + 1) * len(TASK_FRAMES) + len(SENSING_OTHER_OBJECTS) * len(
        OTHER_OBJECT_FRAMES
    )
    others = {spec.scenario for spec in suite.trials if spec.controller_params["task_frame"] == "object_pose"}
    assert {"cylinder", "cube", "paper-prism", "sphere"} <= others
    assert len({spec.name for spec in suite.trials}) == len(suite.trials)
    heavy = [spec for spec in suite.trials if spec.name.startswith("sphere-0.30kg")]
    assert {(spec.mass, spec.reference[5]) for spec in heavy} == {(0.30, 0.4)}
    from blindgrasp_trials.campaigns.suites import BEST_KNOWN_CONTROLLER

    for spec in suite.trials:  # the best-known configuration (a user's trial), only the task frame differs
        base = {k: v for k, v in spec.controller_params.items() if k != "task_frame"}
        assert base == BEST_KNOWN_CONTROLLER
        assert base != demo_trials()[0].controller_params  # the paper-demos suite keeps the paper's gains
        assert (spec.gain_profile, spec.mass_estimate, spec.dither) == ("paper_hardware", 0.10, True)
