"""Sources of the task frame x beyond the fingertips: measured contacts and a measured object pose.

The paper's "Extension to Additional Sensing Modalities": tactile contact points p_c replace the
tip points p_t in Ĝ, Ĵ_h and the frame; a measured object pose gives x directly (J_a = P⁻¹), with
the same law. Pure NumPy, no rclpy: the node converts messages into the measurements here.

The object frame (object_pose) is the body-fixed frame that coincided with the virtual frame when
the first pose measurement was paired with the hand: x starts where the fingertip frame is (no
jump, the grasp's orientation far from the Euler singularity) and then turns and moves exactly as
the object does. Between measurements (30–120 Hz, 10–50 ms late) x is propagated at the control
rate with the joint-measured motion of the fingertip frame; each measurement, paired with the
fingertip frame at its own stamp (latency compensation), corrects the object's pose relative to
that frame, blended over ``correction_time`` so noise does not kick the law.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from allegro_description.joints import FINGERS
from allegro_description.transforms import euler_xyz_angles, quaternion_matrix

HISTORY_SECONDS = 0.5  # fingertip-frame history for latency compensation [s]
QUATERNION_TOLERANCE = 1e-3  # | |q| - 1 | above this: refused (not a rotation)
# s a stamp may lead the newest joint state (a sample taken now arrives before the joint state of
# the same instant, or the two clocks are sampled apart): a few control periods.
FUTURE_TOLERANCE = 0.02
# Fastest correction of the object frame relative to the fingertips: a stream that returns after an
# outage pulls x back at these rates, not in one tick.
MAX_CORRECTION_RATE = (0.05, 1.0)  # m/s, rad/s
# Rolling: the object turns (1 + b) times as far as the fingertip frame (b ≈ r_tip / r_object for a
# sphere rolled between the tips; 0 for a cube's flat faces). b is learned by least squares from
# pairs of pose samples ROLL_BASELINE apart (the fingertip frame's turn between their stamps from
# the joints, the object's relative turn from the two samples), with a memory of ROLL_MEMORY
# seconds and a prior b = 0 worth ROLL_PRIOR rad² of the frame's turn.
ROLL_BASELINE = (0.15, 0.4)  # s, shortest and longest pair
ROLL_MEMORY = 3.0  # s
ROLL_PRIOR = 0.05**2  # rad²
# b = -1: the object does not turn with the tips at all (they slide over its faces); a tighter lower
# bound left x lagging an object the tips slid over. The law's ẋ keeps at least MIN_RATE_RATIO of
# the frame's turn rate whatever b is, so K_d still damps the fingers (controller.py).
ROLL_BOUNDS = (-1.0, 3.0)
MIN_RATE_RATIO = 0.5


class TaskFrameSource(StrEnum):
    """Where x comes from (values are the `task_frame` parameter's)."""

    FINGERTIPS = "fingertips"
    CONTACTS = "contacts"
    OBJECT_POSE = "object_pose"


def rotation_log(r: np.ndarray) -> np.ndarray:
    """Rotation vector (axis · angle) of a rotation matrix."""
    cos_angle = max(-1.0, min(1.0, 0.5 * (float(np.trace(r)) - 1.0)))
    angle = math.acos(cos_angle)
    vee = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return 0.5 * vee
    if math.pi - angle < 1e-6:  # near π: the axis from the symmetric part
        axis = np.sqrt(np.maximum((np.diag(r) + 1.0) / 2.0, 0.0))
        axis *= np.where(vee >= 0.0, 1.0, -1.0)
        return angle * axis / max(float(np.linalg.norm(axis)), 1e-12)
    return angle / (2.0 * math.sin(angle)) * vee


def rotation_exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    v = np.asarray(v, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


@dataclass(frozen=True)
class PoseEstimate:
    """The object frame at the current cycle."""

    x: np.ndarray  # (p [m], XYZ Euler γ [rad]) in the palm frame
    position: np.ndarray  # tracked point [m]
    rotation: np.ndarray  # object frame orientation
    age: float  # s since the newest measurement's stamp
    fresh: bool  # age <= timeout; else propagated on the fingertips alone since the last sample
    rolling: float = 0.0  # b in use: the object turns (1 + b) times as fast as the fingertip frame


class ObjectPoseEstimator:
    """The tracked object frame from delayed, noisy pose samples and the joint-measured fingertip frame."""

    def __init__(self, timeout: float = 0.2, correction_time: float = 0.1, learn_rolling: bool = True) -> None:
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f"object pose timeout must be finite and > 0, got {timeout}")
        if not (math.isfinite(correction_time) and correction_time >= 0.0):
            raise ValueError(f"correction_time must be finite and >= 0, got {correction_time}")
        self.timeout = timeout
        self.correction_time = correction_time
        self.learn_rolling = learn_rolling
        self.refused = 0
        self.last_refusal = ""
        self.accepted = 0
        # (t, p_a, R_pa, θ): θ the frame's turn summed in its own axes since the start (rolling's regressor)
        self._history: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self._theta = np.zeros(3)
        self._samples: deque[tuple[float, np.ndarray, np.ndarray]] = deque()  # (stamp, R_rel, θ) of samples
        self._roll_sums = (0.0, 0.0)  # Σ|Φ|², ΣΦ·Δ with forgetting
        self._roll_stamp: float | None = None
        self.rolling = 0.0  # b
        self._pending: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None  # body-fixed point and frame in object coords
        self._target: tuple[np.ndarray, np.ndarray] | None = None  # object frame relative to the fingertip frame
        self._used: tuple[np.ndarray, np.ndarray] | None = None
        self._newest_stamp: float | None = None
        self._newest_offered: float | None = None
        self._now: float | None = None

    def reset(self) -> None:
        """Forget the anchor, the samples in use and the rolling learned (a new grasp).

        The counts, the hand's history and the stamp order are kept: a sample in flight at the
        reset is paired with the hand as usual (and ties the new grasp's object frame).
        """
        kept = (self.refused, self.last_refusal, self.accepted, self._history, self._theta, self._pending)
        stamps = (self._newest_offered, self._now)
        self.__init__(self.timeout, self.correction_time, self.learn_rolling)  # type: ignore[misc]
        self.refused, self.last_refusal, self.accepted, self._history, self._theta, self._pending = kept
        self._newest_offered, self._now = stamps

    @property
    def anchored(self) -> bool:
        """Whether the object frame has been tied to the hand."""
        return self._anchor is not None

    def offer(self, stamp: float, position: np.ndarray, quaternion: np.ndarray) -> str:
        """Take one pose sample (palm frame, measurement time `stamp`); returns "" or why it was refused."""
        reason = self._check(stamp, position, quaternion)
        if reason:
            return self.refuse(reason)
        q = np.asarray(quaternion, dtype=float)
        self._pending.append(
            (float(stamp), np.asarray(position, dtype=float), quaternion_matrix(q / np.linalg.norm(q)))
        )
        self._newest_offered = float(stamp)
        self.accepted += 1
        return ""

    def refuse(self, reason: str) -> str:
        """Count a sample refused here or by the caller (e.g. its frame_id); returns the reason."""
        self.refused += 1
        self.last_refusal = reason
        return reason

    def _check(self, stamp: float, position: np.ndarray, quaternion: np.ndarray) -> str:
        position, quaternion = np.asarray(position, dtype=float), np.asarray(quaternion, dtype=float)
        if position.shape != (3,) or quaternion.shape != (4,):
            return "a pose needs a 3-vector position and a 4-vector quaternion"
        if not (math.isfinite(stamp) and np.all(np.isfinite(position)) and np.all(np.isfinite(quaternion))):
            return "pose contains NaN or inf"
        if abs(float(np.linalg.norm(quaternion)) - 1.0) > QUATERNION_TOLERANCE:
            return f"quaternion norm {np.linalg.norm(quaternion):.4f} is not 1"
        if self._now is not None and stamp > self._now + FUTURE_TOLERANCE:
            return f"stamp {stamp:.3f} s is in the future (joint states at {self._now:.3f} s)"
        if self._newest_offered is not None and stamp < self._newest_offered:
            return f"stamp {stamp:.3f} s is older than the previous sample's ({self._newest_offered:.3f} s)"
        return ""

    def update(self, t: float, centroid: np.ndarray, rotation: np.ndarray, dt: float) -> PoseEstimate | None:
        """The object frame at cycle time t from the fingertip frame (p_a, R_pa); None before the first sample.

        Between samples the object frame turns (1 + b) times as far as the fingertip frame (the
        rolling learned, b = 0 until learned); each sample, paired with the fingertip frame at its
        stamp and carried to now with the same model, is blended in over ``correction_time``.
        Stale (no sample for `timeout`): the last relative pose is kept, so x follows the fingertip
        frame alone from where it was (no jump, b = 0), and ``fresh`` is False.
        """
        self._now = t
        turn = rotation_log(self._history[-1][2].T @ rotation) if self._history else np.zeros(3)
        self._theta = self._theta + turn
        self._history.append((t, centroid.copy(), rotation.copy(), self._theta.copy()))
        while self._history and self._history[0][0] < t - HISTORY_SECONDS:
            self._history.popleft()
        was_fresh = self._newest_stamp is not None and t - self._newest_stamp <= self.timeout
        if was_fresh and self.rolling != 0.0 and self._used is not None and self._target is not None:
            roll = rotation_exp(self.rolling * turn)  # the object's turn relative to the tips this cycle
            self._used = (self._used[0], roll @ self._used[1])
            self._target = (self._target[0], roll @ self._target[1])
        for stamp, p_m, r_m in self._pending:
            self._take(stamp, p_m, r_m)
        self._pending.clear()
        if self._used is None or self._target is None:
            return None
        age = t - (self._newest_stamp if self._newest_stamp is not None else t)
        fresh = age <= self.timeout
        if not fresh:
            dt = 0.0  # nothing new to blend toward
        # Blend the used relative pose toward the newest measured one (first order, τ = correction_time).
        alpha = 1.0 if self.correction_time <= 0.0 else min(1.0, max(dt, 0.0) / self.correction_time)
        r_used, rot_used = self._used
        r_target, rot_target = self._target
        step = alpha * (r_target - r_used)
        turn = alpha * rotation_log(rot_used.T @ rot_target)
        limits = (MAX_CORRECTION_RATE[0] * max(dt, 0.0), MAX_CORRECTION_RATE[1] * max(dt, 0.0))
        step *= min(1.0, limits[0] / max(float(np.linalg.norm(step)), 1e-15))
        turn *= min(1.0, limits[1] / max(float(np.linalg.norm(turn)), 1e-15))
        r_used = r_used + step
        rot_used = rot_used @ rotation_exp(turn)
        self._used = (r_used, rot_used)
        position = centroid + rotation @ r_used
        frame_rotation = rotation @ rot_used
        x = np.concatenate([position, euler_xyz_angles(frame_rotation)])
        return PoseEstimate(x, position, frame_rotation, age, fresh, self.rolling if fresh else 0.0)

    def _hand_at(self, stamp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The fingertip frame (p_a, R_pa, θ) at a past stamp, interpolated between the two cycles around it."""
        if not self._history or stamp < self._history[0][0] - 1e-9:
            return None
        before = self._history[0]
        for entry in self._history:
            if entry[0] >= stamp:
                if entry[0] - before[0] <= 1e-12:
                    return entry[1], entry[2], entry[3]
                s = (stamp - before[0]) / (entry[0] - before[0])
                p = before[1] + s * (entry[1] - before[1])
                r = before[2] @ rotation_exp(s * rotation_log(before[2].T @ entry[2]))
                return p, r, before[3] + s * (entry[3] - before[3])
            before = entry
        return before[1], before[2], before[3]  # newer than the newest cycle: the newest fingertip frame

    def _take(self, stamp: float, p_m: np.ndarray, r_m: np.ndarray) -> None:
        hand = self._hand_at(stamp)
        if hand is None:
            self.refuse(f"stamp {stamp:.3f} s is older than the {HISTORY_SECONDS} s history")
            return
        p_a, r_a, theta = hand
        if self._anchor is None:
            # The body-fixed frame that coincides with the fingertip frame now, in object coordinates.
            self._anchor = (r_m.T @ (p_a - p_m), r_m.T @ r_a)
        point, frame = self._anchor
        tracked, tracked_rotation = p_m + r_m @ point, r_m @ frame
        relative = r_a.T @ tracked_rotation
        if self.learn_rolling:
            self._learn_rolling(stamp, relative, theta)
        # Carried from its stamp to now by the rolling model (the latency's share of the turn).
        carried = rotation_exp(self.rolling * (self._theta - theta)) @ relative
        self._target = (r_a.T @ (tracked - p_a), carried)
        if self._used is None:
            self._used = self._target
        self._newest_stamp = stamp

    def _learn_rolling(self, stamp: float, relative: np.ndarray, theta: np.ndarray) -> None:
        """Least-squares b of Δ ≈ b Φ over sample pairs: Δ the relative turn, Φ the frame's own turn."""
        self._samples.append((stamp, relative, theta))
        while self._samples and self._samples[0][0] < stamp - ROLL_BASELINE[1]:
            self._samples.popleft()
        base_stamp, base_relative, base_theta = self._samples[0]
        if stamp - base_stamp < ROLL_BASELINE[0]:
            return
        phi = theta - base_theta
        delta = rotation_log(relative @ base_relative.T)
        keep = 1.0 if self._roll_stamp is None else math.exp(-(stamp - self._roll_stamp) / ROLL_MEMORY)
        self._roll_stamp = stamp
        sxx, sxy = self._roll_sums
        sxx, sxy = keep * sxx + float(phi @ phi), keep * sxy + float(phi @ delta)
        self._roll_sums = (sxx, sxy)
        self.rolling = min(ROLL_BOUNDS[1], max(ROLL_BOUNDS[0], sxy / (sxx + ROLL_PRIOR)))


class ContactTracker:
    """Each finger's contact point in its fingertip frame, smoothed, and held where it was last seen.

    A contact point moves slowly over the fingertip as it rolls, while a tactile reading flickers
    (noise, a force near the threshold) or stops: each finger keeps its last valid point, low-pass
    filtered over `smoothing` seconds. Once every used finger has been seen, the frame is always
    built from these points; a loss (no valid reading for `timeout`) only makes them stale, so the
    frame goes on moving with the fingertips from where the contacts were, with no switch to the
    tip centres (a jump of millimetres and tenths of a radian) and no reference to re-anchor. A
    contact seen again after a loss blends in over `rejoin` seconds.
    """

    def __init__(self, smoothing: float = 0.02, rejoin: float = 0.2) -> None:
        self.smoothing = smoothing
        self.rejoin = rejoin
        self._points = np.zeros((4, 3))  # each finger's measured point, low-pass filtered
        self._held = np.zeros((4, 3))  # each finger's point when its contact came back after a loss
        self._seen = np.full(4, -np.inf)  # stamp of each finger's last valid contact
        self._rejoined = np.full(4, -np.inf)  # stamp at which each finger's contact came back
        self._last = -np.inf  # stamp of the newest measurement

    def offer(self, stamp: float, points: np.ndarray, valid: np.ndarray, loss_gap: float) -> None:
        """Take a checked measurement (check_contacts); loss_gap: a finger unseen this long was lost."""
        step = stamp - self._last if np.isfinite(self._last) else 0.0
        self._last = max(self._last, stamp)
        for f in np.flatnonzero(valid):
            if not np.isfinite(self._seen[f]):
                self._points[f] = points[f]  # the first contact of this finger
            elif step > 0.0:  # (a late measurement changes no point)
                if stamp - self._seen[f] > loss_gap:  # back after a loss: blend from where it was held
                    self._held[f] = self._output(f, stamp)
                    self._rejoined[f] = stamp
                    self._points[f] = points[f]
                else:
                    alpha = 1.0 if self.smoothing <= 0.0 else min(1.0, step / self.smoothing)
                    self._points[f] += alpha * (points[f] - self._points[f])
            self._seen[f] = max(self._seen[f], stamp)

    def _output(self, f: int, t: float) -> np.ndarray:
        """Finger f's point at t: the measured one, reached from the held one along a smoothstep after a loss."""
        w = 1.0 if self.rejoin <= 0.0 else min(1.0, max(0.0, (t - self._rejoined[f]) / self.rejoin))
        if w >= 1.0:
            return self._points[f].copy()
        blend = w * w * (3.0 - 2.0 * w)  # zero rate at both ends: no kink in x
        return self._held[f] + blend * (self._points[f] - self._held[f])

    def points(self, t: float, fingers: list[int], timeout: float) -> tuple[np.ndarray | None, bool]:
        """The fingers' contact points (n, 3), once each has been seen, and whether all were seen within timeout.

        None until every finger has been seen (or when a stamp lies ahead of t): the tip centres then.
        """
        seen = self._seen[fingers]
        if not np.all(np.isfinite(seen)) or np.any(seen > t + FUTURE_TOLERANCE):
            return None, False
        return np.array([self._output(f, t) for f in fingers]), bool(np.all(t - seen <= timeout))


def contact_arrays(readings: Iterable[tuple[str, bool, Sequence[float]]]) -> tuple[np.ndarray, np.ndarray, str]:
    """Per-finger readings (finger name, valid, point in its fingertip frame) as FINGERS-ordered arrays.

    Returns (points (4, 3), valid (4,), reason): reason is "" or why the readings cannot be used (an
    unknown finger, one listed twice). A finger not listed has no contact.
    """
    points, valid = np.zeros((len(FINGERS), 3)), np.zeros(len(FINGERS), dtype=bool)
    listed: set[str] = set()
    for finger, is_valid, point in readings:
        if finger not in FINGERS:
            return points, valid, f"unknown finger {finger!r}"
        if finger in listed:
            return points, valid, f"finger {finger!r} listed twice"
        listed.add(finger)
        i = FINGERS.index(finger)
        points[i] = tuple(point)
        valid[i] = bool(is_valid)
    return points, valid, ""


def check_contacts(stamp: float, points: np.ndarray, valid: np.ndarray, max_offset: float = 0.05) -> str:
    """Why a contact measurement cannot be used ("" if it can)."""
    points, valid = np.asarray(points, dtype=float), np.asarray(valid, dtype=bool)
    if points.shape != (4, 3) or valid.shape != (4,):
        return "contacts need 4 points and 4 flags"
    if not math.isfinite(stamp):
        return "contact stamp is NaN or inf"
    if not np.all(np.isfinite(points[valid])):
        return "a valid contact point contains NaN or inf"
    far = np.linalg.norm(points, axis=1) > max_offset
    if np.any(far & valid):
        return f"a contact point lies more than {max_offset} m from its fingertip frame"
    return ""
