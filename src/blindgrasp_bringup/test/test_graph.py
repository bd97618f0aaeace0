"""The node graph against the launch files, the config files and the nodes that read them."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest
import yaml
from blindgrasp_bringup.graph import (
    CAN_HAND,
    CONTROLLER,
    CONTROLLER_MARKERS,
    DEMO_CONTROLLER,
    DEMO_SIM,
    DRIVER,
    HAND_URDF,
    LAUNCHES,
    NODES,
    PALM_FRAME,
    RVIZ_CONFIG,
    SIM,
    SIM_MARKERS,
    Arg,
    NodeSpec,
    condition_cases,
    overrides_file,
    process_arguments,
    resolve,
    resolve_viewers,
    ros_arguments,
)

SRC = Path(__file__).resolve().parents[2]
LAUNCH_FILES = sorted(SRC.glob("*/launch/*.py"))


def declared_parameters(spec: NodeSpec) -> set[str]:
    """The parameters each node declares, read from its own table."""
    package = spec.package
    if spec == CAN_HAND:
        from blindgrasp_sim.can_hand import CAN_PARAMETERS, SIM_ONLY

        return (declared_parameters(SIM) - set(SIM_ONLY)) | set(CAN_PARAMETERS)
    if package == CONTROLLER.package:
        from blindgrasp_controller.params import PARAMS

        return set(PARAMS)
    if package == DRIVER.package:
        from allegro_can_driver.node import PARAMETERS

        return set(PARAMETERS)
    from blindgrasp_sim.parameters import PARAMS as SIM_PARAMS

    return set(SIM_PARAMS)


def test_every_config_file_is_keyed_by_the_name_of_the_node_that_reads_it():
    for spec in NODES.values():
        config = yaml.safe_load((SRC / spec.package / "config" / spec.config).read_text())
        assert list(config) == [spec.name], f"{spec.config} must be keyed by the node name {spec.name!r}"
        unknown = set(config[spec.name]["ros__parameters"]) - declared_parameters(spec)
        assert not unknown, f"{spec.config} sets parameters its node does not declare: {sorted(unknown)}"


def test_the_nodes_take_their_names_from_the_table():
    from blindgrasp_controller import params
    from blindgrasp_sim import can_hand, parameters

    assert (CONTROLLER.name, SIM.name) == (params.NODE_NAME, parameters.NODE_NAME)
    assert "CAN_HAND.name" in Path(can_hand.__file__).read_text()
    driver_source = (SRC / DRIVER.package / DRIVER.package / "node.py").read_text()
    assert "DRIVER.name" in driver_source


def test_every_launch_file_is_built_from_the_table():
    files = {path.name: path for path in LAUNCH_FILES}
    assert set(files) == set(LAUNCHES), "one table entry per launch file"
    for name, path in files.items():
        launch = LAUNCHES[name]
        assert path.parts[-3] == launch.package, f"{name} belongs in {launch.package}/launch"
        tree = ast.parse(path.read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "description"]
        assert [c.args[0].value for c in calls] == [name], f"{name} must return description({name!r})"
        constructed = {getattr(n.func, "id", "") for n in ast.walk(tree) if isinstance(n, ast.Call)}
        assert not constructed & {"Node", "LifecycleNode"}, f"{name} builds nodes outside the table"


@pytest.mark.parametrize("file", sorted(LAUNCHES))
def test_node_names_are_unique_and_overrides_are_declared_parameters(file):
    launch = LAUNCHES[file]
    for case in condition_cases(launch):
        nodes = resolve(launch, case)
        names = [node.spec.name for node in nodes]
        assert len(names) == len(set(names)), f"{file} {case}: two nodes named alike: {names}"
        for node in nodes:
            unknown = set(node.parameters) - declared_parameters(node.spec) - {"use_sim_time"}
            assert not unknown, f"{file} sets undeclared parameters of {node.spec.name}: {sorted(unknown)}"
    for item in launch.nodes:
        for value in item.overrides.values():
            if isinstance(value, Arg):
                assert launch.arg(value.name) == value, f"{file}: {value.name} is declared differently"


def test_the_can_rehearsal_runs_hub_hand_driver_and_controller_on_one_bus():
    launch = LAUNCHES["can_rehearsal_launch.py"]
    nodes = resolve(launch, {"hub": "/tmp/h.sock", "autostart": "true"})
    assert [n.spec for n in nodes] == [CAN_HAND, DRIVER, CONTROLLER]
    hand, driver, controller = nodes
    assert hand.parameters["channel"] == driver.parameters["channel"] == "/tmp/h.sock"
    assert driver.parameters["interface"] == "blindgrasp_loopback"
    assert driver.parameters["autostart"] is True
    assert controller.parameters["use_sim_time"] is False  # the CAN path runs in wall time: no /clock
    assert launch.arg("driver_delay").value("2.5") == 2.5
    (hub,) = launch.processes
    assert (hub.package, hub.executable) == ("allegro_can_driver", "loopback_hub")
    assert process_arguments(launch, hub, {"hub": "/tmp/h.sock"}) == [
        "--hub",
        "/tmp/h.sock",
        "--log",
        "/tmp/blindgrasp-can.log",
    ]
    from allegro_can_driver.loopback import main_parser

    main_parser().parse_args(process_arguments(launch, hub))  # the hub takes what the launch file gives it


def test_bringup_starts_exactly_one_joint_state_source():
    launch = LAUNCHES["bringup_launch.py"]
    simulated = resolve(launch, {"use_sim": "true"})
    hardware = resolve(launch, {"use_sim": "false", "channel": "can1"})
    assert [n.spec for n in simulated] == [SIM, CONTROLLER]
    assert [n.spec for n in hardware] == [DRIVER, CONTROLLER]
    assert simulated[1].parameters["use_sim_time"] is True
    assert hardware[1].parameters["use_sim_time"] is False
    assert hardware[0].parameters["channel"] == "can1"
    with pytest.raises(ValueError, match="true or false"):
        resolve(launch, {"use_sim": "maybe"})
    with pytest.raises(KeyError, match="no argument"):
        resolve(launch, {"use_simulator": "true"})


def test_the_simulated_bringup_runs_the_recorded_demos_settings():
    from blindgrasp_trials.campaigns import suites

    assert DEMO_SIM == {**suites.DEMO_SIM, "friction": suites.DEMO_FRICTION}
    assert {k: DEMO_CONTROLLER[k] for k in suites.DEMO_CONTROLLER} == suites.DEMO_CONTROLLER
    sphere_turn = suites.demo_trials()[0]
    assert sphere_turn.scenario == "sphere"
    assert sphere_turn.dither is DEMO_CONTROLLER["dither_enabled"]
    assert sphere_turn.mass_estimate == DEMO_CONTROLLER["nominal_object_mass"]


def test_process_arguments_are_what_launch_ros_gives_a_node():
    node = resolve(LAUNCHES["controller_launch.py"], {"namespace": "left_hand", "dither_enabled": "false"})[0]
    args = ros_arguments(node, "/cfg/controller.yaml", "/tmp/o.yaml")
    assert args == [
        "--ros-args",
        "-r",
        "__node:=controller",
        "-r",
        "__ns:=/left_hand",
        "--params-file",
        "/cfg/controller.yaml",
        "--params-file",
        "/tmp/o.yaml",
    ]
    assert overrides_file(node)["/**"]["ros__parameters"]["dither_enabled"] is False


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_description_builds_where_launch_is_installed(path):
    if importlib.util.find_spec("launch_ros") is None:
        pytest.skip("launch_ros is not on the package index: this runs on a lab PC with ROS from apt")
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.generate_launch_description().entities


def _installed_by_setup(package: str, path: str) -> bool:
    """Whether the package's setup.py data_files glob installs src/<package>/<path> at share/<package>/<path>."""
    setup = (SRC / package / "setup.py").read_text()
    folder, name = path.rsplit("/", 1)
    suffix = name.rsplit(".", 1)[1]
    return f'(f"share/{{PACKAGE}}/{folder}", glob("{folder}/*.{suffix}"))' in setup


def test_rviz_shows_the_shipped_urdf_and_the_nodes_markers():
    display = LAUNCHES["display_launch.py"]
    assert display.nodes == ()
    publisher, rviz = resolve_viewers(display, {"use_sim_time": "true"})
    assert (publisher.executable, rviz.executable) == ("robot_state_publisher", "rviz2")
    assert publisher.parameters == {"robot_description": HAND_URDF, "use_sim_time": True}
    assert rviz.arguments == ("-d", RVIZ_CONFIG)
    assert rviz.parameters == {"use_sim_time": True}
    for item in (HAND_URDF, RVIZ_CONFIG):
        assert (SRC / item.package / item.path).is_file(), item
        assert _installed_by_setup(item.package, item.path), f"{item.package}/setup.py does not install {item.path}"
    urdf = (SRC / HAND_URDF.package / HAND_URDF.path).read_text()
    # The fixed frame is the URDF's root link: a link no joint has as its child.
    assert f'<link name="{PALM_FRAME}">' in urdf
    assert f'<child link="{PALM_FRAME}"/>' not in urdf
    config = yaml.safe_load((SRC / RVIZ_CONFIG.package / RVIZ_CONFIG.path).read_text())["Visualization Manager"]
    assert config["Global Options"]["Fixed Frame"] == PALM_FRAME
    topics = {d["Class"].split("/")[-1]: [] for d in config["Displays"]}
    for d in config["Displays"]:
        value = d.get("Topic", d.get("Description Topic", {})).get("Value")
        if value:
            topics[d["Class"].split("/")[-1]].append(value)
    assert topics["RobotModel"] == ["robot_description"]  # what robot_state_publisher publishes
    assert sorted(topics["MarkerArray"]) == sorted([CONTROLLER_MARKERS, SIM_MARKERS])
    # Relative names: RViz in a hand's namespace shows that hand.
    assert not any(t.startswith("/") for values in topics.values() for t in values)


def test_bringup_starts_the_viewers_only_when_asked():
    bringup = LAUNCHES["bringup_launch.py"]
    assert resolve_viewers(bringup) == []
    simulated = resolve_viewers(bringup, {"rviz": "true"})
    assert [v.executable for v in simulated] == ["robot_state_publisher", "rviz2"]
    assert all(v.parameters["use_sim_time"] is True for v in simulated)  # the simulator's clock
    hardware = resolve_viewers(bringup, {"rviz": "true", "use_sim": "false"})
    assert all(v.parameters["use_sim_time"] is False for v in hardware)
    assert {"rviz": "true", "use_sim": "true"} in condition_cases(bringup)
