"""The paper's robust manipulation law and the conventional baseline, as pure step functions.

Both controllers share one interface: ``set_mode``, ``set_reference`` and
``step(t, q, qdot) -> (tau (16,), StepInfo)``. ``t`` is the measurement time [s] (joint-state
stamp); the controller keeps its own clock as the sum of valid sample intervals, so ramps, the
integrator and the dither phase depend only on the stamps (deterministic in lockstep simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from allegro_description.geometry import TORQUE_LIMIT
from allegro_description.hand import JointReading
from allegro_description.joints import FINGER_JOINTS, FINGERS, NUM_JOINTS
from allegro_description.postures import PARKED_FINGER
from allegro_description.transforms import matrix_quaternion
from blindgrasp_controller import compiled
from blindgrasp_controller.hand_model import HandKinematics, HandModel, cross
from blindgrasp_controller.law.frame import (
    GraspGram,
    VirtualFrame,
    compute_frame,
    euler_xyz,
    grasp_gram,
    grasp_gram_eigenvalues,
    grasp_matrix,
    grasp_solve_forces,
    internal_force,
    rotation_xyz,
    s_solve,
    s_transpose_solve,
    wrap_angle,
    wrap_angles3,
)
from blindgrasp_controller.law.gains import PAPER_HARDWARE, PidGains
from blindgrasp_controller.law.reach import check_motion
from blindgrasp_controller.law.reference import QuinticRamp
from blindgrasp_controller.law.task_frame import (
    MIN_RATE_RATIO,
    ContactTracker,
    ObjectPoseEstimator,
    TaskFrameSource,
    check_contacts,
)
from blindgrasp_controller.postures import check_posture, default_table

# Smaller non-zero request values are no motion or tolerance a hand can show: they are refused.
MIN_MEANINGFUL_VALUE = 1e-9
# What the orientation γ_a of x is measured from (ControllerConfig.attitude_frame).
ATTITUDE_FRAMES = ("palm", "grasp")


def _read_only(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.flags.writeable = False
    return out


PALM_BASE = _read_only(np.eye(3))  # R_0 under "palm"; shared by every StepInfo
PALM_QUATERNION = _read_only(np.array([0.0, 0.0, 0.0, 1.0]))


class Mode(IntEnum):
    """Controller modes (values match blindgrasp_msgs ControllerState.MODE_*)."""

    OFF = 0
    HOLD = 1
    TRACK = 2
    POSTURE = 3  # joint PD with gravity compensation to a named posture, along a joint-space ramp
    GRAVITY = 4  # hand gravity compensation only: the fingers float and can be posed by hand
    GRASP = 5  # close the used fingers on an object between them; HOLD by itself on contact


# Modes without a virtual-frame reference; a change into or out of one is rate limited.
JOINT_MODES = (Mode.POSTURE, Mode.GRAVITY, Mode.GRASP)
MODE_NAMES = ", ".join(f"{m.value} ({m.name})" for m in Mode)


class Frame(IntEnum):
    """Reference frames of a SetReference request (values match SetReference.FRAME_*)."""

    INITIAL = 0
    CURRENT = 1
    ABSOLUTE = 2


def _per_joint(values: dict[str, tuple[float, float, float, float]]) -> np.ndarray:
    out = np.zeros(NUM_JOINTS)
    for finger, row in values.items():
        out[list(FINGER_JOINTS[finger])] = row
    return out


# Appendix table of the paper: d_j = a_j sin(2π f t) + b_j [N m], f = 150 Hz; the ring finger has none.
PAPER_DITHER_AMPLITUDE = _per_joint(
    {
        "index": (0.0990, 0.0873, 0.0936, 0.0828),
        "middle": (0.0981, 0.0639, 0.0747, 0.0648),
        "thumb": (0.1152, 0.0720, 0.1224, 0.0648),
    }
)
PAPER_DITHER_OFFSET = _per_joint(
    {
        "index": (-0.0110, -0.0255, -0.0260, -0.0140),
        "middle": (-0.0175, -0.0045, -0.0065, -0.0040),
        "thumb": (-0.0250, -0.0130, -0.0180, 0.0010),
    }
)
# Parked posture of an unused finger (the ring by default): the one the simulator forms the grasp with.
DEFAULT_PARK_POSITION = np.tile(PARKED_FINGER, 4)
# Joint PD gains for the parked finger; the distal joint's inertia is ~1.4e-5 kg m², so K_d·T/I
# stays below 1 at 3 ms with K_d = 0.003.
DEFAULT_PARK_KP = np.tile([0.3, 0.3, 0.3, 0.3], 4)
DEFAULT_PARK_KD = np.tile([0.003, 0.003, 0.003, 0.003], 4)


def _vec(value: object, size: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name} must have {size} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that parameterises both laws (units SI; task-frame vectors are (p [m], γ [rad]))."""

    gains: PidGains = PAPER_HARDWARE
    fingers: tuple[str, ...] = ("index", "middle", "thumb")  # tips 1, 2, 3 define the frame
    internal_force_gain: float = 80.0  # k_f [N/m]
    integral_limit: np.ndarray = field(default_factory=lambda: np.array([5.0, 5.0, 5.0, 0.3, 0.3, 0.3]))  # |K_i ∫e|
    freeze_integrator_on_saturation: bool = True
    tolerance: np.ndarray = field(default_factory=lambda: np.zeros(6))  # set-point tolerance [m, rad]
    tolerance_gating: bool = True  # integrator and dither off inside the tolerance (paper's hardware)
    hand_gravity_compensation: bool = True
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))  # palm frame [m/s²]
    nominal_object_mass: float = 0.0  # m̂_o [kg] (proposed law only)
    dither_enabled: bool = False
    dither_frequency: float = 150.0  # [Hz]
    dither_amplitude: np.ndarray = field(default_factory=PAPER_DITHER_AMPLITUDE.copy)  # a_j [N m]
    dither_offset: np.ndarray = field(default_factory=PAPER_DITHER_OFFSET.copy)  # b_j [N m]
    torque_limit: np.ndarray = field(default_factory=lambda: np.full(NUM_JOINTS, TORQUE_LIMIT))  # [N m]
    park_position: np.ndarray = field(default_factory=DEFAULT_PARK_POSITION.copy)  # [rad]
    park_kp: np.ndarray = field(default_factory=DEFAULT_PARK_KP.copy)  # [N m/rad]
    park_kd: np.ndarray = field(default_factory=DEFAULT_PARK_KD.copy)  # [N m s/rad]
    ramp_duration: float = 2.0  # default ramp duration [s]
    max_ramp_duration: float = 60.0  # [s]
    max_translation: float = 0.05  # |p_goal - p_a(0)| bound [m]
    max_rotation: float = 1.0  # per-axis |γ_goal - γ_a(0)| bound [rad]
    max_abs_beta: float = 1.3  # keep goals away from the Euler singularity at |β| = π/2 [rad]
    min_cos_beta: float = 0.1  # below it the manipulation wrench is switched off (singular S)
    max_dt: float = 0.05  # longer sample gaps do not advance the controller clock [s]
    joint_damping: float | None = None  # conventional: C [N m s/rad]; None = the proposed law's K_d ė (matched)
    attitude_gain: float | None = None  # conventional: K_o [N m]; None = mean(K_p rotation) / 2
    # Posture of the redundant joints (ours, both laws): 4 joints per finger move a 3-D tip, and the
    # paper leaves that 1-D null space to viscous friction; torques projected into the null space of
    # each finger's Ĵᵀ pull it to the posture taken at HOLD without changing the tip forces.
    null_space_stiffness: float = 0.0  # K_n [N m/rad]; 0 = the paper's law
    null_space_damping: float = 0.0  # D_n [N m s/rad]
    # Source of x (task_frame.py): the paper's fingertip frame, tactile contact points, or a
    # measured object pose; with a stale or lost input x follows the fingertips without a jump.
    task_frame: str = TaskFrameSource.FINGERTIPS.value
    # What γ_a is measured from: "palm" (the paper: XYZ Euler angles of R_pa in the palm frame) or
    # "grasp" (ours: of R_0ᵀ R_pa, R_0 the frame's orientation when x(0) was taken, so γ_a(0) = 0,
    # far from the ±π wrap and the β = ±π/2 singularity wherever the grasp puts the frame; a
    # rotation command turns the frame about its own axes at the grasp). Then ω_a = R_0 S(γ) γ̇.
    attitude_frame: str = "palm"
    object_pose_timeout: float = 0.2  # s without a pose sample: propagate on the fingertips alone
    pose_correction_time: float = 0.3  # s, time constant of blending each pose sample in
    # Learn how much farther the object turns than the fingertip frame (rolling) from the pose
    # samples, and propagate x and ẋ with it between samples; False: rigidly with the fingertips.
    pose_learn_rolling: bool = True
    # The dither under object_pose (off by default): its 150 Hz joint torques, a few N at the tips,
    # also break the contacts' static friction. The blind law never sees the object slide over the
    # tips; a loop on the measured object pose does and chases it: on flat faces (prism, cube) the
    # tips then roll over the faces toward a collinear grasp, the loop saturates and the grasp is
    # lost. The cost: without it the joints' static friction stops a turn nearer the band's edge.
    pose_dither: bool = False
    # Under contacts the same moment needs forces ∝ 1/ℓ on the contacts' smaller triangle (spread ℓ_c
    # vs the tips' ℓ_t), so K_d's angular damping becomes (ℓ_t/ℓ_c)² times the fingertips' joint
    # damping, past the 333 Hz loop's stability bound: the demo 4 sphere oscillated, saturated,
    # dropped. True: the rotational K_d × (ℓ_c/ℓ_t)², the joint-space damping of the fingertip frame.
    contact_damping_scale: bool = True
    # Proposed law (ours): the squeeze k_f grows when a tip's manipulation force would leave a friction
    # cone of this μ̂ about the squeeze direction (0: a fixed k_f, the paper). A fixed k_f that holds
    # a 0.3 kg prism (120) makes a 0.2 kg sphere's turns stick.
    squeeze_friction: float = 0.0
    contact_timeout: float = 0.05  # s without a finger's contact: held where last seen, reported as fingertips
    # Above this cond(ĜĜᵀ) (tips nearly collinear, σ_min(Ĝ) of ~2 mm) the manipulation and weight
    # terms are switched off: Ĝ† would turn a fixed moment into forces growing as 1/offset.
    max_grasp_condition: float = 1e6
    # set_reference checks on the controller's model that the fingers can carry the tips to the
    # goal (reach.py), keeping reach_margin inside the joint limits; allow_unreachable: accept anyway.
    check_reach: bool = False  # the node's parameter defaults to True
    gating_fraction: float = 1.0  # the gate closes inside this fraction of the band (1 = the paper)
    # Anti-windup for static friction (ours; zeros = the paper): the fraction of an axis's ∫e dropped
    # when its error first crosses zero after a reference change while the integral pushes on past
    # the goal. Driving a turn through the joints' and contacts' friction winds the integral up
    # (the paper names this wind-up); past the goal that friction turns round but the integral does
    # not, and held the sphere 0.07 rad beyond the goal for ~10 s. An axis takes part once its
    # |e| has left its band (axes without a band are left alone), once per reference.
    crossing_reset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    reach_margin: float = 0.01  # rad
    allow_unreachable: bool = False
    # POSTURE and GRAVITY (joint space, all 16 joints, the torque limit still last).
    postures: dict[str, np.ndarray] = field(default_factory=default_table)  # name -> 16 angles [rad]
    posture_kp: np.ndarray = field(default_factory=lambda: np.full(NUM_JOINTS, 0.5))  # [N m/rad]
    posture_kd: np.ndarray = field(default_factory=lambda: np.full(NUM_JOINTS, 0.005))  # [N m s/rad]
    posture_speed: float = 1.0  # peak joint speed of a posture ramp [rad/s]
    # Largest torque change per second of any joint while a mode change into or out of a joint mode
    # settles (the limiter is off otherwise, so OFF/HOLD/TRACK are the paper's law unchanged).
    mode_torque_rate: float = 2.0  # [N m/s]
    # GRASP: each used tip follows a point moving toward the tips' initial centroid at grasp_speed,
    # through a tip spring-damper whose pull is capped at the paper's squeeze k_f |p_a - p_t|.
    grasp_stiffness: float = 200.0  # [N/m]
    grasp_damping: float = 1.0  # [N s/m]
    grasp_speed: float = 0.05  # tip speed limit of the closing points [m/s]
    grasp_stop_speed: float = 0.005  # a tip slower than this has stopped [m/s]
    grasp_contact_time: float = 0.2  # every tip stopped with the squeeze saturated this long: contact [s]
    grasp_min_spread: float = 0.02  # RMS tip distance from their centroid below which nothing is held [m]
    # A stopped finger whose pull gives less joint torque than this presses on nothing: it is stretched
    # along the pull (a straight finger) or at a joint limit, not stopped by an object.
    grasp_min_torque: float = 0.05  # [N m]
    grasp_timeout: float = 5.0  # no contact this long after GRASP: back to grasp_open_posture [s]
    grasp_open_posture: str = "open"

    def __post_init__(self) -> None:
        fingers = tuple(self.fingers)
        if len(fingers) < 3 or len(set(fingers)) != len(fingers) or any(f not in FINGERS for f in fingers):
            raise ValueError(f"fingers must be >= 3 distinct names of {FINGERS}, got {fingers}")
        object.__setattr__(self, "fingers", fingers)
        for name, size in (("integral_limit", 6), ("tolerance", 6), ("gravity", 3), ("crossing_reset", 6)):
            object.__setattr__(self, name, _vec(getattr(self, name), size, name))
        for name in (
            "dither_amplitude", "dither_offset", "torque_limit", "park_position", "park_kp", "park_kd",
            "posture_kp", "posture_kd",
        ):  # fmt: skip
            object.__setattr__(self, name, _vec(getattr(self, name), NUM_JOINTS, name))
        if not isinstance(self.postures, dict):
            raise ValueError("postures must be a dict of name -> 16 joint angles")
        object.__setattr__(self, "postures", {str(k): check_posture(str(k), v) for k, v in self.postures.items()})
        if np.any(self.posture_kp < 0.0) or np.any(self.posture_kd < 0.0):
            raise ValueError("posture_kp and posture_kd must be >= 0")
        if not (np.isfinite(self.grasp_damping) and self.grasp_damping >= 0.0):
            raise ValueError(f"grasp_damping must be finite and >= 0, got {self.grasp_damping}")
        for name in (
            "posture_speed", "mode_torque_rate", "grasp_stiffness", "grasp_speed", "grasp_stop_speed",
            "grasp_contact_time", "grasp_min_spread", "grasp_timeout", "grasp_min_torque",
        ):  # fmt: skip
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if np.any(self.torque_limit <= 0.0):
            raise ValueError("torque_limit must be > 0")
        if np.any(self.tolerance < 0.0) or np.any(self.integral_limit < 0.0):
            raise ValueError("tolerance and integral_limit must be >= 0")
        if np.any(self.crossing_reset < 0.0) or np.any(self.crossing_reset > 1.0):
            raise ValueError(f"crossing_reset must be 6 fractions in [0, 1], got {self.crossing_reset}")
        if np.any(self.park_kp < 0.0) or np.any(self.park_kd < 0.0):
            raise ValueError("park gains must be >= 0")
        for name in (
            "internal_force_gain",
            "squeeze_friction",
            "nominal_object_mass",
            "dither_frequency",
            "ramp_duration",
            "null_space_stiffness",
            "null_space_damping",
        ):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        for name in ("max_ramp_duration", "max_translation", "max_rotation", "max_dt"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not 0.0 < self.max_abs_beta < np.pi / 2 or not 0.0 < self.min_cos_beta < 1.0:
            raise ValueError("max_abs_beta must be in (0, π/2) and min_cos_beta in (0, 1)")
        for name in ("joint_damping", "attitude_gain"):
            value = getattr(self, name)
            if value is not None and (not np.isfinite(value) or value < 0.0):
                raise ValueError(f"{name} must be finite and >= 0 (or None), got {value}")
        if self.attitude_frame not in ATTITUDE_FRAMES:
            raise ValueError(f"attitude_frame must be one of {list(ATTITUDE_FRAMES)}, got {self.attitude_frame!r}")
        sources = [source.value for source in TaskFrameSource]
        if self.task_frame not in sources:
            raise ValueError(f"task_frame must be one of {sources}, got {self.task_frame!r}")
        for name in ("object_pose_timeout", "contact_timeout"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and 0.0 < value <= 1.0):
                raise ValueError(f"{name} must be in (0, 1] s, got {value}")
        if not (np.isfinite(self.gating_fraction) and 0.0 < self.gating_fraction <= 1.0):
            raise ValueError(f"gating_fraction must be in (0, 1], got {self.gating_fraction}")
        if not (np.isfinite(self.reach_margin) and 0.0 <= self.reach_margin <= 0.5):
            raise ValueError(f"reach_margin must be in [0, 0.5] rad, got {self.reach_margin}")
        if not (np.isfinite(self.max_grasp_condition) and self.max_grasp_condition > 1.0):
            raise ValueError(f"max_grasp_condition must be finite and > 1, got {self.max_grasp_condition}")
        if not (np.isfinite(self.pose_correction_time) and 0.0 <= self.pose_correction_time <= 5.0):
            raise ValueError(f"pose_correction_time must be in [0, 5] s, got {self.pose_correction_time}")

    def with_(self, **changes: object) -> ControllerConfig:
        """Copy with some fields changed (validated)."""
        return replace(self, **changes)


@dataclass
class StepInfo:
    """What one control step computed (the content of the ControllerState message)."""

    mode: Mode
    x: np.ndarray
    x_dot: np.ndarray
    x_initial: np.ndarray
    reference: np.ndarray
    reference_goal: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    manipulation_wrench: np.ndarray
    integrator: np.ndarray
    tolerance: np.ndarray
    in_tolerance: np.ndarray
    all_in_tolerance: bool
    integrator_frozen: bool
    dither_active: bool
    saturated_joints: int
    singular: bool
    tau_unsaturated: np.ndarray
    dt: float
    fault: str = ""  # non-empty when the command was replaced by zero effort
    task_frame: str = TaskFrameSource.FINGERTIPS.value  # source of x this cycle (after any fallback)
    ill_conditioned: bool = False  # Ĝ near rank loss: manipulation and weight terms off this cycle
    tips: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # points of the frame (n, 3) [m]
    tip_forces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # commanded at them (n, 3) [N]
    posture: str = ""  # POSTURE: the posture being approached
    rate_limited: bool = False  # a mode change's torque rate limit shaped this command
    event: str = ""  # a mode change the controller made by itself this cycle (GRASP's outcome)
    attitude_base: np.ndarray = field(default_factory=lambda: PALM_BASE)  # R_0: γ_a = euler(R_0ᵀ R_pa)

    @property
    def saturated(self) -> bool:
        """Whether at least one joint torque was clipped."""
        return self.saturated_joints > 0


@dataclass(frozen=True)
class ReferenceResult:
    """Answer to a set_reference call."""

    accepted: bool
    message: str
    reference_goal: np.ndarray
    tolerance: np.ndarray


def squeeze_factor(tips: np.ndarray, centroid: np.ndarray, forces: np.ndarray, k_f: float, mu: float) -> float:
    """S >= 1 so that the squeeze s k_f (p_a - p_t) keeps every tip's force inside a friction cone of μ̂ = mu.

    Blind: the contact normal is taken along the squeeze (tip toward the centroid). With f_m the
    manipulation force at a tip, its part along n adds to the squeeze, the rest is tangential:
    |f_t| <= μ̂ (s k_f d + f_m·n) for every tip, d = |p_a - p_t|.
    """
    lever = centroid[None, :] - tips
    d = np.sqrt(np.einsum("ij,ij->i", lever, lever))
    n = lever / d[:, None]
    f = forces.reshape(-1, 3)
    along = np.einsum("ij,ij->i", f, n)
    tangential = np.sqrt(np.maximum(np.einsum("ij,ij->i", f, f) - along * along, 0.0))
    need = (tangential / mu - along) / (k_f * d)
    return max(1.0, float(need.max()))


def attitude_moment(rotation: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """Σ_l ρ_l × ρ_l^d over the columns of two rotations (3,), in plain floats (the attitude spring's moment / K_o)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = rotation.tolist()
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = desired.tolist()
    mx = (a10 * b20 - a20 * b10) + (a11 * b21 - a21 * b11) + (a12 * b22 - a22 * b12)
    my = (a20 * b00 - a00 * b20) + (a21 * b01 - a01 * b21) + (a22 * b02 - a02 * b22)
    mz = (a00 * b10 - a10 * b00) + (a01 * b11 - a11 * b01) + (a02 * b12 - a12 * b02)
    return np.array([mx, my, mz])


def palm_moment(gamma: np.ndarray, u: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """The palm-frame moment Y = R_0 S(γ)⁻ᵀ u whose generalised force on γ_a is u (R_0 = base, None: I)."""
    moment = s_transpose_solve(gamma, u)
    return moment if base is None else base @ moment


@dataclass(slots=True)
class TaskCycle:
    """What a law's task torques are computed from in one cycle (VirtualFrameController._task_torques)."""

    frame: VirtualFrame
    columns: np.ndarray  # (n, 4, 3): finger i's Ĵ_iᵀ, row j the tip velocity per unit rate of its joint j
    qdot_used: np.ndarray
    r: np.ndarray  # reference (6,)
    error: np.ndarray  # x - r, angles wrapped
    error_rate: np.ndarray
    dt: float
    gated: bool
    singular: bool
    x: np.ndarray
    origin: np.ndarray  # the point Ĝ's moments are taken about (3,)
    ill_conditioned: bool
    # K_d's rotational factor: (ℓ_c/ℓ_t)² under contacts (contact_damping_scale), else 1.
    rotational_damping: float = 1.0
    gram: GraspGram | None = None  # ĜĜᵀ in closed form (frame.grasp_gram), computed once per cycle
    attitude_base: np.ndarray | None = None  # R_0 (attitude_frame "grasp"); None: γ_a in the palm frame

    def palm_moment(self, u: np.ndarray) -> np.ndarray:
        """The palm-frame moment whose generalised force on γ_a is u (palm_moment)."""
        return palm_moment(self.x[3:], u, self.attitude_base)

    def palm_rotation(self, gamma: np.ndarray) -> np.ndarray:
        """R_pa of orientation coordinates γ (R_0 R(γ) under attitude_frame "grasp")."""
        rotation = rotation_xyz(gamma)
        return rotation if self.attitude_base is None else self.attitude_base @ rotation

    @property
    def J_t(self) -> np.ndarray:
        """Block-diagonal fingertip Jacobian of the used fingers (3n, 4n)."""
        n = self.columns.shape[0]
        out = np.zeros((3 * n, 4 * n))
        for i in range(n):
            out[3 * i : 3 * i + 3, 4 * i : 4 * i + 4] = self.columns[i].T
        return out

    @property
    def G(self) -> np.ndarray:
        """The grasp matrix Ĝ (6, 3n) about origin."""
        return grasp_matrix(self.frame.tips, self.origin)

    def grasp_forces(self, wrench: np.ndarray) -> np.ndarray:
        """Ĝᵀ(ĜĜᵀ)⁻¹ w (3n,): the least tip forces that apply the wrench w (closed form, frame.py)."""
        return grasp_solve_forces(self.frame.tips, self.origin, wrench, self.gram)


class TaskOutput(NamedTuple):
    """What a law asks of the tips in one cycle."""

    forces: np.ndarray  # tip forces (3n,) [N], applied through Ĵ_hᵀ
    wrench: np.ndarray  # the manipulation wrench (6,) it reports
    frozen: bool  # integrator held
    joint_torques: np.ndarray | None = None  # a joint-space term beside Ĵ_hᵀ f (4n,) [N m]


class VirtualFrameController:
    """Common part of both laws: modes, reference ramps, safety, compensators, saturation."""

    name = "base"

    def __init__(self, config: ControllerConfig | None = None, model: HandModel | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        self.model = model if model is not None else HandModel()
        self._fidx = tuple(FINGERS.index(f) for f in self.config.fingers)
        self._used_joints = np.array([j for f in self.config.fingers for j in FINGER_JOINTS[f]])
        unused = [j for f in FINGERS if f not in self.config.fingers for j in FINGER_JOINTS[f]]
        self._unused_joints = np.array(unused, dtype=int)
        self.mode = Mode.OFF
        self.tolerance = self.config.tolerance.copy()
        self.x_initial = np.zeros(6)
        self.goal = np.zeros(6)
        self._ramp: QuinticRamp | None = None
        self._pending_duration: float | None = None
        self._integral = np.zeros(6)
        self._time = 0.0  # controller clock: sum of valid sample intervals [s]
        self._t_last: float | None = None
        self.last_info: StepInfo | None = None  # the StepInfo of the latest answer()
        self._last_q: np.ndarray | None = None
        self._posture: np.ndarray | None = None  # null-space posture of the used joints [rad]
        self._last_x: np.ndarray | None = None
        self._last_rotation: np.ndarray | None = None  # R_pa (or the object frame's) of the last cycle, palm frame
        self._base: np.ndarray | None = None  # R_0 under attitude_frame "grasp"; None: the palm (identity)
        self._base_quaternion = PALM_QUATERNION
        self._last_singular = False
        self._last_saturated = False
        self._bound_for: ControllerConfig | None = None
        self._bound = np.full(6, np.inf)
        self._fidx_array = np.array(self._fidx)
        self._derived_for: ControllerConfig | None = None
        self._derived = _Derived.of(self.config, self._used_joints, self._unused_joints)
        self._pose = ObjectPoseEstimator(
            self.config.object_pose_timeout, self.config.pose_correction_time, self.config.pose_learn_rolling
        )
        self._contacts = ContactTracker()
        self.contacts_refused = 0
        self.last_contact_refusal = ""
        self._frame_key: tuple[str, str] | None = None  # (requested source, points used) of the last cycle
        self.reanchored = 0  # reference shifts on a change of the task frame's source
        self._gate_latched = False
        # crossing_reset, per axis: 0 waiting for |e| to leave the band, 1 out (a crossing resets), 2 done
        self._crossing = np.full(6, 2, dtype=np.int8)
        self._crossing_error = np.zeros(6)  # e of the last cycle, for the sign change
        self._crossing_pending = False  # an axis still waits for its crossing
        self.posture = ""  # name of the POSTURE target
        self._joint_ramp: QuinticRamp | None = None  # POSTURE's joint reference (16,)
        self._last_tau = np.zeros(NUM_JOINTS)  # the last command [N m]
        self._rate_limit = False  # a joint mode was entered or left and the torque has not caught up
        self._grasp: _GraspState | None = None

    # ----------------------------------------------------------------------------- sensing inputs
    @property
    def attitude_quaternion(self) -> np.ndarray:
        """R_0 as a quaternion (x, y, z, w), computed when R_0 is taken, not per cycle."""
        return self._base_quaternion

    def _set_base(self, rotation: np.ndarray) -> np.ndarray:
        self._base = _read_only(rotation)
        self._base_quaternion = _read_only(matrix_quaternion(self._base))
        return self._base

    @property
    def attitude_base(self) -> np.ndarray:
        """R_0 (3, 3), read-only: γ_a are the XYZ Euler angles of R_0ᵀ R_pa (identity under attitude_frame "palm")."""
        return PALM_BASE if self._base is None else self._base

    def palm_rotation(self, gamma: np.ndarray) -> np.ndarray:
        """R_pa (palm frame) of orientation coordinates γ of x, e.g. of the reference."""
        rotation = rotation_xyz(np.asarray(gamma, dtype=float))
        return rotation if self._base is None else self._base @ rotation

    @property
    def pose_estimator(self) -> ObjectPoseEstimator:
        """The object-pose input (counts of accepted and refused samples)."""
        return self._pose

    def offer_object_pose(self, stamp: float, position: np.ndarray, quaternion: np.ndarray) -> str:
        """A measured object pose (palm frame, measurement time); "" or why it was refused (nothing changes)."""
        return self._pose.offer(stamp, position, quaternion)

    def offer_contacts(self, stamp: float, points: np.ndarray, valid: np.ndarray) -> str:
        """Measured contact points (4, 3) in the fingertip frames; "" or why they were refused."""
        reason = check_contacts(stamp, points, valid)
        if reason:
            return self.refuse_contacts(reason)
        self._contacts.offer(
            float(stamp), np.asarray(points, dtype=float), np.asarray(valid, dtype=bool), self.config.contact_timeout
        )
        return ""

    def refuse_contacts(self, reason: str) -> str:
        """Count a contact measurement refused here or by the caller (e.g. an unknown finger)."""
        self.contacts_refused += 1
        self.last_contact_refusal = reason
        return reason

    def task_frame_change_allowed(self) -> bool:
        """task_frame may change in OFF and HOLD (re-anchored there), not while tracking."""
        return self.mode != Mode.TRACK

    def _contact_points(self, t: float) -> tuple[np.ndarray | None, bool]:
        """The used fingers' contact points in their fingertip frames once each was seen; whether all are fresh."""
        return self._contacts.points(t, list(self._fidx), self.config.contact_timeout)

    # ----------------------------------------------------------------------------- modes
    def set_mode(self, mode: int, reset_integrator: bool = False, posture: str = "") -> tuple[bool, str]:
        """Switch mode using the latest measurement; returns (success, message). Refusals change nothing.

        posture: the posture name for POSTURE (a key of config.postures).
        """
        try:
            mode = Mode(int(mode))
        except (TypeError, ValueError):
            return False, f"unknown mode {mode}; expected {MODE_NAMES}"
        previous = self.mode
        if mode == Mode.OFF:
            # No rate limit into OFF: a stop gives zero effort at once.
            self.mode = Mode.OFF
            self._ramp = None
            self._joint_ramp = None
            self._grasp = None
            self.posture = ""
            self._rate_limit = False
            self._integral[:] = 0.0
            return True, "OFF: zero effort"
        if mode in JOINT_MODES:
            return self._enter_joint_mode(mode, previous, posture)
        if self._last_x is None:
            return False, "no joint state received yet: cannot take the grasp"
        if self._last_singular:
            return False, "virtual frame orientation is singular (cos beta ~ 0): choose another grasp"
        x = self._last_x
        fresh = previous == Mode.OFF or previous in JOINT_MODES  # a new grasp: capture x(0)
        if previous in JOINT_MODES:
            self._rate_limit = True
            self._joint_ramp = None
            self._grasp = None
            self.posture = ""
        if mode == Mode.HOLD or fresh:
            assert self._last_q is not None
            self._posture = self._last_q[self._used_joints].copy()
        if fresh and self.config.attitude_frame == "grasp" and self._last_rotation is not None:
            # A new grasp: γ_a is measured from the frame as it is now, so x(0) has γ_a = 0.
            self._set_base(self._last_rotation)
            x = np.concatenate([x[:3], euler_xyz(self._base.T @ self._last_rotation)])
            self._last_x = x
        if fresh:
            self._pose.reset()  # a new grasp: the object frame is tied to the hand afresh
            self.x_initial = x.copy()
            self.goal = x.copy()
            self._ramp = QuinticRamp(self._time, 0.0, x, x)
            self._integral[:] = 0.0
        if mode == Mode.HOLD:
            self.goal = x.copy()
            self._ramp = QuinticRamp(self._time, 0.0, x, x)
            # The integral carries (m - m̂)·g and friction: kept from TRACK unless asked to reset.
            reset = reset_integrator or fresh
            if reset:
                self._integral[:] = 0.0
            self._pending_duration = None
            self.mode = Mode.HOLD
            return True, f"HOLD: reference := current virtual frame, integrator {'reset' if reset else 'kept'}"
        if reset_integrator:
            self._integral[:] = 0.0
        if previous != Mode.TRACK:
            duration = self._pending_duration if self._pending_duration is not None else self.config.ramp_duration
            self._start_ramp(duration)
            self._pending_duration = None
        self.mode = Mode.TRACK
        captured = " (x(0) captured)" if fresh else ""
        return True, f"TRACK{captured}: following the reference goal"

    def _enter_joint_mode(self, mode: Mode, previous: Mode, posture: str) -> tuple[bool, str]:
        """POSTURE (to a named posture) or GRAVITY; the torque then changes at most mode_torque_rate."""
        if mode == Mode.GRASP:
            if self._last_q is None:
                return False, "no joint state received yet: cannot close the fingers"
            if self.config.grasp_open_posture not in self.config.postures:
                return False, f"GRASP needs the posture {self.config.grasp_open_posture!r} to open to on a timeout"
            tips = self.model.fingertip_positions(self._last_q)[list(self._fidx)]
            self._grasp = _GraspState(self._time, tips.copy(), tips.mean(axis=0))
            self._joint_ramp = None
            self.posture = ""
            message = (
                f"GRASP: closing {', '.join(self.config.fingers)} toward their centroid at "
                f"{self.config.grasp_speed} m/s (timeout {self.config.grasp_timeout} s)"
            )
        elif mode == Mode.POSTURE:
            if posture not in self.config.postures:
                known = ", ".join(sorted(self.config.postures)) or "none"
                what = f"unknown posture {posture!r}" if posture else "POSTURE needs a posture name"
                return False, f"{what}; known: {known}"
            if self._last_q is None:
                return False, "no joint state received yet: cannot start a posture ramp"
            goal = self.config.postures[posture]
            if previous == Mode.POSTURE and self._joint_ramp is not None:
                q0, v0, a0 = self._joint_ramp.evaluate(self._time)  # re-planned mid-way: r, ṙ, r̈ continuous
            else:
                q0, v0, a0 = self._last_q.copy(), np.zeros(NUM_JOINTS), np.zeros(NUM_JOINTS)
            # A rest-to-rest quintic peaks at 1.875 h / T: T from the joint with the longest way.
            duration = 1.875 * float(np.max(np.abs(goal - q0))) / self.config.posture_speed
            if np.any(v0):
                duration = max(duration, 0.1)
            self._joint_ramp = QuinticRamp(self._time, duration, q0, goal, v0=v0, a0=a0)
            self.posture = posture
            message = f"POSTURE {posture!r}: joint ramp of {duration:.2f} s"
        else:
            self._joint_ramp = None
            self.posture = ""
            message = "GRAVITY: hand gravity compensation only, the fingers float"
        if mode != Mode.GRASP:
            self._grasp = None
        if previous != mode:
            self._rate_limit = True
        self.mode = mode
        self._ramp = None  # the virtual-frame reference is taken afresh on HOLD or TRACK
        self._integral[:] = 0.0
        self._pending_duration = None
        return True, message

    def _reanchor(self, delta: np.ndarray) -> None:
        """X jumped by delta (its source changed): move x(0), the goal and the ramp with it, so e does not jump."""
        delta = delta.copy()
        delta[3:] = wrap_angle(delta[3:])
        self.reanchored += 1
        if self.mode == Mode.OFF or self._ramp is None:
            return
        self.x_initial = self.x_initial + delta
        self.goal = self.goal + delta
        self._ramp = self._ramp.shifted(delta)

    def reset(self) -> None:
        """Back to OFF and forget x(0), the clock and the last measurement (e.g. after a scenario reset)."""
        self.__init__(self.config, self.model)  # type: ignore[misc]

    # ----------------------------------------------------------------------------- reference
    def set_reference(
        self,
        frame: int,
        translation: np.ndarray,
        rotation: np.ndarray,
        tolerance: np.ndarray | None = None,
        duration: float | None = None,
    ) -> ReferenceResult:
        """Validate and take a new reference goal; a refused request changes nothing."""

        def refuse(message: str) -> ReferenceResult:
            return ReferenceResult(False, message, self.goal.copy(), self.tolerance.copy())

        try:
            delta = np.concatenate([_vec(translation, 3, "translation"), _vec(rotation, 3, "rotation")])
            tol = None if tolerance is None else _vec(tolerance, 6, "tolerance")
            frame = Frame(int(frame))
        except ValueError as exc:
            return refuse(f"refused: {exc}")
        if duration is not None and not np.isfinite(duration):
            return refuse("refused: duration is NaN or inf")
        given = np.concatenate([delta, tol if tol is not None else np.zeros(6)])
        tiny = given[(given != 0.0) & (np.abs(given) < MIN_MEANINGFUL_VALUE)]
        if tiny.size:
            # Jazzy's messages do not check array lengths unless ROS_PYTHON_CHECK_FIELDS=1: a short
            # array reaches the server padded with whatever memory followed it.
            return refuse(
                f"refused: {tiny[0]:.3g} is no meaningful translation, rotation or tolerance (|v| < "
                f"{MIN_MEANINGFUL_VALUE:g}): is an element missing from the request? (ROS_PYTHON_CHECK_FIELDS=1 "
                "makes a Python client check array lengths)"
            )
        if tol is not None and (
            np.any(tol[:3] > self.config.max_translation) or np.any(tol[3:] > self.config.max_rotation)
        ):
            return refuse(
                f"refused: tolerance {tol.tolist()} exceeds max_translation {self.config.max_translation} m "
                f"or max_rotation {self.config.max_rotation} rad"
            )
        if self.mode == Mode.OFF or self.mode in JOINT_MODES:
            return refuse(
                f"refused: controller is {self.mode.name}; switch to HOLD or TRACK first (that captures x(0))"
            )
        if frame == Frame.INITIAL:
            goal = self.x_initial + delta
        elif frame == Frame.CURRENT:
            goal = self.goal + delta
        else:
            goal = delta.copy()
            if self._base is not None:  # the request's rotation is the palm frame's XYZ Euler angles
                goal[3:] = euler_xyz(self._base.T @ rotation_xyz(delta[3:]))
        # A relative rotation is checked as given, before wrapping: 6.0 (a typo of 0.6) is no -0.28.
        if frame == Frame.ABSOLUTE:
            turn = np.abs(wrap_angle(goal[3:] - self.x_initial[3:]))
        else:
            base = self.x_initial if frame == Frame.INITIAL else self.goal
            turn = np.abs(wrap_angle(base[3:] - self.x_initial[3:]) + delta[3:])
        goal[3:] = wrap_angle(goal[3:])
        offset = np.linalg.norm(goal[:3] - self.x_initial[:3])
        if offset > self.config.max_translation:
            return refuse(
                f"refused: translation {offset:.4f} m from x(0) exceeds max_translation {self.config.max_translation} m"
            )
        if np.any(turn > self.config.max_rotation):
            return refuse(
                f"refused: rotation {np.max(turn):.3f} rad from x(0) exceeds max_rotation "
                f"{self.config.max_rotation} rad"
            )
        if abs(goal[4]) > self.config.max_abs_beta:
            return refuse(f"refused: beta {goal[4]:.3f} rad is too close to the Euler singularity at ±π/2")
        if tol is not None and np.any(tol < 0.0):
            return refuse("refused: tolerances must be >= 0")
        if duration is None or duration <= 0.0:
            duration = self.config.ramp_duration
        if duration > self.config.max_ramp_duration:
            return refuse(f"refused: duration {duration} s exceeds max_ramp_duration {self.config.max_ramp_duration} s")
        warning = ""
        if self.config.check_reach and self._last_q is not None and self._last_x is not None:
            reach = check_motion(
                self.model,
                self._last_q,
                self.config.fingers[:3],
                self._last_x,
                goal,
                margin=self.config.reach_margin,
                rotation_of=self.palm_rotation,
            )
            if not reach.reachable and not self.config.allow_unreachable:
                return refuse(f"refused: not reachable from this grasp: {reach.reason}")
            if not reach.reachable:
                warning = f" WARNING: not reachable from this grasp ({reach.reason}), accepted (allow_unreachable)"
        if tol is not None and np.any(tol > 0.0):
            self.tolerance = tol
        self.goal = goal
        if self.mode == Mode.TRACK:
            self._start_ramp(duration)
            note = f"ramp of {duration:.3f} s started"
        else:
            self._pending_duration = duration
            note = f"stored; a ramp of {duration:.3f} s starts on entering TRACK"
        return ReferenceResult(True, f"accepted: {note}{warning}", self.goal.copy(), self.tolerance.copy())

    def _start_ramp(self, duration: float) -> None:
        if self._ramp is None:
            raise RuntimeError("no reference state yet")
        r, rdot, rddot = self._ramp.evaluate(self._time)
        goal = self.goal.copy()
        goal[3:] = r[3:] + wrap_angle(goal[3:] - r[3:])  # shortest way round from the current reference
        if np.array_equal(goal, r) and not np.any(rdot) and not np.any(rddot):
            duration = 0.0  # already there and at rest: nothing to ramp
        self._ramp = QuinticRamp(self._time, duration, r, goal, v0=rdot, a0=rddot)
        if self.config.crossing_reset.any():
            self._crossing[:] = np.where(self.config.crossing_reset > 0.0, 0, 2)
            self._crossing_error = np.zeros(6)
            self._crossing_pending = True

    # ----------------------------------------------------------------------------- step
    def answer(self, reading: JointReading) -> np.ndarray:
        """The law as a ``hand.close_loop`` policy: step on a Hand's reading; its StepInfo is kept in last_info."""
        effort, self.last_info = self.step(reading.stamp, reading.position, reading.velocity)
        return effort

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, StepInfo]:
        """One control cycle at measurement time t [s]; returns saturated torques (16,) [N m] and info.

        Raises ValueError (and changes nothing) on non-finite or wrongly shaped input.
        """
        t = float(t)
        if not np.isfinite(t):
            raise ValueError("t is NaN or inf")
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        if q.shape != (NUM_JOINTS,) or qdot.shape != (NUM_JOINTS,):
            raise ValueError(f"q and qdot must have shape ({NUM_JOINTS},), got {q.shape} and {qdot.shape}")
        # A finite sum has finite terms: only a non-finite one needs the element-wise look.
        if not math.isfinite(float(q.sum()) + float(qdot.sum())) and not (
            np.all(np.isfinite(q)) and np.all(np.isfinite(qdot))
        ):
            raise ValueError("q or qdot contains NaN or inf")
        if self._derived_for is not self.config:
            self._derived = _Derived.of(self.config, self._used_joints, self._unused_joints)
            self._derived_for = self.config
        derived = self._derived
        kin = self.model.forward(q)
        dt = 0.0 if self._t_last is None else t - self._t_last
        if dt < 0.0 or dt > self.config.max_dt:
            dt = 0.0  # a gap or a clock jump: do not integrate across it
        self._t_last = t
        self._time += dt
        requested = self.config.task_frame
        n = len(self._fidx)
        contact_points, contacts_fresh = (
            self._contact_points(t) if requested == TaskFrameSource.CONTACTS.value else (None, False)
        )
        f = self._fidx_array
        if contact_points is None:
            tips = kin.tip_points[f]
        else:  # p_c in place of p_t in the frame, Ĝ and Ĵ_h (the paper's tactile extension)
            tips = kin.tip_frames[f] + np.einsum("nab,nb->na", kin.tip_rotations[f], contact_points)
        # Ĵ_iᵀ of each used finger (n, 4, 3): row j = a_j × (p - o_j); Ĵ_h is their block diagonal,
        # applied finger by finger (a batched product) rather than as a (3n, 4n) matrix.
        if self.model.compiled:
            columns = compiled.columns(kin.joint_axes, kin.joint_origins, f, tips)
        else:
            columns = cross(kin.joint_axes[f], tips[:, None, :] - kin.joint_origins[f])
        frame = compute_frame(tips)
        qdot_used = qdot[self._used_joints]
        x = frame.x
        origin = frame.centroid  # the point Ĝ's moments are taken about
        # Stale contacts are held where they were last seen: x moves with the fingertips only.
        source = TaskFrameSource.CONTACTS.value if contacts_fresh else TaskFrameSource.FINGERTIPS.value
        estimate = None
        if requested == TaskFrameSource.OBJECT_POSE.value:
            self._pose.timeout = self.config.object_pose_timeout
            self._pose.correction_time = self.config.pose_correction_time
            self._pose.learn_rolling = self.config.pose_learn_rolling
            estimate = self._pose.update(t, frame.centroid, frame.rotation, dt)
        rotation = frame.rotation
        if estimate is not None:
            x, origin, rotation = estimate.x, estimate.position, estimate.rotation
            source = TaskFrameSource.OBJECT_POSE.value if estimate.fresh else TaskFrameSource.FINGERTIPS.value
        base = self._base
        if base is None and self.config.attitude_frame == "grasp":
            base = self._set_base(rotation)  # until x(0) is taken: the first frame seen
        if base is not None:
            x = np.concatenate([x[:3], euler_xyz(base.T @ rotation)])
        singular = math.cos(float(x[4])) < self.config.min_cos_beta
        if singular:
            x_dot = np.zeros(6)
        else:
            tip_velocities = np.matmul(qdot_used.reshape(n, 1, 4), columns).reshape(n, 3)
            if estimate is None and base is None:
                x_dot = frame.velocity(tip_velocities)
            elif estimate is None:
                omega = frame.angular_velocity(tip_velocities)
                x_dot = np.concatenate([tip_velocities.mean(axis=0), s_solve(x[3:], base.T @ omega)])
            else:  # the tracked frame moves with the fingertip frame, turning (1 + b) times as fast
                omega = frame.angular_velocity(tip_velocities)
                linear = tip_velocities.mean(axis=0) + cross(omega, origin - frame.centroid)
                ratio = max(1.0 + estimate.rolling, MIN_RATE_RATIO)  # K_d damps the fingers whatever b is
                omega = ratio * omega if base is None else base.T @ (ratio * omega)
                x_dot = np.concatenate([linear, s_solve(x[3:], omega)])
        # The object frame starts on the fingertip frame and falls back onto it continuously: only a
        # change of the requested source or of the points used makes x jump.
        key = (requested, "contacts" if contact_points is not None else "tips")
        if self._frame_key is not None and key != self._frame_key and self._last_x is not None:
            self._reanchor(x - self._last_x)
        self._frame_key = key
        self._last_q, self._last_x, self._last_singular = q, x, singular
        self._last_rotation = rotation
        zero6 = np.zeros(6)
        if self.mode in JOINT_MODES:
            return self._joint_step(kin, q, qdot, dt, frame=frame, x=x, x_dot=x_dot, source=source)
        if self.mode == Mode.OFF or self._ramp is None:
            self._last_tau = np.zeros(NUM_JOINTS)
            info = StepInfo(
                Mode.OFF, x, x_dot, self.x_initial.copy(), zero6, self.goal.copy(), zero6, zero6, zero6,
                self._integral.copy(), self.tolerance.copy(), np.zeros(6, bool), False, True, False, 0, singular,
                np.zeros(NUM_JOINTS), dt, task_frame=source, tips=frame.tips, tip_forces=np.zeros_like(frame.tips),
                attitude_base=self.attitude_base,
            )  # fmt: skip
            self._last_saturated = False
            return np.zeros(NUM_JOINTS), info
        r, rdot, _ = self._ramp.evaluate(self._time)
        error = x - r
        error[3:] = wrap_angles3(error[3:])
        error_rate = x_dot - rdot
        # Per axis: a tolerance of 0 means "no band on this axis" (the paper gives bands on r_z and
        # r_ψ only), so it neither blocks nor triggers the gating; at least one band is needed.
        banded = self.tolerance > 0.0
        if banded.any():
            size = np.abs(error)
            in_tol = ~banded | (size <= self.tolerance)
            all_in = bool(in_tol.all())
        else:  # no band: every axis counts as in, and nothing gates
            in_tol, all_in = np.ones(6, dtype=bool), False
        if self._crossing_pending:
            self._reset_on_crossing(error)
        # Hysteresis (ours; fraction 1 = the paper): the gate closes once every banded axis is within
        # gating_fraction of its band and opens again only when one leaves the band itself, so a
        # noisy measurement of x (object_pose) does not leave the object resting on the band's edge.
        gated = False
        if self.config.tolerance_gating and all_in and self._ramp.done(self._time):
            deep = bool(np.all(~banded | (size <= self.config.gating_fraction * self.tolerance)))
            gated = deep or self._gate_latched
        self._gate_latched = gated
        rotational_damping = 1.0
        if contact_points is not None and self.config.contact_damping_scale:
            rotational_damping = _spread_ratio(frame.tips, kin.tip_points[f]) ** 2
        # cond(ĜĜᵀ) in closed form (frame.grasp_gram_eigenvalues): no Ĝ, and no eigvalsh about the centroid.
        gram = grasp_gram(frame.tips, origin)
        low, high = grasp_gram_eigenvalues(frame.tips, origin, gram)
        ill = bool(low <= 0.0 or high / low > self.config.max_grasp_condition)
        task = self._task_torques(
            TaskCycle(
                frame=frame, columns=columns, qdot_used=qdot_used, r=r, error=error, error_rate=error_rate,
                dt=dt, gated=gated, singular=singular, x=x, origin=origin, ill_conditioned=ill,
                rotational_damping=rotational_damping, gram=gram, attitude_base=self._base,
            )
        )  # fmt: skip
        wrench, frozen = task.wrench, task.frozen
        task_tau = np.matmul(columns, task.forces.reshape(n, 3, 1)).reshape(4 * n)  # Ĵ_hᵀ f, finger by finger
        if task.joint_torques is not None:
            task_tau = task_tau + task.joint_torques
        if self._posture is not None and (
            self.config.null_space_stiffness > 0.0 or self.config.null_space_damping > 0.0
        ):
            task_tau = task_tau + self._null_space_torques(columns, q[self._used_joints], qdot_used)
        tau = np.zeros(NUM_JOINTS)
        tau[self._used_joints] = task_tau
        if self.config.hand_gravity_compensation:
            tau += self.model.gravity_torques_from(kin, self.config.gravity)
        if self._unused_joints.size:
            # On all 16 joints with the used joints' gains zero: the same sums (x + 0 = x), fewer operations.
            tau += derived.park_kp * (derived.park_position - q) - derived.park_kd * qdot
        dither = self.config.dither_enabled and not gated
        if requested == TaskFrameSource.OBJECT_POSE.value and not self.config.pose_dither:
            dither = False  # also through a fallback to the fingertips: no torque step on a stale stream
        if dither:
            phase = math.sin(2.0 * np.pi * self.config.dither_frequency * self._time)
            tau += derived.dither_amplitude * phase + derived.dither_offset  # zero off the used joints
        limit = self.config.torque_limit
        fault = ""
        if not math.isfinite(float(tau.sum())) and not np.all(np.isfinite(tau)):
            # A numerical failure must never reach the motors: command zero and drop the integral.
            fault = "non-finite torque computed: zero effort commanded, integrator reset"
            tau = np.zeros(NUM_JOINTS)
            self._integral[:] = 0.0
        clipped = np.minimum(np.maximum(tau, derived.negative_limit), limit)  # np.clip, without its overhead
        saturated = int(np.count_nonzero(clipped != tau))  # |τ| > limit
        self._last_saturated = saturated > 0
        clipped, limited = self._limit_rate(clipped, dt, bool(fault))
        reference = r.copy()
        reference[3:] = wrap_angles3(reference[3:])
        info = StepInfo(
            self.mode, x, x_dot, self.x_initial.copy(), reference, self.goal.copy(), error, error_rate, wrench,
            self._integral.copy(), self.tolerance.copy(), in_tol, all_in, frozen, dither, saturated, singular, tau, dt,
            fault, source, ill, frame.tips, task.forces.reshape(-1, 3), rate_limited=limited,
            attitude_base=self.attitude_base,
        )  # fmt: skip
        return clipped, info

    def _joint_step(
        self, kin: HandKinematics, q: np.ndarray, qdot: np.ndarray, dt: float, *, frame: VirtualFrame,
        x: np.ndarray, x_dot: np.ndarray, source: str,
    ) -> tuple[np.ndarray, StepInfo]:  # fmt: skip
        """POSTURE: τ = K_p (q_r - q) + K_d (q̇_r - q̇) + τ̂_g(q) on all 16 joints; GRAVITY: τ̂_g(q) alone."""
        # Gravity compensation is what these modes are for: applied whatever hand_gravity_compensation says.
        tau = self.model.gravity_torques_from(kin, self.config.gravity)
        if self.mode == Mode.POSTURE and self._joint_ramp is not None:
            r, rdot, _ = self._joint_ramp.evaluate(self._time)
            tau = tau + self.config.posture_kp * (r - q) + self.config.posture_kd * (rdot - qdot)
        forces = np.zeros_like(frame.tips)
        event = ""
        if self.mode == Mode.GRASP and self._grasp is not None:
            grasp_tau, forces, event = self._grasp_torques(kin, qdot, dt)
            tau = tau + grasp_tau
        fault = ""
        if not np.all(np.isfinite(tau)):
            fault = "non-finite torque computed: zero effort commanded"
            tau = np.zeros(NUM_JOINTS)
        limit = self.config.torque_limit
        clipped = np.clip(tau, -limit, limit)
        saturated = int(np.count_nonzero(np.abs(tau) > limit))
        self._last_saturated = saturated > 0
        clipped, limited = self._limit_rate(clipped, dt, bool(fault))
        zero6 = np.zeros(6)
        info = StepInfo(
            self.mode, x, x_dot, self.x_initial.copy(), zero6, self.goal.copy(), zero6, zero6, zero6,
            self._integral.copy(), self.tolerance.copy(), np.zeros(6, bool), False, True, False, saturated,
            self._last_singular, tau, dt, fault, source, tips=frame.tips, tip_forces=forces,
            posture=self.posture, rate_limited=limited, event=event, attitude_base=self.attitude_base,
        )  # fmt: skip
        if event.endswith("HOLD"):
            ok, message = self.set_mode(Mode.HOLD, reset_integrator=True)
            info.event = event if ok else f"{event} refused: {message}"
        elif event:
            ok, message = self._enter_joint_mode(Mode.POSTURE, Mode.GRASP, self.config.grasp_open_posture)
            info.event = f"{event} ({message})"
        return clipped, info

    def _grasp_torques(self, kin: HandKinematics, qdot: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, str]:
        """GRASP's joint torques (gravity aside), its tip forces (n, 3) and the outcome when one is reached."""
        g, c = self._grasp, self.config
        assert g is not None
        f = list(self._fidx)
        tips = kin.tip_points[f]
        jac = kin.tip_jacobians()[f]  # (n, 3, 4)
        u = self._used_joints
        velocities = np.einsum("nij,nj->ni", jac, qdot[u].reshape(-1, 4))
        # The closing points move from the tips' start toward the start centroid at grasp_speed and stop there.
        way = g.centroid - g.start
        length = np.linalg.norm(way, axis=1, keepdims=True)
        travelled = np.minimum(c.grasp_speed * (self._time - g.since), length)
        targets = g.start + way * np.divide(travelled, length, out=np.zeros_like(length), where=length > 0.0)
        pull = c.grasp_stiffness * (targets - tips)
        # Capped at the paper's squeeze k_f |p_a - p_t|, so HOLD takes over the force the grasp made.
        centroid = tips.mean(axis=0)
        cap = c.internal_force_gain * np.linalg.norm(centroid - tips, axis=1)
        size = np.linalg.norm(pull, axis=1)
        scale = np.minimum(1.0, np.divide(cap, size, out=np.ones_like(size), where=size > 0.0))
        forces = pull * scale[:, None] - c.grasp_damping * velocities
        tau = np.zeros(NUM_JOINTS)
        finger_tau = np.einsum("nij,ni->nj", jac, forces)
        tau[u] = finger_tau.reshape(-1)
        tau[u] -= c.posture_kd[u] * qdot[u]  # also damps each finger's redundant joint
        if self._unused_joints.size:
            j = self._unused_joints
            tau[j] += c.park_kp[j] * (c.park_position[j] - kin.q[j]) - c.park_kd[j] * qdot[j]
        # Contact from joint measurements alone: every tip stopped while its pull is saturated (the
        # closing point went on past it), for grasp_contact_time.
        stopped = bool(np.all(np.linalg.norm(velocities, axis=1) < c.grasp_stop_speed) and np.all(scale < 1.0))
        pressing = bool(np.all(np.linalg.norm(finger_tau, axis=1) >= c.grasp_min_torque))
        g.stopped_for = g.stopped_for + dt if stopped and pressing else 0.0
        elapsed = self._time - g.since
        spread = float(np.sqrt(np.mean(np.sum((tips - centroid) ** 2, axis=1))))
        event = ""
        if g.stopped_for >= c.grasp_contact_time and spread >= c.grasp_min_spread:
            squeeze = ", ".join(f"{v:.2f}" for v in np.linalg.norm(forces, axis=1))
            event = f"GRASP: contact after {elapsed:.2f} s, squeeze {squeeze} N, tip spread {1e3 * spread:.1f} mm: HOLD"
        elif g.stopped_for >= c.grasp_contact_time or (spread < c.grasp_min_spread and np.all(travelled >= length)):
            event = f"GRASP: the tips closed on nothing (spread {1e3 * spread:.1f} mm): opening"
        elif elapsed >= c.grasp_timeout:
            event = f"GRASP: no contact within {c.grasp_timeout} s: opening"
        return tau, forces, event

    def _limit_rate(self, tau: np.ndarray, dt: float, fault: bool) -> tuple[np.ndarray, bool]:
        """After a change into or out of a joint mode: each torque moves at most mode_torque_rate·dt per cycle.

        Off again once the law's command is within one cycle's step of the output, so outside such
        transitions the command passes unchanged (bit for bit). A fault's zero effort is never delayed.
        """
        limited = False
        if fault:
            self._rate_limit = False
        elif self._rate_limit:
            step = self.config.mode_torque_rate * dt
            delta = tau - self._last_tau
            if np.all(np.abs(delta) <= step):
                self._rate_limit = False
            else:
                tau = self._last_tau + np.clip(delta, -step, step)
                limited = True
        self._last_tau = tau.copy()
        return tau, limited

    def _reset_on_crossing(self, error: np.ndarray) -> None:
        """crossing_reset: drop part of ∫e on an axis whose error changed sign while ∫e pushes past the goal."""
        banded = self.tolerance > 0.0
        waiting = self._crossing < 2
        self._crossing[(self._crossing == 0) & banded & (np.abs(error) > self.tolerance)] = 1
        out = self._crossing == 1
        # After the crossing -K_i ∫e has e's sign: it drives the error on, away from the goal.
        crossed = out & (self._crossing_error * error < 0.0) & (self._integral * error < 0.0)
        if crossed.any():
            self._integral[crossed] *= 1.0 - self.config.crossing_reset[crossed]
            self._crossing[crossed] = 2
        self._crossing[waiting & ~banded] = 2
        self._crossing_error = error.copy()
        self._crossing_pending = bool((self._crossing < 2).any())

    def _null_space_torques(self, columns: np.ndarray, q_used: np.ndarray, qdot_used: np.ndarray) -> np.ndarray:
        """Σ_i (I - Ĵ_iᵀ (Ĵ_i Ĵ_iᵀ)⁻¹ Ĵ_i)(K_n (q_i* - q_i) - D_n q̇_i): no tip force, only posture."""
        assert self._posture is not None
        wanted = (
            self.config.null_space_stiffness * (self._posture - q_used) - self.config.null_space_damping * qdot_used
        )
        out = np.empty_like(wanted)
        for i in range(len(self._fidx)):
            cols = slice(4 * i, 4 * i + 4)
            J = columns[i].T
            w = wanted[cols]
            # lstsq: a finger at a kinematic singularity (rank-deficient Ĵ) still gets a projector.
            out[cols] = w - J.T @ np.linalg.lstsq(J @ J.T, J @ w, rcond=1e-12)[0]
        return out

    def _task_torques(self, c: TaskCycle) -> TaskOutput:
        """The tip forces, the manipulation wrench and whether the integrator was held."""
        raise NotImplementedError


class ProposedController(VirtualFrameController):
    """Shaw-Cortez et al.: u = Ĵ_hᵀ((PᵀĜ)† u_m + u_f) - Ĵ_hᵀĜ† ŵ_e, u_m = -K_p e - K_i ∫e - K_d ė."""

    name = "proposed"

    def _task_torques(self, c: TaskCycle) -> TaskOutput:
        g = self.config.gains
        frozen = self._integrate(c.error, c.dt, c.gated or c.singular or c.ill_conditioned)
        kd = g.kd if c.rotational_damping == 1.0 else g.kd * np.repeat([1.0, c.rotational_damping], 3)
        u_m = -g.kp * c.error - g.ki * self._integral - kd * c.error_rate
        if c.singular:
            u_m = np.zeros(6)
        # Wrench wanted on the virtual frame: (PᵀĜ)† u_m = Ĝ† P⁻ᵀ u_m (Ĝ has full row rank, P is
        # invertible away from cos β = 0), so P⁻ᵀ u_m and the weight feed-forward share one Ĝ†.
        wrench = np.zeros(6)
        if not c.singular:
            wrench[:3] = u_m[:3]
            wrench[3:] = c.palm_moment(u_m[3:])
        if self.config.nominal_object_mass > 0.0:
            # ŵ_e = m̂_o g is the weight on the object; the fingers must apply -ŵ_e (push against it).
            wrench[:3] -= self.config.nominal_object_mass * self.config.gravity
        k_f = self.config.internal_force_gain
        if c.ill_conditioned:  # Ĝ† would blow a fixed wrench up into huge tip forces: squeeze only
            return TaskOutput(internal_force(c.frame.tips, c.frame.centroid, k_f), np.zeros(6), True)
        manipulation = c.grasp_forces(wrench)
        if self.config.squeeze_friction > 0.0:
            k_f *= squeeze_factor(c.frame.tips, c.frame.centroid, manipulation, k_f, self.config.squeeze_friction)
        forces = internal_force(c.frame.tips, c.frame.centroid, k_f) + manipulation
        return TaskOutput(forces, u_m, frozen)

    def _integrate(self, error: np.ndarray, dt: float, hold: bool) -> bool:
        """Advance ∫e dt with clamping anti-windup; returns whether the integrator was held anywhere."""
        if hold or dt <= 0.0:
            return hold
        new = self._integral + error * dt
        blocked = False
        if self.config.freeze_integrator_on_saturation and self._last_saturated:
            grow = np.abs(new) > np.abs(self._integral)  # only let it unwind while saturated
            blocked = bool(grow.any())
            new[grow] = self._integral[grow]
        bound = self._integral_bound()
        clamped = bool((np.abs(new) > bound).any())
        self._integral = np.minimum(np.maximum(new, -bound), bound) if clamped else new  # np.clip(new, -b, b)
        return blocked or clamped

    def _integral_bound(self) -> np.ndarray:
        """|∫e| bound per axis from |K_i ∫e| <= integral_limit (inf where K_i = 0); cached per config."""
        if self._bound_for is not self.config:
            ki = self.config.gains.ki
            safe = np.where(ki > 0.0, ki, 1.0)
            self._bound = np.where(ki > 0.0, self.config.integral_limit / safe, np.inf)
            self._bound_for = self.config
        return self._bound


class ConventionalController(VirtualFrameController):
    """Tahara, Arimoto, Yoshida (ICRA 2010): virtual-frame PD, no integral, no weight compensation.

    τ_i = k_f Ĵ_iᵀ(p_a - p_ti) - (K_p/n) Ĵ_iᵀ(p_a - p_a^d) + K_o Ĵ_iᵀ Σ_l (∂ρ_l/∂p_ti)ᵀ ρ_l^d - C q̇_i.
    Gains matched to the proposed law: K_p = its translational K_p; K_o = mean rotational K_p / 2
    (the attitude spring's moment is ≈ 2 K_o θ for a small rotation θ); the damping is the proposed
    law's own derivative action -K_d ė through Ĝ† P⁻ᵀ (a joint damping C q̇ instead when
    joint_damping is set: a scalar C cannot match K_d on all six axes, and one matched on the
    translation gave 500–10,000x less rotational damping than the proposed law's at the demo grasps).
    """

    name = "conventional"

    def __init__(self, config: ControllerConfig | None = None, model: HandModel | None = None) -> None:
        super().__init__(config, model)
        if self.config.task_frame == TaskFrameSource.OBJECT_POSE.value:
            raise ValueError(
                "the conventional law's attitude spring acts on the tip points: object_pose needs proposed"
            )

    @property
    def attitude_gain(self) -> float:
        """K_o [N m]."""
        if self.config.attitude_gain is not None:
            return float(self.config.attitude_gain)
        kp = self.config.gains.kp[3:].tolist()
        return (kp[0] + kp[1] + kp[2]) / 3.0 / 2.0

    @property
    def joint_damping(self) -> float | None:
        """C [N m s/rad] on the used joints, or None: the damping is the proposed law's -K_d ė (matched)."""
        return None if self.config.joint_damping is None else float(self.config.joint_damping)

    def _task_torques(self, c: TaskCycle) -> TaskOutput:
        n = c.frame.tips.shape[0]
        kp = self.config.gains.kp[:3]
        position_force = -kp * (c.frame.centroid - c.r[:3])  # net force of the n position springs
        desired = c.palm_rotation(c.r[3:])
        k_o = self.attitude_gain
        attitude = k_o * c.frame.columns_vjp(desired)  # K_o Σ_l (∂ρ_l/∂p_t)ᵀ ρ_l^d
        # u_f plus each tip's share of the position springs, added per tip (no tiled copy of f/n).
        squeeze = internal_force(c.frame.tips, c.frame.centroid, self.config.internal_force_gain).reshape(n, 3)
        forces = (squeeze + position_force / n).reshape(-1) + attitude
        moment = k_o * attitude_moment(c.frame.rotation, desired)
        if self.config.joint_damping is not None:
            return TaskOutput(
                forces, np.concatenate([position_force, moment]), True, -self.config.joint_damping * c.qdot_used
            )
        # Matched damping: the proposed law's derivative action, -K_d ė mapped through the same Ĝ†
        # and P⁻ᵀ, so the comparison differs in the integral and the springs, not in the damping.
        if not (c.singular or c.ill_conditioned):
            kd = self.config.gains.kd * np.repeat([1.0, c.rotational_damping], 3)
            damping = np.concatenate([-kd[:3] * c.error_rate[:3], c.palm_moment(-kd[3:] * c.error_rate[3:])])
            forces = forces + c.grasp_forces(damping)
        return TaskOutput(forces, np.concatenate([position_force, moment]), True)


@dataclass(frozen=True)
class _Derived:
    """Per-config arrays of the step on all 16 joints (zero where a term does not act): cached per config."""

    park_kp: np.ndarray  # park gains and position on the unused joints, 0 on the used ones
    park_kd: np.ndarray
    park_position: np.ndarray
    dither_amplitude: np.ndarray  # the dither on the used joints, 0 on the others
    dither_offset: np.ndarray
    negative_limit: np.ndarray  # -torque_limit

    @classmethod
    def of(cls, config: ControllerConfig, used: np.ndarray, unused: np.ndarray) -> _Derived:
        """The arrays of config for the used and unused joints."""

        def only(values: np.ndarray, joints: np.ndarray) -> np.ndarray:
            out = np.zeros(NUM_JOINTS)
            out[joints] = values[joints]
            return out

        return cls(
            only(config.park_kp, unused), only(config.park_kd, unused), only(config.park_position, unused),
            only(config.dither_amplitude, used), only(config.dither_offset, used), -config.torque_limit,
        )  # fmt: skip


@dataclass
class _GraspState:
    """Where a GRASP started: its time, the tips and their centroid; how long every tip has been stopped."""

    since: float
    start: np.ndarray  # (n, 3)
    centroid: np.ndarray  # (3,)
    stopped_for: float = 0.0


def _spread_ratio(points: np.ndarray, reference: np.ndarray) -> float:
    """RMS distance of points from their centroid over the same for reference points (both (n, 3))."""
    spread = float(np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=1))))
    base = float(np.sqrt(np.mean(np.sum((reference - reference.mean(axis=0)) ** 2, axis=1))))
    return spread / base if base > 0.0 else 1.0


CONTROLLERS: dict[str, type[VirtualFrameController]] = {
    "proposed": ProposedController,
    "conventional": ConventionalController,
}


def make_controller(
    kind: str, config: ControllerConfig | None = None, model: HandModel | None = None
) -> VirtualFrameController:
    """A controller by name: "proposed" or "conventional"."""
    try:
        cls = CONTROLLERS[kind]
    except KeyError:
        raise ValueError(f"unknown controller {kind!r}; expected one of {sorted(CONTROLLERS)}") from None
    return cls(config, model)
