"""The pure physics world of the simulator (no rclpy): hand URDF, objects, scenarios, grasps, stepping."""

from blindgrasp_sim.physics.grasp import GraspPlan, GraspSpec
from blindgrasp_sim.physics.objects import ObjectSpec
from blindgrasp_sim.physics.scenarios import SCENARIOS, Scenario, get_scenario
from blindgrasp_sim.physics.world import CONTROL_PERIOD_NS, PhysicsSettings, World

__all__ = [
    "CONTROL_PERIOD_NS",
    "SCENARIOS",
    "GraspPlan",
    "GraspSpec",
    "ObjectSpec",
    "PhysicsSettings",
    "Scenario",
    "World",
    "get_scenario",
]
