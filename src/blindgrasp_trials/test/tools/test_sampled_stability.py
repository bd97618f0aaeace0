"""tools/sampled_stability.py: the λ·T figure behind the simulator's joint_armature default."""

from __future__ import annotations

import numpy as np

from blindgrasp_controller.law.gains import PAPER_HARDWARE
from blindgrasp_sim.physics import PhysicsSettings, World, get_scenario


def test_damping_is_the_laws_velocity_gain_and_the_armature_makes_it_sampled_stable(sampled_stability):
    lam = {}
    for armature in (0.0, 0.01):
        with World(PhysicsSettings(joint_armature=(armature,))) as world:
            world.reset(get_scenario("sphere"))
            q = world.read().position
            mass = sampled_stability.mass_matrix(world, q)
        damping, stiffness = sampled_stability.law_jacobians(PAPER_HARDWARE, q)
        assert damping.shape == stiffness.shape == mass.shape == (12, 12)
        # The 12 used joints; the law damps them through its 6 task axes (K_d), so D has rank >= 6.
        assert np.linalg.matrix_rank(damping, tol=1e-6) >= 6
        assert np.all(np.linalg.eigvalsh(mass) > 0)
        lam[armature] = np.max(np.abs(np.linalg.eigvals(np.linalg.solve(mass, damping)))) * sampled_stability.T
    # The README's claim: bare links are far beyond the explicit-sampling bound, 0.01 kg·m² is inside.
    assert lam[0.0] > 10.0
    assert lam[0.01] < 2.0
