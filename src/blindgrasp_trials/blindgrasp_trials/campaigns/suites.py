"""Trial specifications and the named suites of issue 5 (pure data, no rclpy).

A TrialSpec is everything that decides one closed-loop run; the runner turns it into simulator and
controller parameters and service calls. Values chosen here that the paper does not give are
marked "ours" and explained in the README.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from blindgrasp_bringup import graph

CONTROLLERS = ("proposed", "conventional")
GAIN_PROFILES = ("paper_hardware", "paper_simulation")

# The paper's hardware tolerances (Sec. hardware): rotation demos r_ψ ± 0.06 rad, r_z ± 0.008 m;
# translation demo r_z ± 0.004 m, r_ψ ± 0.12 rad. The paper states them for z and ψ; we apply the
# position one to x, y, z and the orientation one to all three angles (ours).
ROTATION_DEMO_TOLERANCE = (0.008, 0.008, 0.008, 0.06, 0.06, 0.06)
TRANSLATION_DEMO_TOLERANCE = (0.004, 0.004, 0.004, 0.12, 0.12, 0.12)
# The paper's simulation Δr and a band of 5 % of ‖Δr‖ for position (controller.md) and 0.02 rad for
# the (uncommanded) orientation (ours).
PAPER_SIM_DELTA = (0.0, -0.01, -0.02, 0.0, 0.0, 0.0)
PAPER_SIM_TOLERANCE = (0.05 * math.hypot(0.01, 0.02),) * 3 + (0.02,) * 3
DEFAULT_TOLERANCE = ROTATION_DEMO_TOLERANCE
# The simulated hand (ours, README "Results"): the joints' reflected motor/gear inertia, which
# pybullet lacks and the V4's data sheet does not give. 0.01 kg·m² is the smallest round value for
# which the paper's hardware gains are sampled-data stable at 333 Hz on every demo grasp
# (λ_max(M⁻¹ D)·T < 2, D the controller's joint-space damping); the sim's own default too.
JOINT_ARMATURE = float(graph.DEMO_SIM["joint_armature"][0])  # kg·m² per joint (one definition: graph.py)
# Static joint friction for the demos (ours): the hardware demos use the dither against static
# friction; its amplitudes a_j = 0.064–0.122 N·m were set on the hand to break it loose, so the
# friction is below them. 0.02 N·m: a third of the smallest a_j.
DEMO_COULOMB_FRICTION = float(graph.DEMO_SIM["coulomb_friction"])  # N·m (graph.py)
DEMO_SIM: dict[str, Any] = {"joint_armature": [JOINT_ARMATURE], "coulomb_friction": DEMO_COULOMB_FRICTION}
# The demos' controller (ours, README "Results"): without a posture for each finger's redundant
# joint, the thumb's null-space motion runs joint 14 into its limit during the 0.6 rad turn (the
# same tip position is reachable 0.2 rad inside it); on the hand, joint friction holds that motion.
# K_n = 0.05 N·m/rad moves no fingertip (the torque lies in the null space of Ĵᵀ); stiffer (0.2,
# 0.5) lost the 0.20 kg prism in paper-sim.
DEMO_CONTROLLER: dict[str, Any] = {
    k: graph.DEMO_CONTROLLER[k] for k in ("null_space_stiffness", "null_space_damping", "attitude_frame")
}
DEMO_DITHER = bool(graph.DEMO_CONTROLLER["dither_enabled"])
DEMO_MASS_ESTIMATE = float(graph.DEMO_CONTROLLER["nominal_object_mass"])  # kg
# The demos' objects "have high friction coefficients to prevent slip" (the paper). Object
# friction 2.0 (μ = 2 with the tips' 1.0, ours): with μ = 1 the cube's index and middle slide
# toward each other on its face under the squeeze, and the grasp map's lever arm with them.
DEMO_FRICTION = float(graph.DEMO_SIM["friction"])  # graph.py
# Demo length after the command (ours): the sphere rotations settle at ≈ 10 s in simulation; 15 s
# shows they stay (the paper's hardware: 4.56 s and 3.74 s).
DEMO_DURATION = 15.0
# The paper's simulation has only viscous joint friction (τ_e = −0.001 q̇): no Coulomb friction.
PAPER_SIM_SIM: dict[str, Any] = {"joint_armature": [JOINT_ARMATURE], "coulomb_friction": 0.0}
# The ε-rule gains come from a continuous-time model; at T = 3 ms their rotational derivative gain
# (0.16–1.26 N·m·s/rad for ε = 0.16–0.008) through the grasp's ~2 cm lever arms is
# sampled-data unstable even with the armature (λ·T ≈ 7 for the paper's ε on the prism grasp),
# so the rotational K_d is scaled (ours, README), to λ·T ≈ 0.7. Translation and K_p, K_i unchanged.
PAPER_SIM_KD_ROTATION_SCALE = 0.1
# The paper's simulation is the plain law: no tolerance gating of the integrator (that is a
# hardware measure), no dither, no weight feed-forward. Ours: the null-space posture of the demos
# for both controllers (without it the thumb's distal joint runs into its limit during Δr).
PAPER_SIM_CONTROLLER: dict[str, Any] = {
    "tolerance_gating": False,
    "kd_scale": [1.0, 1.0, 1.0] + [PAPER_SIM_KD_ROTATION_SCALE] * 3,
    "null_space_stiffness": 0.05,
    "null_space_damping": 0.002,
}
# The paper's simulation contacts roll without slipping (controller.md). pybullet's contacts slip
# at the friction limit, and with μ = 1 (tip 1.0 x object 1.0) the 0.20 kg prism's weight on its
# 5 cm lever needs more tangential force than k_f = 80 N/m squeezes out of μ: the index tip slides
# along the prism from the first ramp step. μ = 3 (object friction 3.0, ours) stands in for the
# no-slip contact; sensitivity in the README.
PAPER_SIM_FRICTION = 3.0
# Reference ramp of the paper's simulation Δr (ours: a step saturates the joints in pybullet).
PAPER_SIM_RAMP = 1.5  # s


def _six(name: str, value: tuple[float, ...]) -> tuple[float, ...]:
    out = tuple(float(v) for v in value)
    if len(out) != 6 or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be 6 finite numbers (x y z roll pitch yaw), got {value!r}")
    return out


@dataclass(frozen=True)
class WrenchPulse:
    """An external wrench on the object's centre of mass (palm frame), the simulator's apply_wrench."""

    start: float  # s after the reference command (t0)
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N·m
    duration: float = 0.1  # s

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", tuple(float(v) for v in self.force))
        object.__setattr__(self, "torque", tuple(float(v) for v in self.torque))
        values = [self.start, self.duration, *self.force, *self.torque]
        if len(self.force) != 3 or len(self.torque) != 3 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"a wrench pulse needs finite start, duration and 3-vectors, got {self!r}")
        if self.start < 0 or self.duration <= 0:
            raise ValueError(f"a wrench pulse needs start >= 0 and duration > 0, got {self!r}")


# The best-known configuration (README "Results"; one definition in blindgrasp_bringup.graph, which
# the simulated bring-up runs too): the default of `trial` and `sweep`. What it adds to the paper's
# law is listed in every trial summary (analysis.additions_text).
BEST_KNOWN_CONTROLLER: dict[str, Any] = {**DEMO_CONTROLLER, **graph.BEST_KNOWN_ADDITIONS}
BEST_KNOWN_SIM: dict[str, Any] = dict(DEMO_SIM)
# `--paper-law`: the paper's plain law on the same simulated hand: no null-space posture (ours), no
# dither, no weight feed-forward, no tolerance gating of the integrator (the paper's simulation).
PAPER_LAW_CONTROLLER: dict[str, Any] = {
    "null_space_stiffness": 0.0,
    "null_space_damping": 0.0,
    "tolerance_gating": False,
    "attitude_frame": "palm",
}


def configured(spec: TrialSpec, *, paper_law: bool = False) -> TrialSpec:
    """The spec with the best-known configuration under its own settings (or the paper's plain law).

    The spec's own sim_params / controller_params and an explicit friction win.
    """
    if paper_law:
        ctrl = {**PAPER_LAW_CONTROLLER, **spec.controller_params}
        return spec.with_changes(
            mass_estimate=0.0, dither=False, controller_params=ctrl, sim_params={**BEST_KNOWN_SIM, **spec.sim_params},
            friction=spec.friction if spec.friction is not None else DEMO_FRICTION,
        )  # fmt: skip
    return spec.with_changes(
        controller_params={**BEST_KNOWN_CONTROLLER, **spec.controller_params},
        sim_params={**BEST_KNOWN_SIM, **spec.sim_params},
        friction=spec.friction if spec.friction is not None else DEMO_FRICTION,
    )


@dataclass(frozen=True)
class TrialSpec:
    """One closed-loop trial. Lengths in m, angles in rad, times in s of simulated time."""

    name: str
    scenario: str
    controller: str = "proposed"
    mass: float | None = None  # true object mass [kg]; None keeps the scenario's
    reference: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # Δr from x(0)
    duration: float = 8.0  # recorded time after the reference command
    epsilon: float | None = None  # ε rule; None keeps the gain profile's gains
    gain_profile: str = "paper_hardware"
    mass_estimate: float = 0.0  # m̂_o for the weight feed-forward [kg]; 0 = none
    dither: bool = False
    tolerance: tuple[float, ...] = DEFAULT_TOLERANCE
    ramp_time: float = 2.0  # duration of the reference ramp
    hold_time: float | None = None  # start-up hold of the simulator; None keeps the scenario's
    friction: float | None = None
    label: str = ""  # legend/row text in suite figures
    paper: str = ""  # what the paper reports for this case (shown next to the result)
    controller_params: dict[str, Any] = field(default_factory=dict)
    sim_params: dict[str, Any] = field(default_factory=dict)
    wrench_pulses: tuple[WrenchPulse, ...] = ()  # external disturbances during the manipulation
    # Motions (Δr, like reference) the simulator's grasp planner keeps reachable; () = the reference.
    reach: tuple[tuple[float, ...], ...] = ()
    # The lab sequence instead of a formed grasp: the hand starts open at the pre-grasp posture with
    # the object in its fixture; POSTURE, GRASP (HOLD by itself on contact), the fixture lets go.
    take_grasp: bool = False

    def __post_init__(self) -> None:
        pulses = tuple(p if isinstance(p, WrenchPulse) else WrenchPulse(**p) for p in self.wrench_pulses)
        object.__setattr__(self, "wrench_pulses", pulses)
        object.__setattr__(self, "reach", tuple(_six("reach", r) for r in self.reach))
        if not self.name or any(c in self.name for c in "/\\ "):
            raise ValueError(f"trial name must be non-empty without slashes or spaces, got {self.name!r}")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if self.gain_profile not in GAIN_PROFILES:
            raise ValueError(f"gain_profile must be one of {GAIN_PROFILES}, got {self.gain_profile!r}")
        object.__setattr__(self, "reference", _six("reference", self.reference))
        object.__setattr__(self, "tolerance", _six("tolerance", self.tolerance))
        if any(v <= 0 for v in self.tolerance):
            raise ValueError("tolerances must be positive")
        for name in ("mass", "epsilon", "hold_time", "friction"):
            value = getattr(self, name)
            if value is not None and not ((math.isfinite(value) and value > 0) or (name == "hold_time" and value == 0)):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be positive, got {self.duration!r}")
        if not (math.isfinite(self.ramp_time) and self.ramp_time >= 0):
            raise ValueError(f"ramp_time must be >= 0, got {self.ramp_time!r}")
        if not (math.isfinite(self.mass_estimate) and self.mass_estimate >= 0):
            raise ValueError(f"mass_estimate must be >= 0, got {self.mass_estimate!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (tuples become lists)."""
        d = asdict(self)
        d["reference"] = list(self.reference)
        d["tolerance"] = list(self.tolerance)
        d["wrench_pulses"] = [asdict(p) for p in self.wrench_pulses]
        d["reach"] = [list(r) for r in self.reach]
        return d

    @property
    def reach_motions(self) -> tuple[tuple[float, ...], ...]:
        """The motions the grasp is planned for: `reach`, or the reference alone."""
        return self.reach or (self.reference,)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrialSpec:
        """Inverse of to_dict; unknown keys are an error."""
        known = set(cls.__dataclass_fields__)
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown trial fields: {', '.join(sorted(unknown))}")
        d = dict(d)
        for key in ("reference", "tolerance"):
            if key in d:
                d[key] = tuple(d[key])
        d["wrench_pulses"] = tuple(WrenchPulse(**p) for p in d.get("wrench_pulses", ()))
        d["reach"] = tuple(tuple(r) for r in d.get("reach", ()))
        return cls(**d)

    def with_changes(self, **changes: Any) -> TrialSpec:
        """A validated copy with fields replaced."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Suite:
    """A named set of trials and how its comparison figure is drawn."""

    name: str
    description: str
    trials: tuple[TrialSpec, ...]
    figure_rows: tuple[str, ...] | None = None  # label prefixes grouping runs into figure rows
    figure_components: tuple[int, ...] = (0, 1, 2, 3, 4, 5)


PAPER_SIM_RESULTS = {
    ("proposed", 0.05): "converges",
    ("proposed", 0.10): "converges",
    ("proposed", 0.20): "converges",
    ("conventional", 0.05): "steady offset",
    ("conventional", 0.10): "larger steady offset",
    ("conventional", 0.20): "drops the object at 1.94 s",
}


def _paper_sim() -> Suite:
    trials = []
    for mass in (0.05, 0.10, 0.20):
        for controller in CONTROLLERS:
            trials.append(
                TrialSpec(
                    name=f"prism-{mass:.2f}kg-{controller}",
                    scenario="paper-prism",
                    controller=controller,
                    mass=mass,
                    reference=PAPER_SIM_DELTA,
                    duration=10.0,
                    gain_profile="paper_simulation",
                    mass_estimate=0.0,  # the paper's simulation has no weight feed-forward
                    dither=False,
                    tolerance=PAPER_SIM_TOLERANCE,
                    ramp_time=PAPER_SIM_RAMP,
                    friction=PAPER_SIM_FRICTION,
                    label=f"{mass:.2f} kg {controller}",
                    paper=PAPER_SIM_RESULTS[controller, mass],
                    controller_params=dict(PAPER_SIM_CONTROLLER),
                    sim_params=dict(PAPER_SIM_SIM),
                )
            )
    return Suite(
        "paper-sim",
        "The paper's simulation: prism at 0.05 / 0.10 / 0.20 kg, proposed vs conventional, "
        "Δr = (0, −0.01, −0.02, 0, 0, 0), 10 s, the paper's simulation gains.",
        tuple(trials),
        figure_rows=("0.05 kg", "0.10 kg", "0.20 kg"),
    )


EPSILON_SWEEP = (0.032, 0.016, 0.008, 0.004)


def _epsilon_sweep() -> Suite:
    trials = tuple(
        TrialSpec(
            name=f"prism-0.20kg-eps{eps:g}",
            scenario="paper-prism",
            controller="proposed",
            mass=0.20,
            reference=PAPER_SIM_DELTA,
            duration=10.0,
            epsilon=eps,
            gain_profile="paper_simulation",
            tolerance=PAPER_SIM_TOLERANCE,
            ramp_time=PAPER_SIM_RAMP,
            friction=PAPER_SIM_FRICTION,
            label=f"ε = {eps:g}",
            paper="smaller ε: less overshoot, faster settling",
            controller_params=dict(PAPER_SIM_CONTROLLER),
            sim_params=dict(PAPER_SIM_SIM),
        )
        for eps in EPSILON_SWEEP
    )
    return Suite(
        "epsilon-sweep",
        "Proposed controller, prism 0.20 kg, the paper's Δr, gains from the ε rule "
        f"(M̄ = diag(1, 1, 1, .01, .01, .01), K1 = I, K2 = 2.5 I) for ε in {EPSILON_SWEEP}.",
        trials,
        figure_components=(4,),  # the paper's figure: e5, rotation about y
    )


def demo_trials() -> tuple[TrialSpec, ...]:
    """The paper's four hardware demonstrations, in simulation, with the hardware set-up."""
    common: dict[str, Any] = {
        "controller": "proposed",
        "gain_profile": "paper_hardware",
        "mass_estimate": DEMO_MASS_ESTIMATE,
        "dither": DEMO_DITHER,
        "duration": DEMO_DURATION,
        "friction": DEMO_FRICTION,
        "sim_params": DEMO_SIM,
        "controller_params": DEMO_CONTROLLER,
    }
    rotate = ((0.0, 0.0, 0.0, 0.0, 0.0, 0.6), ROTATION_DEMO_TOLERANCE, 3.0)  # Δr, tolerance, ramp [s]
    lift = ((0.0, 0.0, 0.04, 0.0, 0.0, 0.0), TRANSLATION_DEMO_TOLERANCE, 2.0)
    demos = (  # name, scenario, mass [kg], motion, label, the paper's hardware figure
        ("demo1-sphere-0.20kg-rotate", "sphere", 0.20, rotate, "demo 1: sphere 0.20 kg, ψ 0.6 rad", "4.56"),
        ("demo2-cube-0.20kg-rotate", "cube", 0.20, rotate, "demo 2: cube 0.20 kg, ψ 0.6 rad", "2.57"),
        ("demo3-sphere-0.09kg-rotate", "sphere", 0.09, rotate, "demo 3: sphere 0.09 kg, ψ 0.6 rad", "3.74"),
        ("demo4-sphere-0.20kg-translate", "sphere", 0.20, lift, "demo 4: sphere 0.20 kg, z 0.04 m", "3.00"),
    )
    return tuple(
        TrialSpec(
            name=name,
            scenario=scenario,
            mass=mass,
            reference=reference,
            tolerance=tolerance,
            ramp_time=ramp_time,
            label=label,
            paper=f"tolerance reached at {seconds} s (hardware)",
            **common,
        )
        for name, scenario, mass, (reference, tolerance, ramp_time), label, seconds in demos
    )


def _paper_demos() -> Suite:
    return Suite(
        "paper-demos",
        "The paper's four hardware demonstrations in simulation: hardware gains, m̂_o = 0.10 kg, "
        "dither, the paper's tolerances.",
        demo_trials(),
    )


# The task frame's sources (the controller's task_frame parameter): the paper's blind law, and its
# "Extension to Additional Sensing Modalities" with the simulator's tactile and camera models.
TASK_FRAMES = ("fingertips", "contacts", "object_pose")


# Other objects' turns (ours), with the demos' settings: each under the blind law and the camera.
SENSING_OTHER_OBJECTS: tuple[tuple[str, str, float, float], ...] = (
    # (name, scenario, mass [kg], yaw [rad])
    ("cylinder-0.10kg-rotate0.4", "cylinder", 0.10, 0.4),
    ("cube-0.20kg-rotate-0.4", "cube", 0.20, -0.4),
    ("prism-0.10kg-rotate0.3", "paper-prism", 0.10, 0.3),
)
OTHER_OBJECT_FRAMES = ("fingertips", "object_pose")


def _with_frame(spec: TrialSpec, frame: str) -> TrialSpec:
    return replace(
        spec,
        name=f"{spec.name}-{frame}",
        label=f"{spec.name} {frame}",
        paper="",
        controller_params={**spec.controller_params, "task_frame": frame},
    )


def sensing_trials() -> tuple[TrialSpec, ...]:
    """The four demos and a 0.3 kg sphere turn of 0.4 rad under every task frame; other objects' turns.

    In the best-known configuration (the paper-demos suite keeps the paper's gains): what a user's
    `trial --task-frame ...` runs.
    """
    demos = tuple(replace(spec, controller_params=dict(BEST_KNOWN_CONTROLLER)) for spec in demo_trials())
    heavy = replace(
        demos[0],
        name="sphere-0.30kg-rotate0.4",
        mass=0.30,
        reference=(0.0, 0.0, 0.0, 0.0, 0.0, 0.4),
        label="",
        paper="",
    )
    others = tuple(
        replace(demos[0], name=name, scenario=scenario, mass=mass, reference=(0.0,) * 5 + (yaw,), label="", paper="")
        for name, scenario, mass, yaw in SENSING_OTHER_OBJECTS
    )
    return tuple(_with_frame(spec, frame) for spec in (*demos, heavy) for frame in TASK_FRAMES) + tuple(
        _with_frame(spec, frame) for spec in others for frame in OTHER_OBJECT_FRAMES
    )


def _sensing() -> Suite:
    trials = sensing_trials()
    return Suite(
        "sensing",
        "The paper's four demos and a 0.3 kg sphere turn of 0.4 rad under each task frame, in the best-known "
        "configuration: fingertips (blind), "
        "tactile contacts, a camera's object pose (30 Hz, 30 ms late, 1 mm / 0.01 rad noise); other objects' "
        "turns (cylinder, cube, prism) under fingertips and object_pose.",
        trials,
        figure_rows=tuple(dict.fromkeys(spec.label.rsplit(" ", 1)[0] for spec in trials)),
    )


SUITES: dict[str, Suite] = {s.name: s for s in (_paper_sim(), _epsilon_sweep(), _paper_demos(), _sensing())}


def get_suite(name: str) -> Suite:
    """The named suite; ValueError listing the known names otherwise."""
    try:
        return SUITES[name]
    except KeyError:
        raise ValueError(f"unknown suite {name!r}; known: {', '.join(SUITES)}") from None
