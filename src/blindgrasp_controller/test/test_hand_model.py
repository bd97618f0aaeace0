"""The controller's hand model against an independent chain, finite differences and pybullet."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.geometry import RIGHT_HAND
from allegro_description.joints import FINGERS, FINGERTIP_LINKS
from blindgrasp_controller.hand_model import HandModel, skew

RNG = np.random.default_rng(42)
MODEL = HandModel()


def random_q(rng: np.random.Generator = RNG) -> np.ndarray:
    lo, hi = MODEL.limits[:, 0], MODEL.limits[:, 1]
    return lo + (hi - lo) * rng.random(16)


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def _homogeneous(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot, pos
    return out


def reference_tips(q: np.ndarray) -> np.ndarray:
    """Tip frames by 4x4 homogeneous transforms straight from the URDF table (no shared code)."""
    tips = []
    for f, name in enumerate(FINGERS):
        geo = RIGHT_HAND[name]
        T = np.eye(4)
        for j, joint in enumerate(geo.joints):
            r, p, y = joint.rpy
            T = T @ _homogeneous(_rot("z", y) @ _rot("y", p) @ _rot("x", r), np.array(joint.xyz))
            axis = np.array(joint.axis) / np.linalg.norm(joint.axis)
            K = skew(axis)
            angle = q[4 * f + j]
            T = T @ _homogeneous(np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K, np.zeros(3))
        tips.append((T @ np.array([*geo.tip_xyz, 1.0]))[:3])
    return np.array(tips)


def test_fingertips_match_an_independent_transform_chain():
    for _ in range(20):
        q = random_q()
        np.testing.assert_allclose(MODEL.fingertip_positions(q), reference_tips(q), atol=1e-12)


def test_zero_pose_middle_finger_is_straight_up():
    # Middle finger at q = 0: base 0.0007 + 0.0164 + 0.054 + 0.0384 + 0.0267 along +z.
    tips = MODEL.fingertip_positions(np.zeros(16))
    np.testing.assert_allclose(tips[1], [0.0, 0.0, 0.0007 + 0.0164 + 0.054 + 0.0384 + 0.0267], atol=1e-12)


def test_tip_jacobians_match_finite_differences():
    h = 1e-7
    for _ in range(5):
        q = random_q()
        jac = MODEL.jacobians(q)
        for f in range(4):
            for j in range(4):
                dq = np.zeros(16)
                dq[4 * f + j] = h
                fd = (MODEL.fingertip_positions(q + dq) - MODEL.fingertip_positions(q - dq)) / (2 * h)
                np.testing.assert_allclose(jac[f][:, j], fd[f], atol=1e-7)
                others = [g for g in range(4) if g != f]
                np.testing.assert_allclose(fd[others], 0.0, atol=1e-12)


def test_spatial_jacobian_angular_part_matches_rotation_differences():
    h = 1e-7
    q = random_q()
    spatial = MODEL.spatial_jacobians(q)
    base = MODEL.forward(q).tip_rotations
    for f in range(4):
        for j in range(4):
            dq = np.zeros(16)
            dq[4 * f + j] = h
            dR = (MODEL.forward(q + dq).tip_rotations[f] - base[f]) / h
            W = dR @ base[f].T
            omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
            np.testing.assert_allclose(spatial[f][3:, j], omega, atol=1e-6)


def test_hand_jacobian_is_the_jacobian_of_an_offset_tip_point():
    offset = np.tile([0.005, -0.003, 0.008], (4, 1))
    model = HandModel(tip_points=offset)
    q = random_q()
    J_h = model.hand_jacobian(q, fingers=(0, 1, 3))
    h = 1e-7
    for col in range(16):
        dq = np.zeros(16)
        dq[col] = h
        fd = (model.fingertip_positions(q + dq) - model.fingertip_positions(q - dq)) / (2 * h)
        np.testing.assert_allclose(J_h[:, col], fd[[0, 1, 3]].reshape(-1), atol=1e-7)


def test_gravity_torques_are_the_gradient_of_potential_energy():
    g = np.array([0.3, -2.0, -9.5])

    def potential(q: np.ndarray) -> float:
        coms = MODEL.forward(q).coms
        return float(-np.sum(MODEL.link_masses[..., None] * coms * g))

    h = 1e-6
    for _ in range(3):
        q = random_q()
        fd = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(16)])
        np.testing.assert_allclose(MODEL.gravity_torques(q, g), fd, atol=1e-8)


def test_overrides_change_the_model_and_bad_values_are_refused():
    tips = np.array(MODEL.tip_offsets)
    tips[1, 2] += 0.01
    longer = HandModel(tip_offsets=tips)
    assert longer.fingertip_positions(np.zeros(16))[1, 2] == pytest.approx(
        MODEL.fingertip_positions(np.zeros(16))[1, 2] + 0.01
    )
    masses = np.array(MODEL.link_masses) * 2.0
    np.testing.assert_allclose(
        HandModel(link_masses=masses).gravity_torques(random_q(np.random.default_rng(1))),
        2.0 * MODEL.gravity_torques(random_q(np.random.default_rng(1))),
    )
    with pytest.raises(ValueError, match="shape"):
        HandModel(tip_offsets=np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        HandModel(link_masses=np.full((4, 5), np.nan))
    with pytest.raises(ValueError, match=">= 0"):
        HandModel(link_masses=-np.ones((4, 5)))


def test_bad_joint_vectors_are_refused():
    with pytest.raises(ValueError, match="shape"):
        MODEL.fingertip_positions(np.zeros(12))
    q = np.zeros(16)
    q[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        MODEL.forward(q)


def _urdf_from_geometry(model: HandModel) -> str:
    """A minimal URDF of the controller model's own geometry (masses at the model's centres of mass)."""
    inertia = '<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/>'
    parts = ['<robot name="check">', f'<link name="palm"><inertial><mass value="0.4"/>{inertia}</inertial></link>']
    for f, name in enumerate(FINGERS):
        parent = "palm"
        for j, joint in enumerate(RIGHT_HAND[name].joints):
            link = f"link_{4 * f + j}.0"
            com = " ".join(f"{v:.9f}" for v in model.link_coms[f, j])
            mass = model.link_masses[f, j]
            parts.append(
                f'<link name="{link}"><inertial><origin xyz="{com}"/><mass value="{mass}"/>{inertia}</inertial></link>'
            )
            xyz, rpy, axis = (" ".join(f"{v:.9f}" for v in vec) for vec in (joint.xyz, joint.rpy, joint.axis))
            parts.append(
                f'<joint name="joint_{4 * f + j}.0" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
                f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
                f'<limit lower="-3" upper="3" effort="1" velocity="10"/></joint>'
            )
            parent = link
        tip = FINGERTIP_LINKS[name]
        tip_xyz = " ".join(f"{v:.9f}" for v in RIGHT_HAND[name].tip_xyz)
        parts.append(
            f'<link name="{tip}"><inertial><mass value="{model.link_masses[f, 4]}"/>{inertia}</inertial></link>'
        )
        parts.append(
            f'<joint name="{tip}_joint" type="fixed"><parent link="{parent}"/><child link="{tip}"/>'
            f'<origin xyz="{tip_xyz}"/></joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


def test_model_agrees_with_pybullet_on_tips_jacobians_and_gravity(tmp_path):
    import pybullet  # always installed (requirements/sim.txt): a missing one fails

    path = tmp_path / "hand.urdf"
    path.write_text(_urdf_from_geometry(MODEL))
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(
            str(path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
        )
        count = pybullet.getNumJoints(body, physicsClientId=client)
        infos = [pybullet.getJointInfo(body, i, physicsClientId=client) for i in range(count)]
        names = {info[12].decode(): i for i, info in enumerate(infos)}
        movable = [i for i, info in enumerate(infos) if info[2] == pybullet.JOINT_REVOLUTE]
        assert len(movable) == 16
        pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
        rng = np.random.default_rng(7)
        for _ in range(10):
            q = random_q(rng)
            for k, joint in enumerate(movable):
                pybullet.resetJointState(body, joint, q[k], physicsClientId=client)
            ours = MODEL.forward(q)
            for f, name in enumerate(FINGERS):
                state = pybullet.getLinkState(body, names[FINGERTIP_LINKS[name]], physicsClientId=client)
                np.testing.assert_allclose(ours.tip_points[f], state[4], atol=1e-6)
                lin, _ = pybullet.calculateJacobian(
                    body, names[FINGERTIP_LINKS[name]], [0, 0, 0], list(q), [0.0] * 16, [0.0] * 16,
                    physicsClientId=client,
                )  # fmt: skip
                np.testing.assert_allclose(np.array(lin)[:, 4 * f : 4 * f + 4], ours.tip_jacobians()[f], atol=1e-6)
            tau = pybullet.calculateInverseDynamics(body, list(q), [0.0] * 16, [0.0] * 16, physicsClientId=client)
            np.testing.assert_allclose(MODEL.gravity_torques(q), tau, atol=1e-6)
    finally:
        pybullet.disconnect(client)
