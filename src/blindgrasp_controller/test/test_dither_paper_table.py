"""The dither is the paper's appendix table, pinned to its literal numbers (not the module's constants).

Table "Dither Signal Parameters" of the paper (shared/reference/000_c3609dbf7ea3e437.txt, Appendix):
d_j = a_j sin(2π f t) + b_j, f = 150 Hz, per finger and joint 1..4; the ring finger has no dither.
"""

from __future__ import annotations

import numpy as np

from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import ControllerConfig, Mode, PidGains, ProposedController

# Joint indices of the Allegro V4: index 0-3, middle 4-7, ring 8-11, thumb 12-15.
PAPER_A = {
    "index": (0.0990, 0.0873, 0.0936, 0.0828),
    "middle": (0.0981, 0.0639, 0.0747, 0.0648),
    "thumb": (0.1152, 0.0720, 0.1224, 0.0648),
}
PAPER_B = {
    "index": (-0.0110, -0.0255, -0.0260, -0.0140),
    "middle": (-0.0175, -0.0045, -0.0065, -0.0040),
    "thumb": (-0.0250, -0.0130, -0.0180, 0.0010),
}
FIRST_JOINT = {"index": 0, "middle": 4, "thumb": 12}
RING = [8, 9, 10, 11]
DT = CONTROL_PERIOD


def test_the_dither_torques_are_the_papers_table_at_150_hz():
    # Every other term off and no torque limit: the torque is the dither alone.
    config = ControllerConfig(
        gains=PidGains(np.zeros(6), np.zeros(6), np.zeros(6)),
        internal_force_gain=0.0,
        hand_gravity_compensation=False,
        park_kp=0.0,
        park_kd=0.0,
        torque_limit=1e6,
        dither_enabled=True,
    )
    controller = ProposedController(config)
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    ok, message = controller.set_mode(Mode.TRACK)
    assert ok, message
    for k in range(1, 40):
        t = k * DT
        tau, info = controller.step(t, SPHERE_GRASP, np.zeros(16))
        assert info.dither_active
        phase = np.sin(2 * np.pi * 150.0 * t)
        for finger, first in FIRST_JOINT.items():
            expected = np.array(PAPER_A[finger]) * phase + np.array(PAPER_B[finger])
            np.testing.assert_allclose(tau[first : first + 4], expected, atol=1e-12, err_msg=f"{finger} at {t:.3f} s")
        np.testing.assert_array_equal(tau[RING], 0.0)
