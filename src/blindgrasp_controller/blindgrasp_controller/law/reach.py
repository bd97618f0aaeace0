"""Can the hand make a commanded motion from its current grasp? A check on the controller's own model.

The tip triangle is moved rigidly with the task frame from x to the goal (what the law asks of the
joints), in steps along the ramp's straight line, each finger following by damped least-squares
IK on the controller's HandModel. The motion is reachable when every step keeps the used joints
`margin` inside their limits and every tip on its target. Pure NumPy; used by set_reference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from allegro_description.joints import FINGER_JOINTS, FINGERS
from allegro_description.transforms import euler_xyz_matrix
from blindgrasp_controller.hand_model import HandModel

STEPS = 10  # points along the motion
IK_ITERATIONS = 10
IK_DAMPING = 1e-5  # m², damped least squares
MAX_RESIDUAL = 0.003  # m a tip may miss its target


@dataclass(frozen=True)
class Reach:
    """The answer: reachable, and where and why not."""

    reachable: bool
    margin: float  # smallest joint-limit margin along the motion [rad]
    fraction: float  # how far along the motion the check got (1.0 when reachable)
    reason: str


def check_motion(
    model: HandModel,
    q: np.ndarray,
    fingers: tuple[str, ...],
    x_from: np.ndarray,
    x_to: np.ndarray,
    *,
    margin: float,
    rotation_of: Callable[[np.ndarray], np.ndarray] = euler_xyz_matrix,
) -> Reach:
    """Whether the fingers can carry their tips rigidly from task frame x_from to x_to.

    The joints are held `margin` inside their limits (a joint already nearer stays where it is
    or moves away), as the hand's stops hold them; the motion is out of reach where a tip then
    misses its target by more than MAX_RESIDUAL.
    """
    q = np.array(q, dtype=float)
    idx = [FINGERS.index(f) for f in fingers]
    tips0 = model.fingertip_positions(q)[idx]
    p0, r0 = x_from[:3], rotation_of(x_from[3:])
    local = (tips0 - p0) @ r0  # tips in the frame at the start (rows)
    joints = [list(FINGER_JOINTS[f]) for f in fingers]
    used = [j for js in joints for j in js]
    lower = np.minimum(model.limits[:, 0] + margin, q)
    upper = np.maximum(model.limits[:, 1] - margin, q)
    x_to = np.array(x_to, dtype=float)
    x_to[3:] = x_from[3:] + (x_to[3:] - x_from[3:] + np.pi) % (2.0 * np.pi) - np.pi  # the short way round
    worst = np.inf
    for k in range(1, STEPS + 1):
        s = k / STEPS
        x = x_from + s * (x_to - x_from)
        targets = x[:3] + local @ rotation_of(x[3:]).T
        for _ in range(IK_ITERATIONS):
            kin = model.forward(q)
            jac = kin.tip_jacobians()
            for i, f in enumerate(idx):
                J = jac[f]
                q[joints[i]] += J.T @ np.linalg.solve(J @ J.T + IK_DAMPING * np.eye(3), targets[i] - kin.tip_points[f])
            q = np.clip(q, lower, upper)
        residual = np.linalg.norm(model.fingertip_positions(q)[idx] - targets, axis=1)
        room = np.minimum(q[used] - model.limits[used, 0], model.limits[used, 1] - q[used])
        worst = min(worst, float(room.min()))
        if residual.max() > MAX_RESIDUAL:
            i = int(np.argmax(residual))
            at_limit = [j for j in joints[i] if q[j] <= lower[j] + 1e-9 or q[j] >= upper[j] - 1e-9]
            why = f" (joint {', '.join(map(str, at_limit))} at its limit)" if at_limit else ""
            return Reach(
                False,
                worst,
                s,
                f"the {fingers[i]} tip misses its target by {residual[i] * 1e3:.1f} mm {s:.0%} of the way{why}",
            )
    return Reach(True, worst, 1.0, f"reachable, {worst:.3f} rad from the nearest joint limit")
