"""Named scenarios: the paper's set-ups (plus a cylinder) as object + grasp specifications."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from blindgrasp_sim.physics.grasp import GraspSpec, box_grasp
from blindgrasp_sim.physics.objects import ObjectSpec


@dataclass(frozen=True)
class Scenario:
    """An object, how to grasp it, and how long it is held fixed before the controller has it."""

    name: str
    object: ObjectSpec
    grasp: GraspSpec
    hold_time: float = 0.5  # s of simulated time the object is fixed by a constraint

    def with_overrides(  # noqa: PLR0917 - every field optional, by name in practice
        self,
        mass: float | None = None,
        friction: float | None = None,
        hold_time: float | None = None,
        size: tuple[float, ...] | None = None,
        com_offset: tuple[float, float, float] | None = None,
        shape: str | None = None,
        mesh: str | None = None,
        reach: tuple[tuple[float, ...], ...] | None = None,
    ) -> Scenario:
        """A copy with object/hold parameters replaced; None keeps the scenario's value.

        A new shape, size or mesh is another object: the scenario's placement (if any) was found for
        its own object, so the grasp is planned afresh (World.plan_grasp searches a placement), for
        the `reach` motions given. For the scenario's own object the given motions are added to the
        scenario's (its grasp is kept when it makes them all).
        """
        grasp = self.grasp
        other_object = (shape is not None and shape != self.object.shape) or size is not None or bool(mesh)
        if shape is not None and shape != self.object.shape:
            grasp = GraspSpec(reach=grasp.reach)  # another object: nothing of the old grasp applies
        elif other_object:
            grasp = replace(grasp, placement=None)
        if reach is not None:
            motions = tuple(tuple(float(v) for v in r) for r in reach)
            if not other_object:
                motions = grasp.reach + tuple(m for m in motions if m not in grasp.reach)
            grasp = replace(grasp, reach=motions)
        changes: dict[str, object] = {}
        if shape is not None:
            changes["shape"] = shape
        if mesh is not None:
            changes["mesh"] = mesh
        if mass is not None:
            changes["mass"] = mass
        if friction is not None:
            changes["friction"] = friction
        if size is not None:
            changes["size"] = tuple(size)
        if com_offset is not None:
            changes["com_offset"] = tuple(com_offset)
        obj = self.object.with_changes(**changes) if changes else self.object
        if obj.shape == "prism" and shape is not None and shape != self.object.shape:
            rpy, point = box_grasp(obj.half_extents)  # the new box's own way round
            grasp = replace(grasp, object_rpy=rpy, grasp_point=point)
        hold = self.hold_time if hold_time is None else hold_time
        if not (math.isfinite(hold) and hold >= 0.0):
            raise ValueError(f"hold_time must be finite and >= 0, got {hold}")
        return replace(self, object=obj, grasp=grasp, hold_time=hold)


# What the paper does with each object (its simulation Δr; the hardware demos' ψ 0.6 rad and z
# 0.04 m): the grasp is chosen to keep these reachable, as the experimenter who placed the object
# in the real hand did.
PAPER_SIM_MOTION = (0.0, -0.01, -0.02, 0.0, 0.0, 0.0)
ROTATE_YAW = (0.0, 0.0, 0.0, 0.0, 0.0, 0.6)
LIFT = (0.0, 0.0, 0.04, 0.0, 0.0, 0.0)

SCENARIOS: dict[str, Scenario] = {
    # The paper's simulation object: 0.20 x 0.0354 x 0.0354 m, long axis across the fingers (palm y),
    # grasped 0.05 m off its centre of mass along the long axis (controller.md: p_o far from p_a);
    # the prism sticks out toward palm +y, away from the parked ring finger.
    "paper-prism": Scenario(
        "paper-prism",
        ObjectSpec("prism", (0.20, 0.0354, 0.0354), mass=0.10),
        GraspSpec(object_rpy=(0.0, 0.0, math.pi / 2), grasp_point=(-0.05, 0.0, 0.0), reach=(PAPER_SIM_MOTION,)),
    ),
    # The paper's hardware objects.
    # Placed where the search over object positions (blindgrasp_trials/tools/grasp_search.py) found the one grasp
    # that both turns it 0.6 rad and lifts it 0.04 m with no finger link meeting it: the fingers
    # hooked over its top, the thumb under it. The reach of the rest postures puts it 1.4 cm
    # higher, where the index's middle link meets it a third of the way up the lift.
    "sphere": Scenario(
        "sphere",
        ObjectSpec("sphere", (0.0375,), mass=0.20),
        GraspSpec(tilts=(0.4,), placement=(0.07, 0.02, 0.0), reach=(ROTATE_YAW, LIFT)),
    ),
    # Placed likewise: where the rest postures put it, the face the thumb presses turns onto the
    # thumb's distal link 40 % of the way through the 0.6 rad turn.
    "cube": Scenario(
        "cube",
        ObjectSpec("cube", (0.060,), mass=0.20),
        GraspSpec(tilts=(0.4,), placement=(0.09, 0.03, -0.01), reach=(ROTATE_YAW,)),
    ),
    "cylinder": Scenario("cylinder", ObjectSpec("cylinder", (0.03, 0.10), mass=0.10), GraspSpec()),
}


def get_scenario(name: str) -> Scenario:
    """The named scenario; ValueError listing the known names otherwise."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
