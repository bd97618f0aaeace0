"""Time series of one trial as NumPy arrays: what a bag holds, in the form the metrics and plots use.

Times are seconds of the stack's clock (simulated time in simulation, the hand's time on
hardware), taken from the messages' header stamps. Each group is optional: a bag recorded with
``ros2 bag record`` on hardware has no object ground truth and no contact state, and bags from
before the sensing inputs (issue 13) have no measured pose and no tactile contacts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Fingertip order of ContactState (index, middle, ring, thumb), the same as allegro_description.FINGERS.
FINGER_ORDER = ("index", "middle", "ring", "thumb")


def _check_times(name: str, t: FloatArray, *arrays: NDArray[Any]) -> None:
    if t.ndim != 1:
        raise ValueError(f"{name}: times must be one-dimensional")
    for a in arrays:
        if a.shape[0] != t.shape[0]:
            raise ValueError(f"{name}: {a.shape[0]} samples but {t.shape[0]} times")
    if t.size and not np.all(np.isfinite(t)):
        raise ValueError(f"{name}: non-finite times")


@dataclass
class ControllerSeries:
    """ControllerState over time (or the virtual frame recomputed from joint states)."""

    t: FloatArray
    x: FloatArray  # (N, 6) virtual frame [m, rad]
    reference: FloatArray  # (N, 6) ramped reference in force
    reference_goal: FloatArray  # (N, 6) end point of the ramp
    tolerance: FloatArray  # (N, 6)
    saturated: BoolArray  # (N,)
    mode: NDArray[np.uint8]  # (N,)
    x_initial: FloatArray  # (N, 6)
    cycle: NDArray[np.int64] | None = None  # (N,) ControllerState.cycle; None when not recorded
    # (N, 4) ControllerState.attitude_base (x, y, z, w): R_pa = R_0 R(γ_a); None: the palm (identity)
    attitude_base: FloatArray | None = None
    source: str = "controller_state"  # or "joint_states" (recomputed: no controller topic was recorded)

    def __post_init__(self) -> None:
        _check_times("controller_state", self.t, self.x, self.reference, self.reference_goal, self.tolerance)
        if self.cycle is not None:
            _check_times("controller_state", self.t, self.cycle)


@dataclass
class JointSeries:
    """joint_states (measured) or effort_commands (commanded): 16 joints in driver order."""

    t: FloatArray
    position: FloatArray  # (N, 16) or (N, 0) for commands
    velocity: FloatArray
    effort: FloatArray  # (N, 16)

    def __post_init__(self) -> None:
        _check_times("joints", self.t, self.effort)


@dataclass
class ObjectSeries:
    """Ground truth of the object (simulator only)."""

    t: FloatArray
    position: FloatArray  # (N, 3) centre of mass in the palm frame [m]
    quaternion: FloatArray  # (N, 4) x, y, z, w
    held: BoolArray
    dropped: BoolArray
    drop_time: FloatArray
    contacts: NDArray[np.int64]

    def __post_init__(self) -> None:
        _check_times("object_state", self.t, self.position, self.quaternion, self.dropped, self.contacts)


@dataclass
class ContactSeries:
    """Per-fingertip contact state (simulator only), columns in FINGER_ORDER."""

    t: FloatArray
    in_contact: BoolArray  # (N, 4)
    normal_force: FloatArray  # (N, 4) [N]
    slip_speed: FloatArray  # (N, 4) [m/s]

    def __post_init__(self) -> None:
        _check_times("contact_state", self.t, self.in_contact, self.normal_force, self.slip_speed)


@dataclass
class MeasuredPoseSeries:
    """object_pose: the object's pose as a camera / mocap pipeline (or the simulator's model of one) measured it."""

    t: FloatArray  # (N,) header stamps: the measurement times [s], not the arrival
    position: FloatArray  # (N, 3) the object frame's origin in the palm frame [m] (the simulator: geometric centre)
    quaternion: FloatArray  # (N, 4) x, y, z, w
    frame_id: tuple[str, ...] = ()  # the frame_ids seen (the contract: only the palm's)

    def __post_init__(self) -> None:
        _check_times("object_pose", self.t, self.position, self.quaternion)


@dataclass
class TactileSeries:
    """tactile_contacts: per fingertip (columns in FINGER_ORDER) the measured contact, one row per message."""

    t: FloatArray  # (N,) header stamps: the measurement times [s]
    valid: BoolArray  # (N, 4); a finger not listed in a message is not valid
    point: FloatArray  # (N, 4, 3) contact point in the fingertip frame [m]; NaN where not valid
    normal_force: FloatArray  # (N, 4) [N]; NaN where not measured or not listed

    def __post_init__(self) -> None:
        _check_times("tactile_contacts", self.t, self.valid, self.point, self.normal_force)


@dataclass
class TrialData:
    """Everything recorded in one trial; metadata is the bag's custom_data (decoded)."""

    controller: ControllerSeries | None = None
    joints: JointSeries | None = None
    commands: JointSeries | None = None
    object: ObjectSeries | None = None
    contacts: ContactSeries | None = None
    clock: FloatArray | None = None
    measured_pose: MeasuredPoseSeries | None = None  # object_pose; None when not recorded (older bags)
    tactile: TactileSeries | None = None  # tactile_contacts; None when not recorded
    metadata: dict[str, Any] = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)  # last /diagnostics per status name
