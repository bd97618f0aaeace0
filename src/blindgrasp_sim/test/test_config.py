"""config/sim.yaml sets only parameters the node declares (launch files: blindgrasp_bringup's tests)."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

PKG = Path(__file__).resolve().parents[1]


def test_config_file_matches_the_node_parameters():
    params = yaml.safe_load((PKG / "config" / "sim.yaml").read_text())["blindgrasp_sim"]["ros__parameters"]
    node_source = (PKG / "blindgrasp_sim" / "node.py").read_text()
    for name in params:
        assert re.search(rf'declare\(\s*"{name}"', node_source), name
