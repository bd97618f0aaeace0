"""Sensor models of the simulator (no rclpy, no pybullet): an object-pose camera/mocap and tactile fingertips.

What a lab feeds the controller instead of the ground truth (docs/architecture.md, "Sensing inputs"):

- :class:`ObjectPoseSensor`: a camera or motion-capture pipeline. It samples the true pose of the
  object's frame at ``rate`` Hz (on the simulator's ticks: a sample is taken at the first tick at or
  after its nominal time k/rate, so the long-run rate is exact and never drifts), stamps it with the
  tick at which it was taken (the measurement time) and delivers it ``latency`` seconds later (at
  the first tick at or after stamp + latency). Gaussian noise on the position (per palm axis) and on
  the orientation (a rotation vector with that std per palm axis, composed on the left with the
  true rotation; the quaternion stays unit), and dropouts: independent per sample with probability
  ``dropout``, or in bursts (a two-state Markov chain with long-run drop fraction ``dropout`` and a
  mean run of ``dropout_burst`` dropped samples).
- :class:`TactileSensor`: a tactile fingertip. From the world's mean contact point of each
  fingertip with the object (palm frame) and the fingertip frames, the contact point in the
  fingertip frame (origin at the tip-sphere centre, the URDF ``link_*_tip``, axes of the distal
  link) with Gaussian noise, and the normal force with Gaussian noise; a contact is valid only when
  its measured normal force exceeds ``force_threshold``.

Times are integer nanoseconds of simulated time, so stamps and latencies are exact.
Both take a ``seed``: the same seed and the same calls give the same measurements.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from allegro_description.joints import FINGERS

FloatArray = NDArray[np.float64]
T = TypeVar("T")  # a sensor model _named builds
# Independent random streams of the two sensors from one seed.
_POSE_STREAM = 1
_TACTILE_STREAM = 2


def quaternion_multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product a ⊗ b of quaternions (x, y, z, w): the rotation b, then a."""
    ax, ay, az, aw = np.asarray(a, dtype=float)
    bx, by, bz, bw = np.asarray(b, dtype=float)
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def rotation_vector_quaternion(v: ArrayLike) -> FloatArray:
    """Quaternion (x, y, z, w) of the rotation by |v| rad about v."""
    v = np.asarray(v, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([0.5 * v[0], 0.5 * v[1], 0.5 * v[2], 1.0]) / math.sqrt(1.0 + 0.25 * angle * angle)
    axis = v / angle
    return np.array([*(math.sin(angle / 2) * axis), math.cos(angle / 2)])


def quaternion_angle(a: ArrayLike, b: ArrayLike) -> float:
    """Angle [rad] of the rotation between two unit quaternions (sign-independent)."""
    dot = abs(float(np.dot(np.asarray(a, dtype=float), np.asarray(b, dtype=float))))
    return 2.0 * math.acos(min(1.0, dot))


def _non_negative(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return value


@dataclass(frozen=True)
class PoseSample:
    """One measured pose of the object's frame in the palm frame."""

    stamp_ns: int  # measurement time (the tick whose true pose was measured)
    publish_ns: int  # when it is due for publication: the first tick at or after stamp + latency
    position: FloatArray  # (3,) [m]
    quaternion: FloatArray  # (4,) x, y, z, w, unit


class ObjectPoseSensor:
    """A camera / mocap pipeline: rate, latency, Gaussian pose noise, dropouts (see the module docstring).

    ``rate`` 0 switches it off (``update`` then returns nothing).
    """

    def __init__(
        self,
        *,
        rate: float = 30.0,
        latency: float = 0.03,
        position_noise: float = 0.001,
        orientation_noise: float = 0.01,
        dropout: float = 0.0,
        dropout_burst: float = 0.0,
        seed: int = 0,
    ) -> None:
        """Rate [Hz] (0: off), latency [s], noise std [m] and [rad], dropout probability in [0, 1).

        dropout_burst: mean number of consecutive dropped samples (0: independent drops, else >= 1).
        ValueError for a value out of range.
        """
        self.rate = _non_negative("rate", rate)
        self.latency = _non_negative("latency", latency)
        self.position_noise = _non_negative("position_noise", position_noise)
        self.orientation_noise = _non_negative("orientation_noise", orientation_noise)
        self.dropout = _non_negative("dropout", dropout)
        if self.dropout >= 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout!r}")
        self.dropout_burst = _non_negative("dropout_burst", dropout_burst)
        if 0.0 < self.dropout_burst < 1.0:
            raise ValueError(f"dropout_burst must be 0 (independent drops) or >= 1 sample, got {dropout_burst!r}")
        # Markov chain of drops: P(drop | previous kept) = enter, P(drop | previous dropped) = stay.
        if self.dropout_burst >= 1.0 and self.dropout > 0.0:
            self._stay = 1.0 - 1.0 / self.dropout_burst
            self._enter = self.dropout / (self.dropout_burst * (1.0 - self.dropout))
            if self._enter > 1.0:
                raise ValueError(
                    f"dropout {self.dropout} cannot come in bursts of {self.dropout_burst} samples on average: "
                    f"needs dropout <= burst / (burst + 1) = {self.dropout_burst / (self.dropout_burst + 1):.3f}"
                )
        else:
            self._stay = self._enter = self.dropout
        self.seed = int(seed)
        self._rng = np.random.default_rng([self.seed, _POSE_STREAM])
        self.latency_ns = round(self.latency * 1e9)
        self.sampled = 0  # samples taken (kept or dropped)
        self.dropped = 0
        self.delivered = 0
        self._pending: deque[PoseSample] = deque()
        self._origin_ns: int | None = None
        self._k = 0  # index of the next nominal sample time
        self._last_dropped = False

    @property
    def enabled(self) -> bool:
        """False when rate is 0."""
        return self.rate > 0.0

    def _nominal_ns(self, k: int) -> int:
        assert self._origin_ns is not None
        return self._origin_ns + round(k * 1e9 / self.rate)

    def clear(self) -> None:
        """Forget the samples in flight and restart the schedule at the next update (a new scene)."""
        self._pending.clear()
        self._origin_ns = None
        self._k = 0
        self._last_dropped = False

    def update(self, t_ns: int, position: ArrayLike, quaternion: ArrayLike) -> list[PoseSample]:
        """The true pose at simulated time t_ns; returns the samples due for publication now, oldest first.

        Call once per tick with non-decreasing t_ns. The first call starts the schedule (a sample at once).
        """
        if not self.enabled:
            return []
        t_ns = int(t_ns)
        if self._origin_ns is None:
            self._origin_ns, self._k = t_ns, 0
        if t_ns >= self._nominal_ns(self._k):
            # One sample per tick at most; nominal times already past are skipped (rate > tick rate).
            while self._nominal_ns(self._k) <= t_ns:
                self._k += 1
            self._sample(t_ns, position, quaternion)
        due: list[PoseSample] = []
        while self._pending and self._pending[0].publish_ns <= t_ns:
            due.append(self._pending.popleft())
        self.delivered += len(due)
        return due

    def _sample(self, t_ns: int, position: ArrayLike, quaternion: ArrayLike) -> None:
        self.sampled += 1
        drop = self._rng.random() < (self._stay if self._last_dropped else self._enter)
        self._last_dropped = drop
        if drop:
            self.dropped += 1
            return
        p = np.asarray(position, dtype=float) + self._rng.normal(0.0, 1.0, 3) * self.position_noise
        q = np.asarray(quaternion, dtype=float)
        q = q / np.linalg.norm(q)
        noise = rotation_vector_quaternion(self._rng.normal(0.0, 1.0, 3) * self.orientation_noise)
        q = quaternion_multiply(noise, q)
        q = q / np.linalg.norm(q)
        self._pending.append(PoseSample(t_ns, t_ns + self.latency_ns, p, q))


class ContactLike(Protocol):
    """What the tactile model reads of a fingertip's contact (the world's ContactInfo)."""

    finger: str
    in_contact: bool
    normal_force: float  # N
    position: NDArray[np.float64]  # mean contact point in the palm frame [m]


@dataclass(frozen=True)
class TactileReading:
    """One fingertip's measured contact."""

    finger: str
    valid: bool  # in contact with a measured normal force above the threshold
    point: FloatArray  # (3,) contact point in the fingertip frame [m]; zeros when not valid
    normal_force: float  # measured normal force [N] (>= 0), NaN when the sensor does not measure it


class TactileSensor:
    """Tactile fingertips: contact point in the fingertip frame, validity by force threshold, normal force."""

    def __init__(
        self,
        *,
        position_noise: float = 0.0005,
        force_threshold: float = 0.1,
        force_noise: float = 0.05,
        measure_force: bool = True,
        seed: int = 0,
    ) -> None:
        """Noise std of the point [m] (per fingertip axis) and of the force [N]; threshold [N]."""
        self.position_noise = _non_negative("position_noise", position_noise)
        self.force_threshold = _non_negative("force_threshold", force_threshold)
        self.force_noise = _non_negative("force_noise", force_noise)
        self.measure_force = bool(measure_force)
        self.seed = int(seed)
        self._rng = np.random.default_rng([self.seed, _TACTILE_STREAM])

    def measure(
        self, contacts: Sequence[ContactLike], tip_positions: ArrayLike, tip_rotations: ArrayLike
    ) -> list[TactileReading]:
        """One reading per fingertip in FINGERS order (index, middle, ring, thumb).

        contacts: per fingertip (matched by ``finger``; a finger not listed has none);
        tip_positions (4, 3) and tip_rotations (4, 3, 3): the fingertip frames in the palm frame in
        FINGERS order (columns of a rotation = the frame's axes).
        """
        n = len(FINGERS)
        positions = np.asarray(tip_positions, dtype=float).reshape(n, 3)
        rotations = np.asarray(tip_rotations, dtype=float).reshape(n, 3, 3)
        by_finger = {c.finger: c for c in contacts}
        touching = np.zeros(n, dtype=bool)
        true_force, where = np.zeros(n), positions.copy()
        for i, finger in enumerate(FINGERS):
            c = by_finger.get(finger)
            if c is not None and c.in_contact:
                touching[i], true_force[i], where[i] = True, c.normal_force, c.position
        # One draw per fingertip and cycle whatever the contacts: the noise stream does not depend on them.
        force = np.maximum(0.0, true_force + self._rng.normal(0.0, 1.0, n) * self.force_noise)
        noise = self._rng.normal(0.0, 1.0, (n, 3)) * self.position_noise
        valid = touching & (force > self.force_threshold)
        # p_local = Rᵀ (p − o) per finger, as row vectors: (p − o) R.
        points = np.einsum("ij,ijk->ik", where - positions, rotations) + noise
        points[~valid] = 0.0
        readings = [
            TactileReading(finger, bool(valid[i]), points[i], float(force[i]) if self.measure_force else math.nan)
            for i, finger in enumerate(FINGERS)
        ]
        return readings


# The simulator node's sensor parameters (config/sim.yaml) and their defaults: the models' own.
SENSOR_PARAMETERS: dict[str, Any] = {
    "object_pose_rate": 30.0,
    "object_pose_latency": 0.03,
    "object_pose_position_noise": 0.001,
    "object_pose_orientation_noise": 0.01,
    "object_pose_dropout": 0.0,
    "object_pose_dropout_burst": 0.0,
    "tactile_enabled": True,
    "tactile_position_noise": 0.0005,
    "tactile_force_threshold": 0.1,
    "tactile_force_noise": 0.05,
    "tactile_measure_force": True,
    "sensor_seed": 0,
}


# The models' fields that are node parameters, each named <prefix><field> (besides the shared sensor_seed).
POSE_FIELDS = ("rate", "latency", "position_noise", "orientation_noise", "dropout", "dropout_burst")
TACTILE_FIELDS = ("position_noise", "force_threshold", "force_noise", "measure_force")


def _named(prefix: str, make: Callable[..., T], fields: tuple[str, ...], values: Mapping[str, Any], seed: int) -> T:
    """make(field=values[prefix + field] for each field, seed=seed).

    Its ValueError (which starts with the field's name) names the node parameter instead.
    """
    try:
        return make(**{name: values[prefix + name] for name in fields}, seed=seed)
    except ValueError as exc:
        raise ValueError(f"{prefix}{exc}") from None


def sensor_models(values: Mapping[str, Any]) -> tuple[ObjectPoseSensor, TactileSensor | None]:
    """The node's sensor models from its parameter values (a name left out keeps its default).

    The tactile model is None when tactile_enabled is false; the pose model is off at rate 0.
    ValueError (naming the parameter) if a value is out of range.
    """
    v = {**SENSOR_PARAMETERS, **{k: values[k] for k in SENSOR_PARAMETERS if k in values}}
    seed = v["sensor_seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"sensor_seed must be an integer >= 0, got {seed!r}")
    pose = _named("object_pose_", ObjectPoseSensor, POSE_FIELDS, v, seed)
    if not v["tactile_enabled"]:
        return pose, None
    return pose, _named("tactile_", TactileSensor, TACTILE_FIELDS, v, seed)
