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

from blindgrasp_sim.physics import CONTROL_PERIOD_NS, PhysicsSettings, Scenario, get_scenario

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
