"""The open hand a grasp is taken from: a pre-grasp posture derived from the planned grasp.

The controller's GRASP mode closes each used fingertip on a straight line toward the centroid c'
of the tips at the moment GRASP was commanded. For that closing to land the tips on the planned
tip positions p_i (index, middle, thumb), each tip starts on the line from c' through p_i, farther
out: p_i' = c' + k_i (p_i - c'), k_i >= 1. The lines meet in the centroid of the p_i' when
c' = sum(k_i p_i) / sum(k_i), so a tip that backs off more moves c' toward itself: for the
back-offs b_i = (k_i - 1) |p_i - c'| asked for, c' and the k_i are found by a fixed-point
iteration, and every closing line passes through its planned position.

Each finger's posture is solved with the hand's kinematics (kinematics.solve_fingertip_ik, inside
the joint limits) from the grasp posture. A tip that cannot back off as far as asked (the thumb
of a pinch is usually at its reach already) backs off less (SHRINK per round, not below
MIN_BACKOFF); the others keep theirs. The unused ring finger keeps its parked posture. Pure NumPy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from allegro_description.joints import FINGER_JOINTS
from blindgrasp_sim.physics.grasp import GRASP_FINGERS, LINK_CLEARANCE, GraspPlan
from blindgrasp_sim.physics.kinematics import finger_limits, fingertip_position, link_sample_points, solve_fingertip_ik
from blindgrasp_sim.physics.objects import ObjectSpec, signed_distance

DEFAULT_DISTANCE = 0.03  # m each tip backs off from its planned position, as far as the joints allow
MAX_RESIDUAL = 5e-4  # m a pre-grasp tip may miss its line point
SHRINK = 0.8  # a tip's back-off is reduced by this factor while it cannot reach its point ...
MIN_BACKOFF = 0.003  # ... down to this [m]
PREGRASP_POSTURE = "pregrasp"  # the name the posture goes by in the controller's posture table


@dataclass(frozen=True)
class PreGrasp:
    """An open hand from which closing toward the tips' centroid lands the tips on the planned contacts."""

    q: np.ndarray  # (16,) joint angles [rad], driver order
    tips: np.ndarray  # (3, 3) tip-sphere centres of index, middle, thumb at q [m]
    contact_tips: np.ndarray  # (3, 3) the tip centres of the planned grasp (plan.q_contact)
    centroid: np.ndarray  # (3,) c', the centroid of the pre-grasp tips: the point GRASP closes toward
    backoff: np.ndarray  # (3,) how far each tip is from its planned position [m]
    distance: float  # m, the back-off asked for (a tip whose joints do not allow it backs off less)
    residual: float  # m, the largest miss of a tip from its point on its closing line
    limit_margin: float  # rad, the smallest distance of a grasp joint from its limits

    def as_posture(self) -> list[float]:
        """The 16 angles as a posture-table entry (blindgrasp_controller.postures)."""
        return [float(v) for v in self.q]


def closing_centre(contact: np.ndarray, backoff: np.ndarray, iterations: int = 50) -> np.ndarray:
    """The closing centre c': p_i' = c' + k_i (p_i - c') centred on c', |p_i' - p_i| = backoff_i (module docstring)."""
    centre = contact.mean(axis=0)
    for _ in range(iterations):
        k = 1.0 + backoff / np.maximum(np.linalg.norm(contact - centre, axis=1), 1e-9)
        new = (k[:, None] * contact).sum(axis=0) / k.sum()
        if np.linalg.norm(new - centre) < 1e-10:
            return new
        centre = new
    return centre


def _targets(contact: np.ndarray, backoff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    centre = closing_centre(contact, backoff)
    radial = contact - centre
    return centre, contact + backoff[:, None] * radial / np.linalg.norm(radial, axis=1, keepdims=True)


def pregrasp(plan: GraspPlan, distance: float = DEFAULT_DISTANCE) -> PreGrasp:
    """The pre-grasp posture of a planned grasp (module docstring); ValueError if distance is not > 0."""
    if not (np.isfinite(distance) and distance > 0.0):
        raise ValueError(f"the pre-grasp distance must be finite and > 0 [m], got {distance}")
    contact = np.array([fingertip_position(f, plan.q_contact[list(FINGER_JOINTS[f])]) for f in GRASP_FINGERS])
    if np.min(np.linalg.norm(contact - contact.mean(axis=0), axis=1)) <= 1e-6:
        raise ValueError("a planned tip sits on the tips' centroid: no closing direction")
    backoff = np.full(len(GRASP_FINGERS), float(distance))
    floor = min(MIN_BACKOFF, float(distance))
    q = plan.q_contact.copy()
    while True:
        centre, targets = _targets(contact, backoff)
        misses = np.zeros(len(GRASP_FINGERS))
        for i, finger in enumerate(GRASP_FINGERS):
            idx = list(FINGER_JOINTS[finger])
            q[idx], misses[i] = solve_fingertip_ik(finger, targets[i], plan.q_contact[idx], plan.q_contact[idx])
        short = (misses > MAX_RESIDUAL) & (backoff > floor)
        if not np.any(short):
            break
        backoff[short] = np.maximum(backoff[short] * SHRINK, floor)
    tips = np.array([fingertip_position(f, q[list(FINGER_JOINTS[f])]) for f in GRASP_FINGERS])
    margin = min(
        float(np.min(np.minimum(q[idx] - lim[:, 0], lim[:, 1] - q[idx])))
        for idx, lim in ((list(FINGER_JOINTS[f]), finger_limits(f)) for f in GRASP_FINGERS)
    )
    return PreGrasp(
        q=q,
        tips=tips,
        contact_tips=contact,
        centroid=centre,
        backoff=np.linalg.norm(tips - contact, axis=1),
        distance=float(distance),
        residual=float(np.max(misses)),
        limit_margin=margin,
    )


def object_clearance(plan: GraspPlan, obj: ObjectSpec, q: np.ndarray, tip_radius: float) -> float:
    """Smallest distance [m] of the grasp fingers' link lines and tips at q from the object, less their clearances.

    Negative: a link box or a tip would touch the object where the plan put it.
    """
    worst = np.inf
    for finger in GRASP_FINGERS:
        qf = q[list(FINGER_JOINTS[finger])]
        points, _ = link_sample_points(finger, qf, 3, tip_radius)
        links = signed_distance(obj, (points - plan.object_position) @ plan.object_rotation) - LINK_CLEARANCE
        tip = fingertip_position(finger, qf)
        tip_gap = signed_distance(obj, ((tip - plan.object_position) @ plan.object_rotation)[None, :]) - tip_radius
        worst = min(worst, float(np.min(links)), float(np.min(tip_gap)))
    return worst


# ControllerState.MODE_* values the fixture watches (blindgrasp_msgs; no ROS import here).
MODE_HOLD, MODE_TRACK, MODE_GRASP = 1, 2, 5


class GraspWatch:
    """When the open start's fixture lets go: the controller reports a grasp.

    A grasp is reported by a controller state in HOLD or TRACK right after one in GRASP (the
    controller entered HOLD by itself on contact), or by a GRASP event that ends in HOLD. The
    simulator node feeds it every controller_state, the in-process trial every step of the law.
    """

    def __init__(self) -> None:
        self.grasping = False  # the last state seen was GRASP

    def update(self, mode: int, event: str = "") -> bool:
        """One controller state; True when it reports the grasp taken."""
        took = (self.grasping and mode in (MODE_HOLD, MODE_TRACK)) or event.endswith("HOLD")
        self.grasping = mode == MODE_GRASP
        return took

    def clear(self) -> None:
        """Forget the last state (a reset)."""
        self.grasping = False
