"""The node's parameters as plain data: names, defaults, descriptions, and the config they build.

Kept free of rclpy so that the mapping from parameters to a controller is unit-tested directly.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from blindgrasp_bringup.graph import CONTROLLER
from blindgrasp_bringup.parameters import Param
from blindgrasp_bringup.parameters import defaults as table_defaults

from allegro_description.geometry import MAX_MOTOR_TORQUE
from allegro_description.joints import FINGERS
from blindgrasp_controller.hand_model import HandModel
from blindgrasp_controller.law.controller import (
    CONTROLLERS,
    DEFAULT_PARK_KD,
    DEFAULT_PARK_KP,
    DEFAULT_PARK_POSITION,
    PAPER_DITHER_AMPLITUDE,
    PAPER_DITHER_OFFSET,
    ControllerConfig,
    Mode,
)
from blindgrasp_controller.law.gains import (
    PAPER_SIM_EPSILON,
    PAPER_SIM_K1,
    PAPER_SIM_K2,
    PAPER_SIM_M_BAR,
    PROFILES,
    PidGains,
    epsilon_rule,
)
from blindgrasp_controller.postures import table_from

NODE_NAME = CONTROLLER.name  # the key of config/controller.yaml and the name every launch file gives it
GAIN_PROFILES = (*PROFILES, "custom", "custom_epsilon")
STARTUP_MODES = {"OFF": Mode.OFF, "HOLD": Mode.HOLD, "TRACK": Mode.TRACK}
EXECUTORS = ("events", "single_threaded")
# Upper bounds of the safety parameters: a value past them would switch the safety off.
MAX_JOINT_STATE_TIMEOUT = 0.5  # s of stale joint states before zero effort
MAX_WATCHDOG_PERIOD = 0.1  # s
MAX_CLOCK_WALL_TIMEOUT = 60.0  # wall s a simulated clock may stand still before zero effort


_ONES6 = [1.0] * 6
PARAMS: dict[str, Param] = {
    "controller": Param("proposed", "control law: proposed (Shaw-Cortez et al.) or conventional (Tahara 2010)", False),
    "gain_profile": Param(
        "paper_hardware", "paper_hardware, paper_simulation, custom (kp/ki/kd) or custom_epsilon (m_bar/k1/k2/epsilon)"
    ),
    "kp": Param([500.0, 500.0, 500.0, 0.28, 0.28, 0.28], "custom K_p per axis [N/m x3, N m/rad x3]"),
    "ki": Param([50.0, 50.0, 50.0, 0.6, 0.6, 0.6], "custom K_i per axis [N/(m s) x3, N m/(rad s) x3]"),
    "kd": Param([0.008, 0.008, 0.008, 0.16, 0.16, 0.16], "custom K_d per axis [N s/m x3, N m s/rad x3]"),
    "m_bar": Param(PAPER_SIM_M_BAR.tolist(), "custom_epsilon: M_bar diagonal [kg x3, kg m^2 x3]"),
    "k1": Param([PAPER_SIM_K1] * 6, "custom_epsilon: K1 diagonal [1/s^2]"),
    "k2": Param([PAPER_SIM_K2] * 6, "custom_epsilon: K2 diagonal [1/s]"),
    "epsilon": Param(PAPER_SIM_EPSILON, "custom_epsilon: singular perturbation parameter epsilon [s]"),
    "kp_scale": Param(_ONES6, "per-axis factor on the selected profile's K_p"),
    "ki_scale": Param(_ONES6, "per-axis factor on the selected profile's K_i"),
    "kd_scale": Param(_ONES6, "per-axis factor on the selected profile's K_d (e.g. 0.1 for pybullet at 333 Hz)"),
    "internal_force_gain": Param(80.0, "k_f of the squeeze u_f [N/m]"),
    "squeeze_friction": Param(
        0.0,
        "proposed law: k_f grows so each tip's force stays in a friction cone of this mu about the squeeze; 0 = fixed",
    ),
    "fingers": Param(["index", "middle", "thumb"], "fingers in contact; the first three define the frame", False),
    "startup_mode": Param(
        "OFF", "mode taken on the first valid joint state: OFF, HOLD or TRACK (any case; YAML's false = OFF)", False
    ),
    "nominal_object_mass": Param(0.1, "m_hat_o of the object-weight feed-forward, proposed law only [kg]"),
    "gravity": Param([0.0, 0.0, -9.81], "gravity vector in the palm frame [m/s^2]"),
    "hand_gravity_compensation": Param(True, "add the model's hand gravity torques (both laws)"),
    "dither_enabled": Param(False, "static-friction dither d_j = a_j sin(2 pi f t) + b_j on the used joints"),
    "dither_frequency": Param(150.0, "dither frequency f [Hz]"),
    "dither_amplitude": Param(PAPER_DITHER_AMPLITUDE.tolist(), "dither a_j per joint, driver order [N m]"),
    "dither_offset": Param(PAPER_DITHER_OFFSET.tolist(), "dither b_j per joint, driver order [N m]"),
    "tolerance": Param([0.0] * 6, "default set-point tolerance [m x3, rad x3]; 0 = no band"),
    "tolerance_gating": Param(True, "freeze the integrator and stop the dither inside the tolerance"),
    "gating_fraction": Param(
        1.0, "the gate closes when every banded axis is within this fraction of its band, opens outside it (1 = paper)"
    ),
    "integral_limit": Param([5.0, 5.0, 5.0, 0.3, 0.3, 0.3], "anti-windup bound on abs(K_i int e) [N x3, N m x3]"),
    "crossing_reset": Param(
        [0.0] * 6,
        "fraction of an axis's int e dropped when its error first crosses zero pushed on by it (static friction)",
    ),
    "freeze_integrator_on_saturation": Param(True, "do not grow the integral while a joint torque is clipped"),
    "torque_limit": Param(0.65, f"per-joint torque limit applied last, (0, {MAX_MOTOR_TORQUE}] [N m]"),
    "torque_limits": Param([0.0], "optional 16 per-joint limits [N m] (overrides torque_limit when 16 given)"),
    "park_position": Param(DEFAULT_PARK_POSITION[:4].tolist(), "posture of each unused finger, joints 0..3 [rad]"),
    "park_kp": Param(DEFAULT_PARK_KP[:4].tolist(), "joint stiffness of an unused finger [N m/rad]"),
    "park_kd": Param(DEFAULT_PARK_KD[:4].tolist(), "joint damping of an unused finger [N m s/rad]"),
    "ramp_duration": Param(2.0, "default reference ramp duration [s]"),
    "max_ramp_duration": Param(60.0, "longest accepted ramp [s]"),
    "max_translation": Param(0.05, "largest accepted norm(p_goal - p_a(0)) [m]"),
    "max_rotation": Param(1.0, "largest accepted per-axis abs(gamma_goal - gamma_a(0)) [rad]"),
    "max_abs_beta": Param(1.3, "largest accepted abs(beta) of a goal (Euler singularity at pi/2) [rad]"),
    "min_cos_beta": Param(0.1, "below this cos(beta) the manipulation wrench is switched off"),
    "max_dt": Param(0.05, "sample gaps longer than this do not advance the controller clock [s]"),
    "null_space_stiffness": Param(
        0.0, "K_n: pulls each finger's redundant joint motion to the HOLD posture, no tip force [N m/rad]; 0 = paper"
    ),
    "null_space_damping": Param(0.0, "D_n: damping of that null-space motion [N m s/rad]"),
    "task_frame": Param(
        "fingertips",
        "source of x: fingertips (the paper's blind law), contacts (tactile_contacts replace the tip points) or "
        "object_pose (a measured pose on object_pose, J_a = P^-1); changes in OFF and HOLD only, re-anchored",
    ),
    "attitude_frame": Param(
        "palm",
        "what gamma_a is measured from: palm (the paper: XYZ Euler angles of R_pa) or grasp (of R_0^T R_pa, R_0 the "
        "frame at x(0): gamma_a(0) = 0, far from the Euler singularity; rotations turn about the grasp's axes)",
        False,
    ),
    "object_pose_timeout": Param(0.2, "object_pose older than this: x follows the fingertips alone, WARN [s]"),
    "pose_correction_time": Param(
        0.3, "time constant of blending each object_pose sample into x [s]: averages the camera noise"
    ),
    "pose_learn_rolling": Param(
        True,
        "object_pose: learn from the samples how much farther the object turns than the fingertips (rolling) "
        "and propagate x between samples with it; false: rigidly with the fingertips",
    ),
    "pose_dither": Param(
        False,
        "object_pose: apply the dither too (dither_enabled); off: its torques break the contacts' static "
        "friction and the loop on the object's pose chases the object sliding over the tips",
    ),
    "contact_damping_scale": Param(
        True, "contacts: rotational K_d x (l_c/l_t)^2, the fingertip frame's joint damping on the contacts' triangle"
    ),
    "contact_timeout": Param(
        0.05, "a used finger without a valid contact this long: its contact held where last seen, fingertips [s]"
    ),
    "palm_frame": Param("palm_link", "frame_id that object_pose must carry (the palm frame)", False),
    "check_reach": Param(True, "set_reference refuses a goal the fingers cannot reach from this grasp (own model)"),
    "reach_margin": Param(0.01, "joint-limit margin the reach check keeps along the motion [rad]"),
    "allow_unreachable": Param(False, "accept an unreachable goal anyway, with a warning in the reply"),
    "max_grasp_condition": Param(
        1e6, "above this cond(G G^T) (tips nearly collinear) the manipulation term is off, ERROR on /diagnostics"
    ),
    "joint_damping": Param(
        -1.0, "conventional: joint damping C [N m s/rad]; < 0 = matched: the proposed law's -K_d de/dt through G^+"
    ),
    "attitude_gain": Param(-1.0, "conventional: attitude stiffness K_o [N m]; < 0 = mean rotational K_p / 2"),
    "posture_file": Param("", "YAML table of named postures for POSTURE; empty = the shipped config/postures.yaml"),
    "posture_kp": Param(0.5, "POSTURE: joint stiffness, every joint [N m/rad]"),
    "posture_kd": Param(0.005, "POSTURE: joint damping, every joint [N m s/rad]"),
    "posture_speed": Param(1.0, "POSTURE: peak joint speed of the ramp to a posture, > 0 [rad/s]"),
    "mode_torque_rate": Param(
        2.0, "largest joint torque change per second after a change into or out of POSTURE, GRAVITY or GRASP [N m/s]"
    ),
    "grasp_stiffness": Param(200.0, "GRASP: tip spring toward the closing point [N/m]"),
    "grasp_damping": Param(1.0, "GRASP: tip damping [N s/m]"),
    "grasp_speed": Param(0.05, "GRASP: speed of the closing points toward the tips' centroid (tip speed limit) [m/s]"),
    "grasp_stop_speed": Param(0.005, "GRASP: a tip slower than this has stopped [m/s]"),
    "grasp_contact_time": Param(0.2, "GRASP: every tip stopped, pressing, its pull saturated this long: HOLD [s]"),
    "grasp_min_spread": Param(0.02, "GRASP: tips stopped closer than this (RMS from their centroid) hold nothing [m]"),
    "grasp_min_torque": Param(0.05, "GRASP: a stopped finger presses on something only with this joint torque [N m]"),
    "grasp_timeout": Param(5.0, "GRASP: no contact this long: POSTURE grasp_open_posture [s]"),
    "grasp_open_posture": Param("open", "GRASP: the posture opened to on a timeout or when closed on nothing"),
    "model_tip_offsets": Param([0.0], "controller model: 12 values, fingertip frame in the distal link [m]"),
    "model_tip_points": Param([0.0], "controller model: 12 values, tip point in the fingertip frame [m]"),
    "model_link_masses": Param([0.0], "controller model: 20 values, 4 links + tip per finger [kg]"),
    "joint_state_timeout": Param(
        0.05, f"joint states older than this: publish zero effort, (0, {MAX_JOINT_STATE_TIMEOUT}] [s]"
    ),
    "clock_wall_timeout": Param(
        5.0,
        "with use_sim_time: wall seconds without a joint state (a stalled or killed simulator freezes the "
        f"node clock) before zero effort and a WARN, (0, {MAX_CLOCK_WALL_TIMEOUT}] [s]",
    ),
    "watchdog_period": Param(0.01, f"period of the stale-input check, (0, {MAX_WATCHDOG_PERIOD}] [s]", False),
    "diagnostics_period": Param(1.0, "period of /diagnostics [s]", False),
    "marker_period": Param(0.1, "period of the RViz markers on controller_markers, 0 = none [s]", False),
    "executor": Param("events", "events (rclpy.experimental.EventsExecutor) or single_threaded", False),
}
MODEL_PARAMS = ("model_tip_offsets", "model_tip_points", "model_link_masses")


def _vector(values: Mapping[str, Any], name: str, size: int) -> np.ndarray:
    arr = np.asarray(values[name], dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have {size} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _check_gain_sets(values: Mapping[str, Any]) -> None:
    """Every gain set, in use or not: a profile switch later must find valid numbers."""
    for name in ("kp", "ki", "kd", "kp_scale", "ki_scale", "kd_scale"):
        if np.any(_vector(values, name, 6) < 0.0):
            raise ValueError(f"{name} must be >= 0")
    for name in ("m_bar", "k1", "k2"):
        if np.any(_vector(values, name, 6) <= 0.0):
            raise ValueError(f"{name} must be > 0")
    epsilon = float(values["epsilon"])
    if not (np.isfinite(epsilon) and epsilon > 0.0):
        raise ValueError(f"epsilon must be finite and > 0, got {epsilon}")


def normalized_startup_mode(value: Any) -> str:
    """OFF, HOLD or TRACK from a parameter value: any case, and YAML's reading of a bare OFF (false)."""
    if value is False:
        return "OFF"  # `-p startup_mode:=OFF` reaches the node as a bool
    if isinstance(value, str) and value.upper() in STARTUP_MODES:
        return value.upper()
    raise ValueError(f"startup_mode {value!r} is not one of {sorted(STARTUP_MODES)}")


def gains_from(values: Mapping[str, Any]) -> PidGains:
    """The PID gains a parameter set selects."""
    _check_gain_sets(values)
    profile = values["gain_profile"]
    if profile in PROFILES:
        base = PROFILES[profile]
    elif profile == "custom":
        base = PidGains(_vector(values, "kp", 6), _vector(values, "ki", 6), _vector(values, "kd", 6))
    elif profile == "custom_epsilon":
        base = epsilon_rule(
            _vector(values, "m_bar", 6), _vector(values, "k1", 6), _vector(values, "k2", 6), float(values["epsilon"])
        )
    else:
        raise ValueError(f"gain_profile {profile!r} is not one of {GAIN_PROFILES}")
    return base.scaled(_vector(values, "kp_scale", 6), _vector(values, "ki_scale", 6), _vector(values, "kd_scale", 6))


def model_from(values: Mapping[str, Any]) -> HandModel:
    """The controller's hand model: vendor geometry unless overridden."""
    kwargs: dict[str, np.ndarray] = {}
    for name, key, shape in (
        ("model_tip_offsets", "tip_offsets", (4, 3)),
        ("model_tip_points", "tip_points", (4, 3)),
        ("model_link_masses", "link_masses", (4, 5)),
    ):
        raw = np.asarray(values[name], dtype=float)
        if raw.size <= 1:
            continue  # not given
        if raw.size != int(np.prod(shape)):
            raise ValueError(f"{name} must have {int(np.prod(shape))} values, got {raw.size}")
        kwargs[key] = raw.reshape(shape)
    return HandModel(**kwargs)


def config_from(values: Mapping[str, Any]) -> ControllerConfig:
    """A validated ControllerConfig from parameter values (raises ValueError with the reason)."""
    if values["controller"] not in CONTROLLERS:
        raise ValueError(f"controller {values['controller']!r} is not one of {sorted(CONTROLLERS)}")
    normalized_startup_mode(values["startup_mode"])
    if values["controller"] == "conventional" and values["task_frame"] == "object_pose":
        raise ValueError("task_frame object_pose needs the proposed law (the baseline's springs act on tip points)")
    if values["executor"] not in EXECUTORS:
        raise ValueError(f"executor {values['executor']!r} is not one of {EXECUTORS}")
    for name, upper in (
        ("joint_state_timeout", MAX_JOINT_STATE_TIMEOUT),
        ("clock_wall_timeout", MAX_CLOCK_WALL_TIMEOUT),
        ("watchdog_period", MAX_WATCHDOG_PERIOD),
        ("diagnostics_period", 60.0),
    ):
        value = float(values[name])
        if not (np.isfinite(value) and 0.0 < value <= upper):
            raise ValueError(f"{name} must be in (0, {upper}] s, got {value}: a larger value switches the guard off")
    marker_period = float(values["marker_period"])
    if not (np.isfinite(marker_period) and 0.0 <= marker_period <= 60.0):
        raise ValueError(f"marker_period must be 0 (no markers) or in (0, 60] s, got {marker_period}")
    fingers = tuple(values["fingers"])
    unused = [f for f in FINGERS if f not in fingers]
    park = {key: np.zeros(16) for key in ("park_position", "park_kp", "park_kd")}
    for key, arr in park.items():
        four = _vector(values, key, 4)
        for f in unused:
            start = 4 * FINGERS.index(f)
            arr[start : start + 4] = four
    limits = np.asarray(values["torque_limits"], dtype=float)
    torque_limit = limits if limits.size == 16 else np.asarray(float(values["torque_limit"]))
    if limits.size not in (0, 1, 16):
        raise ValueError(f"torque_limits must have 16 values (or be empty), got {limits.size}")
    if not (
        np.all(np.isfinite(torque_limit)) and np.all(torque_limit > 0.0) and np.all(torque_limit <= MAX_MOTOR_TORQUE)
    ):
        name = "torque_limits" if limits.size == 16 else "torque_limit"
        raise ValueError(
            f"{name} must be in (0, {MAX_MOTOR_TORQUE}] N m (the V4's maximum motor torque), "
            f"got {torque_limit.tolist()}"
        )
    return ControllerConfig(
        gains=gains_from(values),
        fingers=fingers,
        internal_force_gain=float(values["internal_force_gain"]),
        integral_limit=_vector(values, "integral_limit", 6),
        crossing_reset=_vector(values, "crossing_reset", 6),
        freeze_integrator_on_saturation=bool(values["freeze_integrator_on_saturation"]),
        tolerance=_vector(values, "tolerance", 6),
        tolerance_gating=bool(values["tolerance_gating"]),
        gating_fraction=float(values["gating_fraction"]),
        hand_gravity_compensation=bool(values["hand_gravity_compensation"]),
        gravity=_vector(values, "gravity", 3),
        nominal_object_mass=float(values["nominal_object_mass"]),
        dither_enabled=bool(values["dither_enabled"]),
        dither_frequency=float(values["dither_frequency"]),
        dither_amplitude=_vector(values, "dither_amplitude", 16),
        dither_offset=_vector(values, "dither_offset", 16),
        torque_limit=torque_limit,
        park_position=park["park_position"],
        park_kp=park["park_kp"],
        park_kd=park["park_kd"],
        ramp_duration=float(values["ramp_duration"]),
        max_ramp_duration=float(values["max_ramp_duration"]),
        max_translation=float(values["max_translation"]),
        max_rotation=float(values["max_rotation"]),
        max_abs_beta=float(values["max_abs_beta"]),
        min_cos_beta=float(values["min_cos_beta"]),
        max_dt=float(values["max_dt"]),
        null_space_stiffness=float(values["null_space_stiffness"]),
        null_space_damping=float(values["null_space_damping"]),
        task_frame=str(values["task_frame"]),
        attitude_frame=str(values["attitude_frame"]),
        squeeze_friction=float(values["squeeze_friction"]),
        object_pose_timeout=float(values["object_pose_timeout"]),
        pose_correction_time=float(values["pose_correction_time"]),
        pose_learn_rolling=bool(values["pose_learn_rolling"]),
        pose_dither=bool(values["pose_dither"]),
        contact_timeout=float(values["contact_timeout"]),
        contact_damping_scale=bool(values["contact_damping_scale"]),
        max_grasp_condition=float(values["max_grasp_condition"]),
        check_reach=bool(values["check_reach"]),
        reach_margin=float(values["reach_margin"]),
        allow_unreachable=bool(values["allow_unreachable"]),
        joint_damping=None if values["joint_damping"] < 0.0 else float(values["joint_damping"]),
        attitude_gain=None if values["attitude_gain"] < 0.0 else float(values["attitude_gain"]),
        postures=table_from(str(values["posture_file"])),
        posture_kp=float(values["posture_kp"]),
        posture_kd=float(values["posture_kd"]),
        posture_speed=float(values["posture_speed"]),
        mode_torque_rate=float(values["mode_torque_rate"]),
        grasp_stiffness=float(values["grasp_stiffness"]),
        grasp_damping=float(values["grasp_damping"]),
        grasp_speed=float(values["grasp_speed"]),
        grasp_stop_speed=float(values["grasp_stop_speed"]),
        grasp_contact_time=float(values["grasp_contact_time"]),
        grasp_min_spread=float(values["grasp_min_spread"]),
        grasp_min_torque=float(values["grasp_min_torque"]),
        grasp_timeout=float(values["grasp_timeout"]),
        grasp_open_posture=str(values["grasp_open_posture"]),
    )


def defaults() -> dict[str, Any]:
    """Parameter name -> default value."""
    return table_defaults(PARAMS)
