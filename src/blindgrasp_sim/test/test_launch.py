"""launch/sim_launch.py stays valid: it parses, and builds a description where launch is installed."""

from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

import pytest

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "sim_launch.py"


def test_launch_file_defines_the_description_and_uses_installed_names():
    tree = ast.parse(LAUNCH.read_text())
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    text = LAUNCH.read_text()
    assert 'executable="sim"' in text
    assert '"config", "sim.yaml"' in text
    assert (LAUNCH.parents[1] / "config" / "sim.yaml").exists()


def test_launch_description_builds_where_launch_is_installed():
    if importlib.util.find_spec("launch_ros") is None:
        pytest.skip("launch_ros is not on the package index; this runs on a lab PC with ROS from apt")
    spec = importlib.util.spec_from_file_location("sim_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.generate_launch_description().entities


def test_config_file_matches_the_node_parameters():
    yaml = pytest.importorskip("yaml")
    params = yaml.safe_load((LAUNCH.parents[1] / "config" / "sim.yaml").read_text())["blindgrasp_sim"][
        "ros__parameters"
    ]
    node_source = (LAUNCH.parents[1] / "blindgrasp_sim" / "node.py").read_text()
    for name in params:
        assert re.search(rf'declare\(\s*"{name}"', node_source), name
