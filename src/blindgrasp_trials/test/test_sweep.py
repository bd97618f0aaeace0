"""The sweep, the shared trial protocol, user objects and the best-known configuration."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from blindgrasp_sim.objectfile import load_object_file, parse_object
from blindgrasp_trials.analysis.trial import additions_text
from blindgrasp_trials.campaigns import sweep
from blindgrasp_trials.campaigns.suites import TrialSpec, WrenchPulse
from blindgrasp_trials.cli import spec_from_args, trial_parser
from blindgrasp_trials.orchestration.protocol import run_protocol

# -- user objects ------------------------------------------------------------------------------------


def test_objects_from_text_and_yaml(tmp_path: Path) -> None:
    sphere = parse_object("sphere:r=0.03,mass=0.15,mu=1.5")
    assert sphere == {
        "object_shape": "sphere",
        "object_size": [0.03],
        "mass": 0.15,
        "friction": 1.5,
        "com_offset": [0.0, 0.0, 0.0],
    }
    box = parse_object("box:x=0.05,y=0.04,z=0.06,mass=0.2,com=0/0.01/0")
    assert box["object_shape"] == "prism"
    assert box["object_size"] == [0.05, 0.04, 0.06]
    assert box["com_offset"] == [0.0, 0.01, 0.0]
    assert box["friction"] == 1.0
    path = tmp_path / "obj.yaml"
    path.write_text("shape: cylinder\nsize: [0.025, 0.08]\nmass: 0.1\nfriction: 2.0\n")
    assert load_object_file(path)["object_size"] == [0.025, 0.08]
    mesh = tmp_path / "part.obj"
    mesh.write_text("v 0 0 0\n")
    assert parse_object(f"cube:a=0.05,mass=0.2,mesh={mesh}")["object_mesh"] == str(mesh.resolve())


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("sphere", "SHAPE:KEY=VALUE"),
        ("torus:r=0.03,mass=0.1", "shape must be one of"),
        ("sphere:mass=0.1", "needs r"),
        ("sphere:r=0.03", "needs its mass"),
        ("sphere:r=0.03,mass=-0.1", "must be positive"),
        ("sphere:r=0.03,mass=0.1,mu=nan", "must be finite"),
        ("sphere:r=0.03,mass=0.1,colour=red", "unknown object keys"),
        ("sphere:r=0.03,r=0.04,mass=0.1", "given twice"),
        ("cube:a=0.05,mass=0.2,mesh=/nonexistent.obj", "does not exist"),
        ("box:x=0.05,y=0.04,mass=0.2", "missing z"),
        ("sphere:r=0.03,mass=0.1,com=0/0", "com_offset needs 3 values"),
    ],
)
def test_objects_are_refused_with_the_reason(text: str, reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        parse_object(text)


def test_object_file_that_is_not_a_mapping_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "obj.yaml"
    path.write_text("- sphere\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        load_object_file(path)


# -- the best-known configuration --------------------------------------------------------------------


def _spec(*argv: str) -> TrialSpec:
    return spec_from_args(trial_parser().parse_args(list(argv)))


def test_trial_defaults_to_the_best_known_configuration_and_says_what_it_adds() -> None:
    from blindgrasp_bringup.graph import DEMO_CONTROLLER, DEMO_SIM

    spec = _spec("cube", "--reference", "0", "0", "0", "0.2", "0", "0")
    assert spec.friction == DEMO_SIM["friction"]
    assert spec.sim_params["coulomb_friction"] == DEMO_SIM["coulomb_friction"]
    assert spec.sim_params["joint_armature"] == DEMO_SIM["joint_armature"]
    assert spec.controller_params["null_space_stiffness"] == DEMO_CONTROLLER["null_space_stiffness"]
    assert spec.dither is DEMO_CONTROLLER["dither_enabled"]
    assert spec.mass_estimate == DEMO_CONTROLLER["nominal_object_mass"]
    text = additions_text(spec.to_dict())
    assert "null-space posture K_n 0.05" in text
    assert "dither" in text
    assert "static joint friction 0.02" in text
    assert "crossing_reset [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]" in text
    assert "friction cone of μ̂ 1.0" in text
    plain = _spec("cube", "--paper-law")
    assert plain.controller_params["null_space_stiffness"] == 0.0
    assert plain.controller_params["tolerance_gating"] is False
    assert not plain.dither
    assert plain.mass_estimate == 0.0
    assert "added to the paper's law (ours): nothing" in additions_text(plain.to_dict())
    # What the user sets wins over the configuration.
    assert _spec("cube", "--friction", "1.0", "--paper-law", "--mass-estimate", "0.2").mass_estimate == 0.2
    assert _spec("cube", "--friction", "1.0").friction == 1.0


def test_trial_takes_a_user_object() -> None:
    spec = _spec("--object", "sphere:r=0.03,mass=0.15,mu=1.5", "--reference", "0", "0", "0.01", "0", "0", "0")
    assert spec.scenario == "sphere"
    assert spec.mass == 0.15
    assert spec.friction == 1.5
    assert spec.sim_params["object_shape"] == "sphere"
    assert spec.sim_params["object_size"] == [0.03]
    with pytest.raises(ValueError, match="needs its mass"):
        _spec("--object", "sphere:r=0.03")


def test_demo_constants_have_one_definition() -> None:
    from blindgrasp_bringup import graph
    from blindgrasp_trials.campaigns import suites

    assert graph.DEMO_SIM["friction"] == suites.DEMO_FRICTION
    assert suites.DEMO_SIM["coulomb_friction"] == graph.DEMO_SIM["coulomb_friction"]
    assert suites.DEMO_CONTROLLER.items() <= graph.DEMO_CONTROLLER.items()


# -- the protocol ------------------------------------------------------------------------------------


class FakeHand:
    """A TrialHand that records the protocol's calls; the object is held for 3 ticks, dropped at 1.0 s."""

    def __init__(self, drop_at: float | None = None) -> None:
        self.calls: list[str] = []
        self.tick = 0
        self.drop_at = drop_at
        self.t0: float | None = None

    def pause(self) -> None:
        self.calls.append("pause")

    def wait_for_controller(self) -> None:
        self.calls.append("wait")

    def hold(self) -> None:
        self.calls.append("hold")

    def step(self) -> bool:
        self.tick += 1
        self.calls.append("step")
        return self.tick < 3

    def sim_time(self) -> float:
        return self.tick * 0.003

    def set_reference(self, spec: TrialSpec) -> tuple[list[float], list[float]]:
        self.calls.append("reference")
        self.t0 = self.sim_time()
        return list(spec.reference), list(spec.tolerance)

    def track(self) -> None:
        self.calls.append("track")

    def run(self, until: float, stop, exact: bool) -> None:
        self.calls.append(f"run{'-exact' if exact else ''}")
        while self.sim_time() < until - 1e-9 and not stop(self.sim_time()):
            self.tick += 1

    def dropped(self) -> bool:
        return self.drop_at is not None and self.t0 is not None and self.sim_time() >= self.t0 + self.drop_at

    def apply_wrench(self, pulse: WrenchPulse) -> None:
        self.calls.append(f"wrench@{self.sim_time() - (self.t0 or 0.0):.3f}")


def test_protocol_sequence_and_pulses_land_on_their_tick() -> None:
    spec = TrialSpec(
        "t", "sphere", duration=2.0, reference=(0, 0, 0, 0, 0, 0.1), wrench_pulses=(WrenchPulse(0.9, (1, 0, 0)),)
    )
    hand = FakeHand()
    state = run_protocol(hand, spec)
    assert hand.calls == [
        "pause", "wait", "hold", "step", "step", "step", "reference", "track",
        "run-exact", "wrench@0.900", "run", "pause",
    ]  # fmt: skip
    assert state.reference_time == pytest.approx(0.009)  # one tick after the release (the third step)
    assert state.end_time == pytest.approx(state.reference_time + 2.0, abs=0.003)
    assert state.drop_seen is None


def test_protocol_stops_half_a_second_after_a_drop() -> None:
    hand = FakeHand(drop_at=0.6)
    state = run_protocol(hand, TrialSpec("t", "sphere", duration=5.0))
    assert state.drop_seen == pytest.approx(state.reference_time + 0.6, abs=0.004)
    assert state.end_time == pytest.approx(state.drop_seen + 0.5, abs=0.004)
    kept = run_protocol(FakeHand(drop_at=0.6), TrialSpec("t", "sphere", duration=5.0), stop_after_drop=False)
    assert kept.end_time == pytest.approx(kept.reference_time + 5.0, abs=0.004)


def test_spec_round_trips_pulses_and_reach() -> None:
    spec = TrialSpec("t", "sphere", wrench_pulses=(WrenchPulse(1.0, (0, 0, -2)),), reach=((0, 0, 0, 0, 0, 0.3),))
    back = TrialSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec
    assert spec.reach_motions == ((0.0, 0.0, 0.0, 0.0, 0.0, 0.3),)
    assert TrialSpec("t", "sphere").reach_motions == (TrialSpec("t", "sphere").reference,)
    with pytest.raises(ValueError, match="wrench pulse"):
        WrenchPulse(-1.0)


# -- sampling ----------------------------------------------------------------------------------------


def test_sampling_is_seeded_and_covers_the_axes() -> None:
    config = sweep.SweepConfig(samples=40, seed=3)
    points = sweep.sample_points(config)
    assert points == sweep.sample_points(sweep.SweepConfig(samples=40, seed=3))
    assert points != sweep.sample_points(sweep.SweepConfig(samples=40, seed=4))
    assert len(points) == 40
    for point in points:
        assert set(point) == set(sweep.AXES)
        assert all(point[k] in sweep.AXES[k] for k in point)
    grid = sweep.SweepConfig(axes={"mass": (0.1, 0.2), "friction": (1.0, 1.5, 2.0)}, grid=True)
    assert len(sweep.sample_points(grid)) == 6
    ids = {sweep.trial_id(p, law) for p in points for law in config.laws}
    assert len(ids) == len({json.dumps(p, sort_keys=True) for p in points}) * 2


def test_a_sample_becomes_its_trial() -> None:
    config = sweep.SweepConfig()
    point = {
        "object": "cube-50mm",
        "mass": 0.3,
        "friction": 1.5,
        "mass_estimate_error": -0.5,
        "kinematic_error": "tip-length+10%",
        "wrench": "down-2N",
        "reference": "roll+0.2",
    }
    spec = sweep.spec_for(point, "conventional", config)
    assert spec.controller == "conventional"
    assert spec.mass == 0.3
    assert spec.mass_estimate == pytest.approx(0.15)
    assert spec.friction == 1.5
    assert spec.sim_params["object_shape"] == "cube"
    assert spec.sim_params["object_size"] == [0.05]
    assert spec.reference == sweep.REFERENCES["roll+0.2"]
    assert len(spec.controller_params["model_tip_offsets"]) == 12
    assert spec.wrench_pulses[0].force == (0.0, 0.0, -2.0)
    assert set(spec.reach) == set(sweep.REFERENCES.values())  # one grasp plan per object
    assert spec.controller_params["null_space_stiffness"] == 0.05  # the best-known configuration
    verdict = sweep.judge(
        {
            "virtual_frame": {"in_tolerance_at_end": True, "final_error": [0.0] * 6},
            "object": {"in_tolerance_at_end": False},
            "dropped": False,
            "trial": spec.to_dict(),
            "grasp": {"motion_margins": [0.1] * len(spec.reach)},
        }
    )
    assert verdict["success"]
    assert verdict["frame_in_tolerance"]
    assert not verdict["object_in_tolerance"]
    assert verdict["reachable"] is True


def test_the_paper_prism_is_an_object_of_its_own_scenario_outside_the_default_axis() -> None:
    spec = sweep.spec_for({"object": "prism-200x35mm", "mass": 0.3}, "proposed", sweep.SweepConfig())
    assert spec.scenario == "paper-prism"  # its grasp 5 cm off the centre of mass, as the paper's
    assert spec.sim_params["object_shape"] == "prism"
    assert spec.sim_params["object_size"] == [0.20, 0.0354, 0.0354]
    assert spec.mass == 0.3
    assert "prism-200x35mm" not in sweep.AXES["object"]
    assert sweep.parse_axis("object=prism-200x35mm,cube-60mm") == ("object", ("prism-200x35mm", "cube-60mm"))


@pytest.mark.parametrize(
    ("text", "reason"),
    [("colour=red", "NAME=V1,V2"), ("mass=heavy", "not a number"), ("object=torus", "unknown")],
)
def test_axis_options_are_checked(text: str, reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        sweep.parse_axis(text)


def test_sweep_refuses_bad_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert sweep.main(["--ros-fraction", "2"]) == 2
    assert sweep.main(["--only-axes", "colour"]) == 2
    assert "unknown axes" in capsys.readouterr().err


# -- a tiny sweep through a LocalCluster ---------------------------------------------------------------


@pytest.mark.integration
def test_tiny_sweep_runs_resumes_and_summarises(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BLINDGRASP_GRASP_CACHE", str(tmp_path / "grasps"))
    config = sweep.SweepConfig(
        axes={"object": ("cylinder-25x80mm",), "mass": (0.1, 0.2), "reference": ("yaw+0.3",)},
        samples=2,
        seed=1,
        duration=0.3,
        ramp=0.2,
    )
    out = tmp_path / "sweep"
    client, cluster = sweep.make_client(None, 2)
    try:
        first = sweep.run_sweep(config, out, client=client, ros_fraction=0.0, progress=False)
        files = sorted((out / "trials").glob("*.json"))
        stamps = {p.name: p.stat().st_mtime_ns for p in files}
        second = sweep.run_sweep(config, out, client=client, ros_fraction=0.0, progress=False)
    finally:
        client.close()
        cluster.close()
    assert len(files) == 4  # 2 samples x 2 laws
    assert {p.name: p.stat().st_mtime_ns for p in sorted((out / "trials").glob("*.json"))} == stamps  # skipped
    results = [json.loads(p.read_text()) for p in files]
    assert all(r["outcome"] != "could_not_run" for r in results), [r.get("error") for r in results]
    assert {r["law"] for r in results} == {"proposed", "conventional"}
    summary = (out / "summary.md").read_text()
    assert "| proposed | 2 |" in summary
    assert "| conventional | 2 |" in summary
    assert "### mass" in summary
    # Each trial records the commit it ran at; the summary names that one, not the summary's own.
    from blindgrasp_trials.analysis.provenance import commit

    assert {r["commit"] for r in results} == {commit()}
    assert f"trials run at commit {commit()}" in summary
    assert first["rates"].keys() == second["rates"].keys()
    assert list(out.glob("heatmap-*.png")) == []  # one axis varies (mass): no pair of axes to map


def test_cli_is_argparse_compatible() -> None:
    # The trial parser keeps its options (the sweep builds on the same TrialSpec).
    assert isinstance(trial_parser(), argparse.ArgumentParser)


# -- one protocol, two hands --------------------------------------------------------------------------


@pytest.mark.integration
def test_in_process_and_ros_trials_agree(ros_env, tmp_path: Path) -> None:
    """The same short trial through the in-process hand and as ROS processes: the same outcome."""
    import subprocess

    from blindgrasp_trials.campaigns.suites import configured
    from blindgrasp_trials.orchestration.inprocess import run_inprocess

    spec = configured(
        TrialSpec("agree", "sphere", mass=0.2, reference=(0.0, 0.0, 0.0, 0.0, 0.0, 0.1), duration=1.5, ramp_time=0.5)
    )
    mine = run_inprocess(spec)
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec.to_dict()))
    trial = (
        Path(__file__).resolve().parents[3] / "install" / "blindgrasp_trials" / "lib" / "blindgrasp_trials" / "trial"
    )
    out = tmp_path / "ros"
    result = subprocess.run(
        [str(trial), "--spec", str(spec_path), "--out", str(out), "--no-progress"],
        env=ros_env, capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert result.returncode in (0, 3), result.stdout + result.stderr
    ros = json.loads((out / "metrics.json").read_text())
    assert sweep.judge(ros)["success"] == sweep.judge(mine)["success"]
    assert ros["dropped"] == mine["dropped"]
    assert ros["outcome"] == mine["outcome"]
    assert ros["virtual_frame"]["in_tolerance_at_end"] == mine["virtual_frame"]["in_tolerance_at_end"]
    for a, b, limit in zip(
        ros["virtual_frame"]["final_error"], mine["virtual_frame"]["final_error"], [0.005] * 3 + [0.05] * 3, strict=True
    ):
        assert abs(a - b) <= limit
    assert "added to the paper's law (ours): null-space posture" in (out / "summary.txt").read_text()
