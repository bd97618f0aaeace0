"""The generated hand model: loads without warnings, vendor masses, positive-definite inertias."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from allegro_description.geometry import RIGHT_HAND
from allegro_description.joints import FINGERTIP_LINKS, JOINT_NAMES
from blindgrasp_sim.physics.scenarios import SCENARIOS
from blindgrasp_sim.physics.urdf import hand_urdf

# shared/reference/allegro-v4.md: palm 0.4154 kg; finger links 0.0119, 0.065, 0.0355, 0.0096, tip 0.0168;
# thumb links 0.0176, 0.0119, 0.038, 0.0388, tip 0.0168 (links 0-3, 4-7, 8-11: index, middle, ring).
VENDOR_MASSES = {
    "palm_link": 0.4154,
    **{f"link_{4 * f + j}.0": m for f in range(3) for j, m in enumerate((0.0119, 0.065, 0.0355, 0.0096))},
    **{f"link_{4 * f + 3}.0_tip": 0.0168 for f in range(3)},
    "link_12.0": 0.0176, "link_13.0": 0.0119, "link_14.0": 0.038, "link_15.0": 0.0388, "link_15.0_tip": 0.0168,
}  # fmt: skip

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
    masses = {name: float(link.find("inertial/mass").get("value")) for name, link in links.items()}
    # The vendor's literal masses (shared/reference/allegro-v4.md), not the geometry module's constants.
    assert masses == VENDOR_MASSES
    assert sum(masses.values()) == pytest.approx(0.4154 + 3 * (0.0119 + 0.065 + 0.0355 + 0.0096 + 0.0168)
                                                 + (0.0176 + 0.0119 + 0.038 + 0.0388 + 0.0168), abs=1e-12)  # fmt: skip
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


def _solid_inertia(shape: str, size: tuple[float, ...], m: float) -> np.ndarray:
    """Textbook principal moments of a uniform solid about its centre (cylinder axis along z)."""
    if shape == "sphere":
        return np.full(3, 2.0 / 5.0 * m * size[0] ** 2)
    if shape == "cube":
        return np.full(3, m * size[0] ** 2 / 6.0)
    if shape == "prism":
        a, b, c = size
        return m / 12.0 * np.array([b**2 + c**2, a**2 + c**2, a**2 + b**2])
    r, h = size
    return np.array([m * (3 * r**2 + h**2) / 12.0, m * (3 * r**2 + h**2) / 12.0, m * r**2 / 2.0])


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_object_inertias_are_the_solids_and_pybullet_uses_them(name, tmp_path):
    """The inertia the simulator gives each object is the uniform solid's, and pybullet loads that one.

    (Positive eigenvalues alone prove nothing: inertia() clamps them.)
    """
    import pybullet as p

    obj = SCENARIOS[name].object
    solid = _solid_inertia(obj.shape, obj.size, obj.mass)
    np.testing.assert_allclose(obj.inertia(), np.diag(solid), rtol=1e-12, atol=0)
    path = tmp_path / f"{name}.urdf"
    path.write_text(obj.urdf())
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(path), flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    finally:
        p.disconnect(client)
    assert info[0] == pytest.approx(obj.mass, rel=1e-12)
    np.testing.assert_allclose(np.sort(info[2]), np.sort(solid), rtol=1e-5)


def test_an_offset_centre_of_mass_moves_the_inertia_by_the_parallel_axis_rule():
    from blindgrasp_sim.physics.objects import ObjectSpec

    # A 0.2 kg cube, 6 cm, ballast 5 mm off along x: about the CoM, I = I_c - m(|d|² I - d dᵀ).
    cube = ObjectSpec("cube", (0.06,), 0.2, com_offset=(0.005, 0.0, 0.0))
    i_c = 0.2 * 0.06**2 / 6.0
    np.testing.assert_allclose(cube.inertia(), np.diag([i_c, i_c - 0.2 * 0.005**2, i_c - 0.2 * 0.005**2]), rtol=1e-12)
    # An offset so far out that the rule would go below half the centroid moment: held at that floor
    # about the two axes across the offset, the moment about the offset axis untouched.
    far = ObjectSpec("cube", (0.06,), 0.2, com_offset=(0.0, 0.0, 0.03))
    np.testing.assert_allclose(np.diag(far.inertia()), [0.5 * i_c, 0.5 * i_c, i_c], rtol=1e-12)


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
