"""The generated hand model: loads without warnings, vendor masses, positive-definite inertias."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from allegro_description.geometry import PALM_MASS, RIGHT_HAND
from allegro_description.joints import FINGERTIP_LINKS, JOINT_NAMES
from blindgrasp_sim.physics.scenarios import SCENARIOS
from blindgrasp_sim.physics.urdf import hand_urdf

LOAD_SCRIPT = """
import os, sys, tempfile
import pybullet as p
from blindgrasp_sim.physics.urdf import hand_urdf
from blindgrasp_sim.physics.scenarios import SCENARIOS
client = p.connect(p.DIRECT)
d = tempfile.mkdtemp()
texts = [hand_urdf(), hand_urdf(armature=0.005)] + [s.object.urdf() for s in SCENARIOS.values()]
for i, text in enumerate(texts):
    path = os.path.join(d, f"m{i}.urdf")
    open(path, "w").write(text)
    body = p.loadURDF(path, useFixedBase=i < 2, flags=p.URDF_USE_INERTIA_FROM_FILE)
    assert body >= 0
sys.stdout.flush()
print("LOADED", p.getNumJoints(0), p.getNumJoints(1))
"""


def test_model_and_objects_load_without_warnings():
    # pybullet writes its warnings from C to the process's stdout/stderr: run the load in a child.
    out = subprocess.run([sys.executable, "-c", LOAD_SCRIPT], capture_output=True, text=True, timeout=60, check=False)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text
    assert "LOADED 20 20" in text  # 16 revolute + 4 fixed tip joints, without and with armature
    lines = [
        line for line in text.splitlines() if line.strip() and not line.startswith(("pybullet build time", "LOADED"))
    ]
    assert not [line for line in lines if "warn" in line.lower() or "error" in line.lower()], lines
    assert lines == [], lines


def test_names_masses_limits_and_inertias():
    root = ET.fromstring(hand_urdf())
    joints = {j.get("name"): j for j in root.iter("joint")}
    revolute = [name for name, j in joints.items() if j.get("type") == "revolute"]
    assert sorted(revolute) == sorted(JOINT_NAMES)
    links = {link.get("name"): link for link in root.iter("link")}
    for tip in FINGERTIP_LINKS.values():
        assert tip in links
    total = sum(float(link.find("inertial/mass").get("value")) for link in links.values())
    expected = PALM_MASS + sum(sum(f.link_masses) + f.tip_mass for f in RIGHT_HAND.values())
    assert total == np.float64(expected).item() or abs(total - expected) < 1e-9
    for link in links.values():
        inertia = link.find("inertial/inertia")
        ixx, iyy, izz = (float(inertia.get(k)) for k in ("ixx", "iyy", "izz"))
        assert min(ixx, iyy, izz) > 0
        # Triangle inequality of principal moments: a physical rigid body.
        assert ixx + iyy >= izz
        assert iyy + izz >= ixx
        assert ixx + izz >= iyy
    lower = float(joints["joint_12.0"].find("limit").get("lower"))
    assert lower == RIGHT_HAND["thumb"].joints[0].lower


def test_object_inertias_are_physical():
    for scenario in SCENARIOS.values():
        inertia = scenario.object.inertia()
        assert np.all(np.linalg.eigvalsh(inertia) > 0)


def test_shipped_urdf_is_the_generated_one():
    # urdf/allegro_hand_right.urdf (for robot_state_publisher / rviz) must not drift from the code:
    # regenerate it with python -c "from blindgrasp_sim.physics.urdf import hand_urdf; print(hand_urdf(), end='')"
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[1] / "urdf" / "allegro_hand_right.urdf"
    assert shipped.read_text() == hand_urdf()


def test_armature_adds_its_inertia_about_each_joint_axis():
    import pybullet as p

    from blindgrasp_sim.physics.urdf import with_armature

    # The disc tensor: +I_a about the axis, +I_a/2 about the perpendicular ones, whatever the rotation.
    tensor = with_armature((1e-6, 2e-6, 3e-6), (0.3, -0.7, 0.0), (0.0, 1.0, 0.0), 1e-3)
    assert np.allclose(tensor, tensor.T)
    principal = np.sort(np.linalg.eigvalsh(tensor))
    assert principal[2] <= principal[0] + principal[1]  # a rigid body's triangle inequality
    assert np.isclose(np.trace(tensor), 6e-6 + 2e-3)
    # In pybullet, the distal joints (no child joint about a parallel axis) gain exactly I_a.
    import os
    import tempfile

    diagonals = []
    client = p.connect(p.DIRECT)
    try:
        for armature in (0.0, 1e-3):
            path = os.path.join(tempfile.mkdtemp(), f"hand{armature:g}.urdf")
            with open(path, "w") as handle:
                handle.write(hand_urdf(armature=armature))
            body = p.loadURDF(path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
            movable = [
                j
                for j in range(p.getNumJoints(body, physicsClientId=client))
                if p.getJointInfo(body, j, physicsClientId=client)[2] != p.JOINT_FIXED
            ]
            q = [0.1] * len(movable)
            diagonals.append(np.diag(np.array(p.calculateMassMatrix(body, q, physicsClientId=client))))
    finally:
        p.disconnect(client)
    distal = [3, 7, 11, 15]
    assert np.allclose(diagonals[1][distal] - diagonals[0][distal], 1e-3, rtol=1e-3)
    assert np.all(diagonals[1] - diagonals[0] >= 1e-3 * (1 - 1e-3))
    with pytest.raises(ValueError, match="armature"):
        hand_urdf(armature=[1e-3] * 3)
    with pytest.raises(ValueError, match="armature"):
        hand_urdf(armature=-1e-3)
