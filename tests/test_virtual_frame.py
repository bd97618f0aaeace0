"""One virtual frame: the controller's law, the simulator's grasp planner and the trial analysis agree to the bit."""

from __future__ import annotations

import numpy as np

from allegro_description.joints import FINGERS
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import ProposedController, compute_frame
from blindgrasp_sim.physics.grasp import GRASP_FINGERS, euler_beta
from blindgrasp_sim.physics.kinematics import fingertip_positions
from blindgrasp_trials.analysis.trial import virtual_frame_from_joints
from blindgrasp_trials.bags.trialdata import JointSeries

RNG = np.random.default_rng(3)
DT = 0.003


def _joints(n: int) -> np.ndarray:
    return SPHERE_GRASP + RNG.uniform(-0.05, 0.05, size=(n, 16))


def test_the_analysis_recomputes_the_x_the_law_computed_from_the_same_joints():
    q = _joints(5)
    law = ProposedController()
    seen = np.array([law.step(k * DT, q[k], np.zeros(16))[1].x for k in range(len(q))])
    series = JointSeries(t=np.arange(len(q)) * DT, position=q, velocity=np.zeros_like(q), effort=np.zeros_like(q))
    recomputed = virtual_frame_from_joints(series, [0.0] * 6, [0.01] * 6)
    np.testing.assert_array_equal(recomputed.x, seen)


def test_the_grasp_planner_judges_the_beta_of_the_laws_frame():
    # The simulator's own kinematics (its tips), the law's frame of those tips: the same β.
    rows = [FINGERS.index(f) for f in GRASP_FINGERS]
    for q in _joints(5):
        tips = fingertip_positions(q)[rows]
        assert euler_beta(tips) == compute_frame(tips).euler[1]
