"""Grasp formation from the object and the hand: contact points on the surface, then IK.

The grasp frame G = [u v w] (palm frame) has u pointing from the index/middle pair to the thumb,
v from the middle toward the index finger (palm +y) and w = u × v. A pinch tilt φ turns u in the
palm x-z plane: u = (sin φ, 0, -cos φ). The controller's virtual frame has ρz ≈ -w =
-(cos φ, 0, sin φ), so |φ| well away from 0 keeps ρz away from the palm's ±x, the singularity of
its XYZ Euler angles (β = asin(ρz_x)).

For a tilt, the object is oriented in G, and three rays through the object's grasp point cast along
+u (index at +s/2 v, middle at -s/2 v) and -u (thumb) give the surface points and normals; the
tip-sphere centres go to surface + r_tip·normal. One damped-least-squares solve over the 12 joint
angles of index, middle and thumb and the 3 coordinates of the object position puts all three tips
there at once: the hand's own reach decides where the object sits. Nothing is fitted to an object.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from allegro_description.frame import virtual_frame, virtual_frame_pose
from allegro_description.geometry import LINK_WIDTH
from allegro_description.joints import FINGER_JOINTS, NUM_JOINTS
from allegro_description.postures import PARKED_FINGER
from allegro_description.transforms import euler_xyz_matrix
from blindgrasp_sim.physics.kinematics import (
    finger_jacobian,
    finger_limits,
    fingertip_position,
    link_sample_points,
    rpy_matrix,
    solve_fingertip_ik,
)
from blindgrasp_sim.physics.objects import ObjectSpec, distance_gradient, signed_distance
from blindgrasp_sim.physics.urdf import PALM_BOX_CENTRE, PALM_BOX_SIZE

GRASP_FINGERS = ("index", "middle", "thumb")
# Natural postures: the null-space target of the IK and its starting point.
FINGER_REST = np.array([0.0, 0.7, 0.6, 0.5])
THUMB_REST = np.array([1.2, 0.4, 0.5, 0.5])
# The unused ring finger, parked flexed toward the palm: the controller's default park posture
# (allegro_description.postures), so nothing moves when the controller takes over; the grasp keeps
# the object clear of it.
RING_PARKED = np.array(PARKED_FINGER)
# Distance a link box's centre line keeps from the object: half the box's cross-section diagonal
# (LINK_WIDTH / sqrt(2) = 13.9 mm) plus 1.5 mm; palm-face sample points keep 3 mm.
LINK_CLEARANCE = LINK_WIDTH / np.sqrt(2.0) + 0.0015
PALM_CLEARANCE = 0.003


@dataclass(frozen=True)
class GraspSpec:
    """How to grasp an object: candidate pinch tilts, object orientation in G, grasp point, spread."""

    # Candidate pinch tilts [rad]; negative: thumb nearer the palm than the finger pair.
    tilts: tuple[float, ...] = (-1.0, -0.9, -0.8, -0.7, -0.6, -0.5, 0.5, 0.6, 0.7, 0.8, 1.0)
    object_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # object axes in the grasp frame G
    grasp_point: tuple[float, float, float] = (0.0, 0.0, 0.0)  # object frame, between the contacts [m]
    finger_spread: float = 0.04  # index-middle contact distance along v [m]
    squeeze_depth: float = 0.008  # how far inside the surface the joint-PD targets lie [m]
    # Where the experimenter puts the object: its centre in the palm frame [m]. None: where the
    # fingers' rest postures reach (solve_grasp solves for it).
    placement: tuple[float, float, float] | None = None
    # Manipulations the grasp is for: virtual-frame displacements Δr (x, y, z [m] in the palm frame,
    # XYZ Euler increments [rad]) as the controller's reference takes them. Each is scored by
    # motion_margin; World.plan_grasp ranks the candidate tilts by them.
    reach: tuple[tuple[float, float, float, float, float, float], ...] = ()


@dataclass(frozen=True)
class GraspPlan:
    """A formed grasp: joint angles with the tips on the surface and the object pose (palm frame)."""

    tilt: float
    q_contact: np.ndarray  # (16,) tips on the object surface [rad]
    q_squeeze: np.ndarray  # (16,) tips squeeze_depth inside the surface: a joint-PD target [rad]
    object_position: np.ndarray  # (3,) geometric centre of the object [m]
    object_rotation: np.ndarray  # (3, 3) object frame in the palm frame
    contact_points: np.ndarray  # (3, 3) surface points, index, middle, thumb [m]
    contact_normals: np.ndarray  # (3, 3) outward surface normals
    residual: float  # largest tip-centre error of the IK [m]
    limit_margin: float  # smallest distance of a grasp joint from its limits [rad]
    motion_margins: tuple[float, ...] = ()  # the same, also along each spec.reach motion (motion_margin)

    @property
    def motion_margin(self) -> float:
        """The smallest of limit_margin and every motion's margin [rad]."""
        return min((self.limit_margin, *self.motion_margins))

    def reachable(self, needed: float) -> int:
        """How many of the reach motions keep at least `needed` [rad] inside the joint limits."""
        return sum(m >= needed for m in self.motion_margins)


def grasp_frame(tilt: float) -> np.ndarray:
    """3x3 [u v w] for a pinch tilt φ [rad]."""
    u = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    v = np.array([0.0, 1.0, 0.0])
    return np.column_stack([u, v, np.cross(u, v)])


# How far a box may reach past the contacts toward the parked ring finger (palm -y, G's -v) and
# still leave the tips room to close: the paper's prism, grasped 0.05 m off its centre, reaches
# 0.05 m; grasped at its centre (0.10 m) no tilt reaches its faces (17-28 mm short).
RING_SIDE_EXTENT = 0.05  # [m]


def box_grasp(half_extents: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(object_rpy, grasp_point) of a box: pinched across its thinnest side, its longest along v.

    The thumb closes on the index-middle pair along G's u, and index and middle sit side by side
    along v. Across a long side the hand cannot close (a 0.2 m prism pinched end to end is 110 mm
    out of reach); along v the fingers spread over the long side, as a person holds a bar, and a
    long side reaching past RING_SIDE_EXTENT toward the ring finger is grasped off its centre (it
    sticks out toward palm +y instead). Equal sides (a cube) keep the identity and the centre.
    """
    h = np.asarray(half_extents, dtype=float)
    if np.allclose(h, h[0]):
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    order = np.argsort(h, kind="stable")  # thinnest, middle, longest
    r = np.zeros((3, 3))
    r[0, order[0]] = 1.0  # the thinnest object axis along u
    r[1, order[2]] = 1.0  # the longest along +v
    r[2, order[1]] = 1.0
    if np.linalg.det(r) < 0.0:
        r[2, order[1]] = -1.0  # a rotation, not a mirror
    point = np.zeros(3)
    point[order[2]] = -max(0.0, float(h[order[2]]) - RING_SIDE_EXTENT)  # contacts toward -v: the box reaches +v
    # URDF rpy of r (r = Rz(yaw) Ry(pitch) Rx(roll)); at pitch ±π/2 roll is folded into yaw.
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) > 1.0 - 1e-9:
        rpy = (0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1])))
    else:
        rpy = (float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0])))
    return rpy, (float(point[0]), float(point[1]), float(point[2]))


def contact_targets(obj: ObjectSpec, spec: GraspSpec, tilt: float, tip_radius: float) -> tuple[np.ndarray, ...]:
    """Object rotation and, relative to the object centre (palm axes), surface points and normals.

    Returns (R_obj, points (3,3), normals (3,3)) for index, middle, thumb.
    """
    G = grasp_frame(tilt)
    R_rel = rpy_matrix(spec.object_rpy)
    R_obj = G @ R_rel
    u_o, v_o = R_rel.T @ np.array([1.0, 0.0, 0.0]), R_rel.T @ np.array([0.0, 1.0, 0.0])  # G axes in object frame
    g = np.asarray(spec.grasp_point, dtype=float)
    reach = 2.0 * float(np.max(obj.half_extents)) + 0.1
    extent_v = float(np.abs(v_o) @ obj.half_extents)
    spread = finger_spread(obj, spec, float(np.abs(u_o) @ obj.half_extents), extent_v, tip_radius)
    rays = (
        (g + spread / 2 * v_o - reach * u_o, u_o),  # index, from the fingers' side
        (g - spread / 2 * v_o - reach * u_o, u_o),  # middle
        (g + reach * u_o, -u_o),  # thumb, from the far side
    )
    points, normals = [], []
    for origin, direction in rays:
        hit = obj.ray_hit(origin, direction)
        if hit is None:
            raise ValueError(f"no surface point for a contact ray of the {obj.shape}; grasp point or spread too large")
        points.append(R_obj @ hit[0])
        normals.append(R_obj @ hit[1])
    return R_obj, np.array(points), np.array(normals)


def finger_spread(obj: ObjectSpec, spec: GraspSpec, extent_u: float, extent_v: float, tip_radius: float) -> float:
    """Index-middle contact distance s [m] along v for this object.

    A squeeze toward the fingertip centroid (the controller's internal force u_f = k_f (p_a - p_ti))
    pushes index and middle toward each other: on a flat face its tangential part is s/2 and its
    normal part d/3 (d = tip-centre distance across the object), so s <= 2 μ d / 3 keeps it inside
    the friction cone; a quarter of the cone is kept in reserve (μ: the object's friction, tips
    assumed 1.0). Never less than two tip radii + 4 mm (the tips would overlap), nor wider than
    the object allows.
    """
    d = 2.0 * (extent_u + tip_radius)
    cone = 0.75 * obj.friction * 2.0 * d / 3.0
    fits = 1.2 * extent_v
    return min(max(min(spec.finger_spread, cone), 2.0 * tip_radius + 0.004), fits)


def _fixed_obstacle_points(tip_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Points the object must keep clear of whatever the grasp: palm faces and the parked ring finger.

    Returns (points (N, 3), required clearance (N,)) in the palm frame.
    """
    cx, cy, cz = PALM_BOX_CENTRE
    sx, sy, sz = PALM_BOX_SIZE
    ys = np.linspace(cy - sy / 2, cy + sy / 2, 12)
    front = [(cx + sx / 2, y, z) for y in ys for z in np.linspace(cz - sz / 2, cz + sz / 2, 10)]
    top = [(x, y, cz + sz / 2) for y in ys for x in np.linspace(cx - sx / 2, cx + sx / 2, 4)]
    palm = np.array(front + top)
    ring, _ = link_sample_points("ring", RING_PARKED, 4, tip_radius)
    ring_tip = fingertip_position("ring", RING_PARKED)
    points = np.vstack([palm, np.array(ring), ring_tip[None, :]])
    clearance = np.concatenate(
        [np.full(len(palm), PALM_CLEARANCE), np.full(len(ring), LINK_CLEARANCE), [tip_radius + PALM_CLEARANCE]]
    )
    return points, clearance


def clear_of_palm_and_ring(obj: ObjectSpec, centre: np.ndarray, rotation: np.ndarray, tip_radius: float) -> bool:
    """Whether an object at centre/rotation (palm frame) keeps its clearance from the palm and the parked ring."""
    points, clearance = _fixed_obstacle_points(tip_radius)
    return bool(np.all(signed_distance(obj, (points - centre) @ rotation) >= clearance))


NATURAL_REST = np.concatenate([FINGER_REST, FINGER_REST, THUMB_REST])  # index, middle, thumb
# Starting and null-space postures tried for a placed object (solve_grasp): the natural one, a
# finger hooked at its middle and distal joints, one reaching out from its base.
PLACED_RESTS = (
    NATURAL_REST,
    np.array([0.0, 0.3, 0.9, 0.9, 0.0, 0.3, 0.9, 0.9, 1.0, 0.8, 0.9, 0.9]),
    np.array([0.0, 1.0, 0.4, 0.3, 0.0, 1.0, 0.4, 0.3, 1.3, 0.2, 0.3, 1.2]),
)
PLACED_RESIDUAL = 2e-4  # m a placed finger's tip may miss its contact


def _object_distance(
    obj: ObjectSpec, points: np.ndarray, centre: np.ndarray, rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances (n,) of palm-frame points (n, 3) to the object at (centre, rotation) and their gradients."""
    local = (points - centre) @ rotation
    return signed_distance(obj, local), distance_gradient(obj, local) @ rotation.T


def _solve_contacts(
    obj: ObjectSpec,
    R_obj: np.ndarray,
    offsets: np.ndarray,
    tip_radius: float,
    iterations: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(q of index, middle, thumb (12,), object centre (3,)) with the tips at centre + offsets."""
    limits = np.vstack([finger_limits(f) for f in GRASP_FINGERS])
    fixed_points, fixed_clearance = _fixed_obstacle_points(tip_radius)
    rest = NATURAL_REST
    q = rest.copy()
    tips = np.array([fingertip_position(f, q[4 * i : 4 * i + 4]) for i, f in enumerate(GRASP_FINGERS)])
    c = np.mean(tips - offsets, axis=0)
    null_gain = np.concatenate([np.full(12, 0.05), np.zeros(3)])
    history: list[float] = []
    for _ in range(iterations):
        rows: list[np.ndarray] = []
        errs: list[float] = []
        for i, f in enumerate(GRASP_FINGERS):
            qi = q[4 * i : 4 * i + 4]
            tip = fingertip_position(f, qi)
            Ji = finger_jacobian(f, qi)
            for k in range(3):
                row = np.zeros(15)
                row[4 * i : 4 * i + 4] = Ji[k]
                row[12 + k] = -1.0
                rows.append(row)
                errs.append(c[k] + offsets[i, k] - tip[k])
            sample_points, sample_jacobians = link_sample_points(f, qi, 3, tip_radius)
            dist, grads = _object_distance(obj, sample_points, c, R_obj)
            for Jp, d, n in zip(sample_jacobians, dist, grads, strict=True):
                if d < LINK_CLEARANCE:
                    row = np.zeros(15)
                    row[4 * i : 4 * i + 4] = n @ Jp
                    row[12:] = -n
                    rows.append(row)
                    errs.append(LINK_CLEARANCE - d)
        dist, grads = _object_distance(obj, fixed_points, c, R_obj)
        for d, n, need in zip(dist, grads, fixed_clearance, strict=True):
            if d < need:
                row = np.zeros(15)
                row[12:] = -n
                rows.append(row)
                errs.append(need - d)
        J = np.array(rows)
        err = np.array(errs)
        worst = float(np.max(np.abs(err)))
        if worst < 1e-6:
            break
        # Give up on a tilt that stopped improving: it is infeasible, and the next one is tried.
        history.append(worst)
        if len(history) > 60 and worst > 0.5 * history[-60] and (worst < 1e-4 or history[-60] - worst < 1e-5):
            break
        J_pinv = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(len(err)))
        x = np.concatenate([q, c])
        x_rest = np.concatenate([rest, c])
        step = J_pinv @ err + (np.eye(15) - J_pinv @ J) @ (null_gain * (x_rest - x))
        step *= min(1.0, 0.1 / max(float(np.max(np.abs(step[:12]))), 1e-12))
        q = np.clip(q + step[:12], limits[:, 0], limits[:, 1])
        c = c + step[12:]
    return q, c


def _best_finger(
    candidates: list[np.ndarray],
    *,
    obj: ObjectSpec,
    placed: tuple[np.ndarray, np.ndarray],
    finger_index: int,
    tip_radius: float,
    target: np.ndarray,
) -> np.ndarray:
    """Of one finger's candidate postures, the one on its contact, clear of the object, farthest from its limits.

    None of them qualifying, the one nearest its contact (the plan's residual then says so).
    """
    finger = GRASP_FINGERS[finger_index]
    centre, R_obj = placed
    limits = finger_limits(finger)

    def rank(q_finger: np.ndarray) -> tuple[bool, float]:
        miss = float(np.linalg.norm(fingertip_position(finger, q_finger) - target))
        points, _ = link_sample_points(finger, q_finger, 3, tip_radius)
        clear = float(np.min(signed_distance(obj, (points - centre) @ R_obj))) >= LINK_CLEARANCE - 1e-4
        if miss > PLACED_RESIDUAL or not clear:
            return False, -miss
        return True, float(np.min(np.minimum(q_finger - limits[:, 0], limits[:, 1] - q_finger)))

    return max(candidates, key=rank)


def solve_grasp(
    obj: ObjectSpec, spec: GraspSpec, tilt: float, tip_radius: float, iterations: int = 150, *, motions: bool = True
) -> GraspPlan:
    """Place the object and the three tips together (see module docstring) for one tilt.

    Besides the 9 tip equations, every link sample point closer to the object than LINK_CLEARANCE
    (and every palm/ring point closer than its clearance) adds a row that pushes it out: a
    damped-least-squares solve with an active set of distance constraints. Every reachable
    candidate of the four scenarios converges within 120 iterations; 150 bound the time spent on
    an unreachable one. motions=False skips the reach motions (motion_margins empty; see
    plan_motion_margins), for a search that scores them only for its best candidates.

    With spec.placement the object stays where it was put and the fingers are independent: each
    finger's IK starts from every posture of PLACED_RESTS, and of the solutions on the contact
    with the links clear of the object the one with the most room to its joint limits is kept (a
    hooked and a straight finger can both reach one point).
    """
    R_obj, points, normals = contact_targets(obj, spec, tilt, tip_radius)
    offsets = points + tip_radius * normals  # tip centres relative to the object centre
    limits = np.vstack([finger_limits(f) for f in GRASP_FINGERS])
    if spec.placement is None:
        q, c = _solve_contacts(obj, R_obj, offsets, tip_radius, iterations)
    else:
        c = np.asarray(spec.placement, dtype=float)
        fingers = []
        for i, f in enumerate(GRASP_FINGERS):
            target = c + offsets[i]
            starts = [rest[4 * i : 4 * i + 4] for rest in PLACED_RESTS]
            candidates = [solve_fingertip_ik(f, target, start, start)[0] for start in starts]
            fingers.append(
                _best_finger(
                    candidates, obj=obj, placed=(c, R_obj), finger_index=i, tip_radius=tip_radius, target=target
                )
            )
        q = np.concatenate(fingers)
    tips = np.array([fingertip_position(f, q[4 * i : 4 * i + 4]) for i, f in enumerate(GRASP_FINGERS)])
    residual = float(np.max(np.linalg.norm(c + offsets - tips, axis=1)))
    margin = float(np.min(np.minimum(q - limits[:, 0], limits[:, 1] - q)))

    q_contact = np.zeros(NUM_JOINTS)
    q_squeeze = np.zeros(NUM_JOINTS)
    q_contact[list(FINGER_JOINTS["ring"])] = RING_PARKED
    q_squeeze[list(FINGER_JOINTS["ring"])] = RING_PARKED
    for i, f in enumerate(GRASP_FINGERS):
        idx = list(FINGER_JOINTS[f])
        q_contact[idx] = q[4 * i : 4 * i + 4]
        inside = c + points[i] + (tip_radius - spec.squeeze_depth) * normals[i]
        q_squeeze[idx], _ = solve_fingertip_ik(f, inside, q[4 * i : 4 * i + 4], q[4 * i : 4 * i + 4])
    carried = (obj, c, R_obj)
    per_motion = (
        tuple(
            min(margin, motion_margin(q_contact, (delta,), obj=carried, tip_radius=tip_radius)) for delta in spec.reach
        )
        if motions
        else ()
    )
    return GraspPlan(
        tilt=tilt,
        q_contact=q_contact,
        q_squeeze=q_squeeze,
        object_position=c,
        object_rotation=R_obj,
        contact_points=c + points,
        contact_normals=normals,
        residual=residual,
        limit_margin=margin,
        motion_margins=per_motion,
    )


def plan_motion_margins(
    plan: GraspPlan, obj: ObjectSpec, reach: tuple[tuple[float, ...], ...], tip_radius: float
) -> GraspPlan:
    """The plan with motion_margins computed for `reach` (as solve_grasp does with motions=True)."""
    carried = (obj, plan.object_position, plan.object_rotation)
    per_motion = tuple(
        min(plan.limit_margin, motion_margin(plan.q_contact, (delta,), obj=carried, tip_radius=tip_radius))
        for delta in reach
    )
    return replace(plan, motion_margins=per_motion)


# Reach motions are checked 10 % farther than asked: the frame overshoots and the tips roll.
REACH_HEADROOM = 1.1
REACH_STEPS = 12  # IK continuation steps along one motion
REACH_RESIDUAL = 1e-3  # m a tip may miss along a motion before the motion counts as out of reach


def motion_margin(
    q: np.ndarray,
    reach: tuple[tuple[float, ...], ...],
    headroom: float = REACH_HEADROOM,
    obj: tuple[ObjectSpec, np.ndarray, np.ndarray] | None = None,
    tip_radius: float = 0.0,
) -> float:
    """Smallest joint-limit margin [rad] of the grasp fingers while the virtual frame makes each motion.

    The tip triangle moves rigidly with the frame (what the controller asks of the joints), from
    the posture q along the straight line to x(0) + headroom·Δr, the fingers following by IK. The
    rotation part of Δr is XYZ Euler angles from the frame at x(0) (the controller's attitude_frame
    "grasp": R = R_0 R(sΔγ)); for turns about the frame's z axis and translations alone, as in the
    paper's motions, that is the same motion as the palm-frame Euler angles γ_0 + sΔγ. With
    obj = (spec, centre, rotation) the object moves with the frame too, and a finger link box
    reaching it (a link's centre line nearer than half the box diagonal) blocks the motion there:
    the object would roll onto the link. A motion blocked or out of reach (a tip missing its
    target by REACH_RESIDUAL) before its end scores minus the fraction left, so of two grasps that
    cannot make it the one that gets farther ranks higher.
    """
    idx = {f: list(FINGER_JOINTS[f]) for f in GRASP_FINGERS}
    tips0 = np.array([fingertip_position(f, q[idx[f]]) for f in GRASP_FINGERS])
    centre0, R0 = virtual_frame_pose(tips0)
    local = (tips0 - centre0) @ R0  # tips in the frame
    worst = np.inf
    for delta in reach:
        d = headroom * np.asarray(delta, dtype=float)
        qs = {f: q[idx[f]].copy() for f in GRASP_FINGERS}
        for k in range(1, REACH_STEPS + 1):
            s = k / REACH_STEPS
            R = R0 @ euler_xyz_matrix(s * d[3:])
            centre = centre0 + s * d[:3]
            targets = centre + local @ R.T
            for i, f in enumerate(GRASP_FINGERS):
                qs[f], miss = solve_fingertip_ik(f, targets[i], qs[f], qs[f])
                if miss > REACH_RESIDUAL or (
                    obj is not None
                    and _link_touches(obj, f, qs[f], tip_radius=tip_radius, start=(centre0, R0), now=(centre, R))
                ):
                    return -(1.0 - (k - 1) / REACH_STEPS)
                limits = finger_limits(f)
                worst = min(worst, float(np.min(np.minimum(qs[f] - limits[:, 0], limits[:, 1] - qs[f]))))
    return float(worst)


def _link_touches(
    obj: tuple[ObjectSpec, np.ndarray, np.ndarray],
    finger: str,
    q_finger: np.ndarray,
    *,
    tip_radius: float,
    start: tuple[np.ndarray, np.ndarray],
    now: tuple[np.ndarray, np.ndarray],
) -> bool:
    """Whether a link box of the finger reaches the object carried rigidly with the frame from start to now."""
    spec, position0, rotation0 = obj
    (centre0, R0), (centre, R) = start, now
    turn = R @ R0.T
    position = centre + turn @ (position0 - centre0)
    rotation = turn @ rotation0
    points, _ = link_sample_points(finger, q_finger, 3, tip_radius)  # the points the grasp keeps clear
    return bool(np.any(signed_distance(spec, (points - position) @ rotation) < LINK_WIDTH / 2.0))


def euler_beta(tips: np.ndarray) -> float:
    """β = asin(ρz_x) of the controller's virtual frame from (index, middle, thumb) tip positions."""
    return float(virtual_frame(tips)[4])
