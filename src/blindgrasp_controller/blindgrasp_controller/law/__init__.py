"""Pure NumPy control laws (no rclpy): virtual frame, gains, reference ramps, both controllers."""

from blindgrasp_controller.law.controller import (
    CONTROLLERS,
    ControllerConfig,
    ConventionalController,
    Frame,
    Mode,
    ProposedController,
    ReferenceResult,
    StepInfo,
    VirtualFrameController,
    make_controller,
)
from blindgrasp_controller.law.frame import (
    VirtualFrame,
    compute_frame,
    virtual_frame,
    virtual_frame_of_joints,
    wrap_angle,
)
from blindgrasp_controller.law.gains import PAPER_HARDWARE, PAPER_SIMULATION, PROFILES, PidGains, epsilon_rule

__all__ = [
    "CONTROLLERS",
    "PAPER_HARDWARE",
    "PAPER_SIMULATION",
    "PROFILES",
    "ControllerConfig",
    "ConventionalController",
    "Frame",
    "Mode",
    "PidGains",
    "ProposedController",
    "ReferenceResult",
    "StepInfo",
    "VirtualFrame",
    "VirtualFrameController",
    "compute_frame",
    "epsilon_rule",
    "make_controller",
    "virtual_frame",
    "virtual_frame_of_joints",
    "wrap_angle",
]
