"""From the simulator node's parameter values to the world and scenario they select (no rclpy).

One mapping for the node and for anything that builds the same world in process (the trials'
fast_trial study tool): names and meanings are the node's (config/sim.yaml); a value left out
keeps the node's default.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from blindgrasp_bringup.graph import SIM
from blindgrasp_bringup.parameters import Param

from blindgrasp_sim.physics import CONTROL_PERIOD_NS, SCENARIOS, PhysicsSettings, Scenario, get_scenario
from blindgrasp_sim.physics.pregrasp import DEFAULT_DISTANCE
from blindgrasp_sim.physics.world import STARTS

# Reflected motor/gear inertia of the V4's joints [kg·m²]: not published; the smallest round value
# for which the paper's hardware gains are sampled-data stable at 333 Hz on the demo grasps (README).
DEFAULT_JOINT_ARMATURE = 0.01
DEFAULT_SCENARIO = "sphere"
NODE_NAME = SIM.name  # the key of config/sim.yaml and the name every launch file gives it
# The parameters that define the world: set at start-up only.
WORLD_PARAMETERS = (
    "gravity",
    "physics_step",
    "viscous_friction",
    "coulomb_friction",
    "joint_armature",
    "torque_limit",
    "tip_friction",
    "tip_rolling_friction",
    "tip_spinning_friction",
)
_TUPLES = ("gravity", "joint_armature")

# Every parameter the simulator node declares (config/sim.yaml; the emulated CAN hand declares the
# world's and the object's part of it). runtime=False: set at start-up only (they define the world).
PARAMS: dict[str, Param] = {
    "mode": Param("lockstep", "lockstep: time advances when the command for the tick arrived; paced: 333 Hz wall time"),
    "scenario": Param("sphere", f"start-up scenario: {', '.join(SCENARIOS)}"),
    "mass": Param(0.0, "object mass [kg]; <= 0 keeps the scenario's"),
    "friction": Param(0.0, "object lateral friction coefficient; <= 0 keeps the scenario's"),
    "hold_time": Param(-1.0, "seconds the object is held fixed after a reset; < 0 keeps the scenario's"),
    "object_size": Param([-1.0], "object size [m] (see README: per shape); [<= 0] keeps the scenario's"),
    "com_offset": Param([0.0, 0.0, 0.0], "centre-of-mass offset from the object's centre, object frame [m]"),
    "object_shape": Param("", "sphere, cube, box/prism, cylinder (with object_size); '' keeps the scenario's"),
    "object_mesh": Param("", "an .obj/.stl collision and visual mesh; the primitive plans the grasp; '' none"),
    "reach": Param([0.0], "motions the grasp is planned to keep reachable, 6 values (Δr) each; [0.0]: the scenario's"),
    "start": Param(
        "grasp",
        f"how a reset starts: {' | '.join(STARTS)}; grasp: the grasp formed, the object let go hold_time after the "
        "physics starts; open: the hand open at the pre-grasp posture, the object in its fixture until the controller "
        "reports a grasp (HOLD after GRASP) or release_object is called, then let go hold_time later",
    ),
    "pregrasp_distance": Param(
        DEFAULT_DISTANCE, "start open: how far each tip backs off from its planned contact [m], as the joints allow"
    ),
    "lockstep_timeout": Param(0.5, "wall seconds to wait for the tick's command before going on with the held one"),
    "paced_answer_window": Param(
        0.01,
        "paced: wall seconds past a tick's wall time it still waits for the controller's answer to the last "
        "state (a loaded machine then runs slower than wall time instead of on stale commands)",
    ),
    "command_timeout": Param(0.05, "simulated seconds a good command is held, then zero effort"),
    "start_paused": Param(False, "start paused (advance with the step service)"),
    "wait_for_grasp": Param(
        True,
        "after start-up and each reset the world stands still at the formed grasp (time runs on) until the "
        "controller reports HOLD or TRACK on controller_state, or the start service is called",
    ),
    "diagnostics_period": Param(1.0, "wall seconds between /diagnostics messages"),
    "marker_period": Param(0.1, "seconds (the world's stamps) between RViz markers on sim_markers, 0 = none"),
    "physics_step": Param(0.001, "pybullet step [s], must divide the 3 ms tick (start-up only)", runtime=False),
    "gravity": Param([0.0, 0.0, -9.81], "gravity in the palm frame [m/s²] (start-up only)", runtime=False),
    "viscous_friction": Param(0.001, "joint viscous friction b in -b·q̇ [N·m·s/rad] (start-up only)", runtime=False),
    "coulomb_friction": Param(0.0, "static/Coulomb joint friction [N·m] (start-up only)", runtime=False),
    "joint_armature": Param(
        [DEFAULT_JOINT_ARMATURE],
        "reflected motor/gear inertia about each joint axis [kg·m²], 1 or 16 values; an assumption, "
        "the V4's is not published (start-up only)",
        runtime=False,
    ),
    "torque_limit": Param(0.65, "actuator torque limit [N·m] (start-up only)", runtime=False),
    "tip_friction": Param(
        1.0, "fingertip friction; pybullet multiplies it with the object's (start-up only)", runtime=False
    ),
    "tip_rolling_friction": Param(0.002, "fingertip rolling resistance, lever arm [m] (start-up only)", runtime=False),
    "tip_spinning_friction": Param(0.005, "fingertip torsional friction, lever arm [m] (start-up only)", runtime=False),
    "object_pose_rate": Param(30.0, "object_pose camera/mocap model: samples per simulated second; 0: off"),
    "object_pose_latency": Param(0.03, "object_pose: seconds from the measurement (the stamp) to publication"),
    "object_pose_position_noise": Param(0.001, "object_pose: position noise std per palm axis [m]"),
    "object_pose_orientation_noise": Param(0.01, "object_pose: orientation noise std per palm axis [rad]"),
    "object_pose_dropout": Param(0.0, "object_pose: fraction of samples lost, in [0, 1)"),
    "object_pose_dropout_burst": Param(
        0.0, "object_pose: mean number of consecutive lost samples (>= 1); 0: each sample lost independently"
    ),
    "tactile_enabled": Param(True, "publish tactile_contacts (the tactile fingertip model) every tick"),
    "tactile_position_noise": Param(0.0005, "tactile: contact point noise std per fingertip axis [m]"),
    "tactile_force_threshold": Param(0.1, "tactile: a contact is valid only above this measured normal force [N]"),
    "tactile_force_noise": Param(0.05, "tactile: normal force noise std [N]"),
    "tactile_measure_force": Param(True, "tactile: report the normal force (false: NaN, a sensor without it)"),
    "sensor_seed": Param(0, "seed of the sensor models' noise and dropouts (the same seed, the same run)"),
}


def physics_settings(values: Mapping[str, Any]) -> PhysicsSettings:
    """PhysicsSettings from world parameter values (others are ignored); ValueError if invalid."""
    kwargs: dict[str, Any] = {"joint_armature": (DEFAULT_JOINT_ARMATURE,)}
    for name in WORLD_PARAMETERS:
        if name in values:
            kwargs[name] = tuple(values[name]) if name in _TUPLES else values[name]
    if "physics_step" in kwargs:
        kwargs["substeps"] = round(CONTROL_PERIOD_NS * 1e-9 / kwargs["physics_step"])
    return PhysicsSettings(**kwargs)


def positive_or_none(value: float) -> float | None:
    """The value if > 0, else None ("keep the scenario's")."""
    return value if value > 0.0 else None


def non_negative_or_none(value: float) -> float | None:
    """The value if >= 0, else None ("keep the scenario's")."""
    return value if value >= 0.0 else None


# The parameters that select the object and its grasp (start-up and every reset_scenario).
SCENARIO_PARAMETERS = (
    "scenario", "mass", "friction", "hold_time", "object_size", "com_offset", "object_shape", "object_mesh", "reach",
)  # fmt: skip


def reach_motions(flat: Any) -> tuple[tuple[float, ...], ...] | None:
    """The `reach` parameter (6 values per motion, Δr like set_reference's) as motions; [0.0] -> None."""
    values = [float(v) for v in flat or ()]
    if len(values) <= 1:  # [] or the node's default [0.0]: not given
        return None
    if len(values) % 6 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"reach needs 6 finite values per motion (x y z roll pitch yaw), got {len(values)}")
    return tuple(tuple(values[i : i + 6]) for i in range(0, len(values), 6))


def shape_overrides(values: Mapping[str, Any]) -> dict[str, Any]:
    """Scenario.with_overrides arguments from the object and reach parameters.

    object_size (unless absent or [<= 0]), com_offset, object_shape and object_mesh (unless ""),
    reach (unless [0.0]).
    """
    changes: dict[str, Any] = {}
    if values.get("object_shape"):
        changes["shape"] = str(values["object_shape"])
    if values.get("object_mesh"):
        changes["mesh"] = str(values["object_mesh"])
    reach = reach_motions(values.get("reach"))
    if reach is not None:
        changes["reach"] = reach
    if "com_offset" in values:
        changes["com_offset"] = tuple(float(v) for v in values["com_offset"])
    size = [float(v) for v in values.get("object_size", [-1.0])]
    if not (len(size) == 1 and size[0] <= 0.0):
        changes["size"] = tuple(size)
    return changes


def start_scenario(values: Mapping[str, Any]) -> Scenario:
    """The start-up scenario: `scenario` with mass, friction (> 0), hold_time (>= 0) and shape overrides."""
    return get_scenario(values.get("scenario", DEFAULT_SCENARIO)).with_overrides(
        mass=positive_or_none(values.get("mass", 0.0)),
        friction=positive_or_none(values.get("friction", 0.0)),
        hold_time=non_negative_or_none(values.get("hold_time", -1.0)),
        **shape_overrides(values),
    )


def start_arguments(values: Mapping[str, Any]) -> dict[str, Any]:
    """World.reset's start and pregrasp_distance from the parameter values (the node's defaults for those left out)."""
    return {
        "start": str(values.get("start", PARAMS["start"].default)),
        "pregrasp_distance": float(values.get("pregrasp_distance", PARAMS["pregrasp_distance"].default)),
    }


def pregrasp_posture(values: Mapping[str, Any]) -> Any:
    """The open start's pre-grasp (physics.pregrasp.PreGrasp) for these parameter values, as the node computes it.

    Plans the scenario's grasp in a world of its own (from the grasp cache when it was planned before):
    a trial runner passes the posture to the controller before the simulator is up.
    """
    from blindgrasp_sim.physics import World  # noqa: PLC0415 - pybullet only when asked

    with World(physics_settings(values)) as world:
        world.reset(start_scenario(values), **{**start_arguments(values), "start": "open"})
        return world.pregrasp
