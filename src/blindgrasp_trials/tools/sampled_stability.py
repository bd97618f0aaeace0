"""Sampled-data stability of the controller's joint-space damping on the simulated hand.

For each scenario's formed grasp and each joint armature, prints λ_max(M⁻¹ D)·T and
λ_max(M⁻¹ K)·T²: D = −∂τ/∂q̇ and K = −∂τ/∂q of the control law (finite differences, HOLD, no
torque limit), M pybullet's joint-space mass matrix of index, middle and thumb, T = 3 ms. Explicit
sampling of a damping term needs λ·T < 2. This is how the simulator's `joint_armature` default and
the `paper-sim` rotational kd_scale were chosen (README "Results").

    ./blindgrasp exec python src/blindgrasp_trials/tools/sampled_stability.py [--armature 0 0.002 0.01]
"""

from __future__ import annotations

import argparse

import numpy as np
import pybullet as p

from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.law.controller import ControllerConfig, Mode, make_controller
from blindgrasp_controller.law.gains import PROFILES, PidGains
from blindgrasp_sim.physics import PhysicsSettings, World, get_scenario

T = CONTROL_PERIOD  # s
USED = [i for i in range(16) if i not in (8, 9, 10, 11)]  # the ring finger is parked


def law_jacobians(gains: PidGains, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D, K): −∂τ/∂q̇ and −∂τ/∂q of the proposed law in HOLD at q, on the used joints."""
    config = ControllerConfig(gains=gains, torque_limit=np.full(16, 1e6), tolerance_gating=False)
    ctrl = make_controller("proposed", config)
    zero = np.zeros(16)
    ctrl.step(0.0, q, zero)
    ctrl.set_mode(Mode.HOLD)
    base, _ = ctrl.step(0.0, q, zero)  # same t: the integrator does not move
    h = 1e-6
    damping, stiffness = np.zeros((16, 16)), np.zeros((16, 16))
    for j in range(16):
        dq = np.zeros(16)
        dq[j] = h
        damping[:, j] = -(ctrl.step(0.0, q, dq)[0] - base) / h
        stiffness[:, j] = -(ctrl.step(0.0, q + dq, zero)[0] - base) / h
    return damping[np.ix_(USED, USED)], stiffness[np.ix_(USED, USED)]


def mass_matrix(world: World, q: np.ndarray) -> np.ndarray:
    """The joint-space mass matrix (pybullet) at q, driver order, used joints."""
    hand, client = world.hand, world.client
    movable = [
        j
        for j in range(p.getNumJoints(hand, physicsClientId=client))
        if p.getJointInfo(hand, j, physicsClientId=client)[2] != p.JOINT_FIXED
    ]
    order = [movable.index(i) for i in world.joint_ids]
    full = np.array(p.calculateMassMatrix(hand, [float(v) for v in q], physicsClientId=client))
    return full[np.ix_(order, order)][np.ix_(USED, USED)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--armature", type=float, nargs="+", default=[0.0, 0.002, 0.005, 0.01])
    parser.add_argument("--scenarios", nargs="+", default=["sphere", "cube", "paper-prism"])
    parser.add_argument("--kd-rotation-scale", type=float, nargs="+", default=[1.0, 0.1])
    args = parser.parse_args()
    print("scenario     gains             kd_rot  armature  λ(M⁻¹D)·T  λ(M⁻¹K)·T²  max diag D [N·m·s/rad]")
    for name in args.scenarios:
        for armature in args.armature:
            with World(PhysicsSettings(joint_armature=(armature,))) as world:
                world.reset(get_scenario(name))
                q = world.read().position
                mass = mass_matrix(world, q)
            for profile in ("paper_hardware", "paper_simulation"):
                for scale in args.kd_rotation_scale:
                    gains = PROFILES[profile].scaled(kd=np.array([1.0, 1.0, 1.0, scale, scale, scale]))
                    damping, stiffness = law_jacobians(gains, q)
                    lam_d = np.max(np.abs(np.linalg.eigvals(np.linalg.solve(mass, damping)))) * T
                    lam_k = np.max(np.abs(np.linalg.eigvals(np.linalg.solve(mass, stiffness)))) * T * T
                    print(
                        f"{name:12s} {profile:17s} {scale:6g}  {armature:8g}  {lam_d:9.2f}  {lam_k:10.3f}  "
                        f"{np.max(np.diag(damping)):.2f}"
                    )


if __name__ == "__main__":
    main()
