"""The pybullet world: the hand fixed at the origin (world frame = palm frame) and one object.

Pure Python (no rclpy): usable from a script, a test or the simulator node. One control tick is
``substeps`` physics steps of ``physics_step`` seconds; the 16 joint torques of a tick are clipped
to the actuator limit and re-applied before every physics step (pybullet's TORQUE_CONTROL lasts one
step). Joint viscous friction -b·q̇ (the paper's b = 0.001 N·m·s/rad) is applied as a torque;
optional Coulomb/static friction is pybullet's velocity motor with target 0 and a force limit of
the friction torque, which sticks a joint until the applied torque exceeds it.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike

from allegro_description.geometry import FINGERTIP_RADIUS, TORQUE_LIMIT
from allegro_description.hand import JointReading
from allegro_description.joints import FINGERS, FINGERTIP_LINKS, JOINT_NAMES, NUM_JOINTS
from allegro_description.timing import CONTROL_PERIOD_NS
from blindgrasp_sim.physics import planner
from blindgrasp_sim.physics.grasp import GRASP_FINGERS, GraspPlan, euler_beta, solve_grasp
from blindgrasp_sim.physics.kinematics import fingertip_positions
from blindgrasp_sim.physics.objects import ObjectSpec
from blindgrasp_sim.physics.pregrasp import DEFAULT_DISTANCE, PreGrasp, pregrasp
from blindgrasp_sim.physics.scenarios import Scenario
from blindgrasp_sim.physics.urdf import hand_urdf

MAX_IK_RESIDUAL = 5e-4  # m a formed grasp's tip centre may miss its target
MIN_MOTION_MARGIN = 0.1  # rad a grasp's joints should keep inside their limits along its reach motions
MIN_LIMIT_MARGIN = 0.02  # rad inside the joint limits that a grasp posture should keep
# How a reset starts: "grasp", the grasp formed (tips on the object) and the object handed over
# hold_time later; "open", the hand open at the pre-grasp posture (pregrasp.py) and the object in
# its fixture until release() (a grasp reported, or asked for), then handed over hold_time later.
STARTS = ("grasp", "open")
# Formed grasps by (object, grasp spec, tip radius, clearance): planning takes seconds, and a plan
# depends on nothing else (not on gravity, friction or time step), so worlds share them.
_PLANS: dict[tuple[object, ...], GraspPlan] = {}


@dataclass(frozen=True)
class PhysicsSettings:
    """Physics parameters of the world; the defaults are the paper's set-up."""

    physics_step: float = 0.001  # s, one pybullet step
    substeps: int = 3  # physics steps per control tick: 3 x 1 ms = the 3 ms tick
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  # m/s², palm frame
    viscous_friction: float = 0.001  # N·m·s/rad, the paper's τ = -0.001 q̇
    coulomb_friction: float = 0.0  # N·m, static/Coulomb joint friction (0 = none)
    torque_limit: float = TORQUE_LIMIT  # N·m per joint, whatever the command says
    # Reflected motor/gear inertia about each joint axis [kg·m²], one value or 16 (driver order);
    # pybullet has none, so it is added to the child link's inertia (urdf.py). 0 = bare links.
    joint_armature: tuple[float, ...] = (0.0,)
    tip_radius: float = FINGERTIP_RADIUS  # m
    tip_friction: float = 1.0  # pybullet multiplies it with the object's
    # The Allegro's soft fingertips touch with a patch, not a point: resistance to rolling and to
    # spinning about the normal, as a lever arm [m] times the normal force (Bullet's rolling and
    # spinning friction). Without it (point contacts) an object on flat faces rolls out of a
    # virtual-frame grasp: the frame sees the tips, not the object turning on them.
    tip_rolling_friction: float = 0.002
    tip_spinning_friction: float = 0.005
    solver_iterations: int = 50
    drop_distance: float = 0.05  # m the object may move relative to the grasping tips after release
    drop_min_contacts: int = 2  # fewer fingertips on the object than this ...
    drop_contact_time: float = 0.1  # ... for this long [s] is a drop
    link_clearance: float = 0.001  # m a formed grasp keeps between non-tip links and the object
    release_time: float = 0.1  # s at the end of the hold over which the hold's force limit ramps to 0
    release_force: float = 20.0  # N, the hold's force limit when the ramp starts

    def __post_init__(self) -> None:
        numbers = [
            self.physics_step,
            *self.gravity,
            self.viscous_friction,
            self.coulomb_friction,
            self.torque_limit,
            self.tip_rolling_friction,
            self.tip_spinning_friction,
        ]
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError("physics settings must be finite")
        armature = tuple(float(v) for v in np.atleast_1d(np.asarray(self.joint_armature, dtype=float)))
        if len(armature) not in (1, NUM_JOINTS) or not all(math.isfinite(v) and v >= 0.0 for v in armature):
            raise ValueError(f"joint_armature needs 1 or {NUM_JOINTS} finite values >= 0 [kg m²], got {armature}")
        object.__setattr__(self, "joint_armature", armature)
        if not 0.0 < self.physics_step <= 0.001:
            raise ValueError(f"physics_step must be in (0, 0.001] s, got {self.physics_step}")
        if self.substeps < 1 or abs(self.substeps * self.physics_step - CONTROL_PERIOD_NS * 1e-9) > 1e-9:
            raise ValueError("substeps x physics_step must equal the 3 ms control tick")
        if self.viscous_friction < 0 or self.coulomb_friction < 0 or self.torque_limit <= 0:
            raise ValueError("friction must be >= 0 and torque_limit > 0")
        if min(self.tip_rolling_friction, self.tip_spinning_friction, self.tip_friction) < 0:
            raise ValueError("tip friction coefficients must be >= 0")
        if not (math.isfinite(self.release_time) and self.release_time >= 0 and self.release_force > 0):
            raise ValueError("release_time must be >= 0 and release_force > 0")


@dataclass
class ContactInfo:
    """Contact of one fingertip with the object."""

    finger: str
    in_contact: bool = False
    normal_force: float = 0.0  # N
    slip_speed: float = 0.0  # m/s, tangential relative speed at the contact
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # mean contact point [m]


@dataclass
class ObjectInfo:
    """Ground truth of the object (palm frame)."""

    position: np.ndarray  # centre of mass [m]
    orientation: np.ndarray  # quaternion x, y, z, w
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    held: bool
    dropped: bool
    drop_time: float  # s, -1 if not dropped
    contacts: int


class World:
    """Hand + object in a headless pybullet client of its own; a ``Hand`` (read the joints, write torques)."""

    def __init__(self, settings: PhysicsSettings | None = None) -> None:
        """A world with the hand only; ``reset`` adds a scenario's object."""
        self.settings = settings or PhysicsSettings()
        self._planner: World | None = None  # a second client for grasp planning, made on first use
        self.client = p.connect(p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="blindgrasp_sim_")
        self.hand = -1
        self.joint_ids: list[int] = []
        self.tip_links: dict[str, int] = {}
        self.non_tip_links: list[int] = []
        self.obj: int | None = None
        self.scenario: Scenario | None = None
        self.plan: GraspPlan | None = None
        self._constraint: int | None = None
        self.start = "grasp"
        self.pregrasp: PreGrasp | None = None  # the open start's posture (start "open" only)
        self._release_at: float | None = None  # s when the hold ends; None: until release() is called
        self.tick = 0
        self.applied_effort = np.zeros(NUM_JOINTS)
        self._wrench: tuple[np.ndarray, np.ndarray] | None = None
        self._wrench_until = 0.0
        self._release_offset = np.zeros(3)
        self._few_contacts_since: float | None = None
        self.dropped = False
        self.drop_time = -1.0
        self._contacts: list[ContactInfo] = [ContactInfo(f) for f in FINGERS]
        self._object_spec: ObjectSpec | None = None
        self._build(None)

    # -- set-up ------------------------------------------------------------------------------

    def _build(self, obj: ObjectSpec | None) -> None:
        # A fresh pybullet world for every object. pybullet caches a URDF's shapes by file name,
        # so each object's URDF gets a name of its own (its content hash).
        p.resetSimulation(physicsClientId=self.client)
        self._constraint = None
        s = self.settings
        p.setTimeStep(s.physics_step, physicsClientId=self.client)
        p.setGravity(*s.gravity, physicsClientId=self.client)
        p.setPhysicsEngineParameter(numSolverIterations=s.solver_iterations, physicsClientId=self.client)
        hand_path = os.path.join(self._tmp.name, "allegro_hand_right.urdf")
        with open(hand_path, "w") as handle:
            handle.write(hand_urdf(tip_radius=s.tip_radius, torque_limit=s.torque_limit, armature=s.joint_armature))
        self.hand = p.loadURDF(
            hand_path,
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=self.client,
        )
        by_name = {}
        for j in range(p.getNumJoints(self.hand, physicsClientId=self.client)):
            info = p.getJointInfo(self.hand, j, physicsClientId=self.client)
            by_name[info[1].decode()] = j
            by_name["link:" + info[12].decode()] = j
        self.joint_ids = [by_name[name] for name in JOINT_NAMES]
        self.tip_links = {f: by_name["link:" + FINGERTIP_LINKS[f]] for f in FINGERS}
        tip_ids = set(self.tip_links.values())
        self.non_tip_links = [-1] + [
            j for j in range(p.getNumJoints(self.hand, physicsClientId=self.client)) if j not in tip_ids
        ]
        for link in self.tip_links.values():
            p.changeDynamics(
                self.hand,
                link,
                lateralFriction=s.tip_friction,
                spinningFriction=s.tip_spinning_friction,
                rollingFriction=s.tip_rolling_friction,
                physicsClientId=self.client,
            )
        self._set_joint_friction_motors()
        self.obj = None
        if obj is not None:
            text = obj.urdf()
            path = os.path.join(self._tmp.name, f"object_{hashlib.sha1(text.encode()).hexdigest()[:16]}.urdf")
            with open(path, "w") as handle:
                handle.write(text)
            self.obj = p.loadURDF(path, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.client)
            p.changeDynamics(
                self.obj,
                -1,
                lateralFriction=obj.friction,
                spinningFriction=obj.spinning_friction,
                rollingFriction=obj.rolling_friction,
                physicsClientId=self.client,
            )
        self._object_spec = obj

    def _set_joint_friction_motors(self) -> None:
        # Default velocity motors off (force 0), or a static-friction motor when Coulomb friction is set.
        p.setJointMotorControlArray(
            self.hand,
            self.joint_ids,
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0] * NUM_JOINTS,
            forces=[self.settings.coulomb_friction] * NUM_JOINTS,
            physicsClientId=self.client,
        )

    @property
    def time(self) -> float:
        """Simulated time [s] of the current tick."""
        return self.tick * CONTROL_PERIOD_NS * 1e-9

    @property
    def time_ns(self) -> int:
        """Simulated time [ns], exact: tick x 3 ms."""
        return self.tick * CONTROL_PERIOD_NS

    @property
    def held(self) -> bool:
        """The object is still fixed by the start-up hold."""
        return self._constraint is not None

    @property
    def object_spec(self) -> ObjectSpec:
        """The object in the world (the scenario's, with its mass and friction overrides)."""
        if self._object_spec is None:
            raise RuntimeError("no object: reset to a scenario first")
        return self._object_spec

    def plan_grasp(self, scenario: Scenario) -> GraspPlan:
        """Form the scenario's grasp (grasp.py) and check it against the real collision shapes.

        Every candidate pinch tilt is solved (at the scenario's placement, if it has one); of those
        whose tips reach the surface (IK residual <= MAX_IK_RESIDUAL) and whose non-tip links and
        palm keep link_clearance from the object, the winner makes the most of the scenario's reach
        motions with MIN_MOTION_MARGIN to spare (the fingers within their limits and their links
        off the object, grasp.motion_margin), then keeps MIN_LIMIT_MARGIN inside the joint limits
        in the grasp itself, then has the largest |φ| (the farthest from the Euler singularity).
        Cached.
        """
        key = (scenario.object, scenario.grasp, self.settings.tip_radius, self.settings.link_clearance)
        if key in _PLANS:
            return _PLANS[key]
        disk_key = planner.cache_key(*key)
        cached = planner.load_plan(disk_key)
        if cached is not None:
            _PLANS[key] = cached
            return cached
        failures = []
        best: GraspPlan | None = None
        best_score: tuple[int, bool, float] | None = None
        perfect = (len(scenario.grasp.reach), True)
        # Largest |φ| first: a candidate that makes every motion with the posture margin cannot be
        # beaten by the smaller tilts after it (planning them all takes seconds per object).
        for tilt in sorted(scenario.grasp.tilts, key=lambda t: -abs(t)):
            plan = solve_grasp(scenario.object, scenario.grasp, tilt, self.settings.tip_radius)
            if plan.residual > MAX_IK_RESIDUAL:
                failures.append(f"tilt {tilt:+.2f}: unreachable ({plan.residual * 1e3:.1f} mm)")
                continue
            # Checked in a pybullet client of its own: a failed plan leaves this world untouched.
            if self._planner is None:
                self._planner = World(self.settings)
            self._planner._place(scenario, plan)
            clearance = self._planner.link_clearance()
            if clearance < self.settings.link_clearance:
                failures.append(f"tilt {tilt:+.2f}: a link is {clearance * 1e3:.1f} mm from the object")
                continue
            score = (plan.reachable(MIN_MOTION_MARGIN), plan.limit_margin >= MIN_LIMIT_MARGIN, abs(tilt))
            if best_score is None or score > best_score:
                best, best_score = plan, score
            if score[:2] == perfect:
                break
        reach = scenario.grasp.reach
        if reach and (best is None or not planner.perfect(best, len(reach), 0.0)):
            # The scenario's own grasp does not make every motion: search where to put the object.
            for plan in planner.search_placement(scenario.object, scenario.grasp, self.settings.tip_radius):
                if best is not None and planner.score(plan) <= planner.score(best):
                    break
                if self._planner is None:
                    self._planner = World(self.settings)
                self._planner._place(scenario, plan)
                if self._planner.link_clearance() >= self.settings.link_clearance:
                    best = plan
                    break
        if best is None:
            raise RuntimeError(f"no grasp found for scenario {scenario.name!r}: " + "; ".join(failures))
        _PLANS[key] = best
        planner.save_plan(disk_key, best)
        return best

    def unreachable_motions(self, plan: GraspPlan | None = None) -> list[str]:
        """The planned grasp's reach motions it cannot make to the end (empty: every one), as text."""
        plan = plan or self.plan
        if plan is None or self.scenario is None:
            return []
        return [
            f"Δr {list(motion)} blocked {-margin:.0%} of the way short of its end"
            for motion, margin in zip(self.scenario.grasp.reach, plan.motion_margins, strict=False)
            if margin < 0.0
        ]

    def _place(self, scenario: Scenario, plan: GraspPlan) -> None:
        if self.obj is None or self._object_spec != scenario.object:
            self._build(scenario.object)
        self.scenario = scenario
        self.set_joint_positions(plan.q_contact)
        R = plan.object_rotation
        orientation = _quaternion(R)
        com = plan.object_position + R @ np.asarray(scenario.object.com_offset)
        p.resetBasePositionAndOrientation(self.obj, com.tolist(), orientation.tolist(), physicsClientId=self.client)
        p.resetBaseVelocity(self.obj, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        p.performCollisionDetection(physicsClientId=self.client)

    def reset(
        self, scenario: Scenario, *, start: str = "grasp", pregrasp_distance: float = DEFAULT_DISTANCE
    ) -> GraspPlan:
        """Start a scenario at time 0, the object fixed by a constraint (its fixture).

        start "grasp": the grasp formed, the object handed over at hold_time. start "open": the hand
        at the plan's pre-grasp posture (tips backed off pregrasp_distance, pregrasp.py), the object
        where the plan puts it, held until release(). RuntimeError if no grasp can be formed, ValueError
        for a bad start or distance; the world is then unchanged.
        """
        if start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {start!r}")
        plan = self.plan_grasp(scenario)
        opened = pregrasp(plan, pregrasp_distance) if start == "open" else None
        if self._constraint is not None:
            p.removeConstraint(self._constraint, physicsClientId=self.client)
            self._constraint = None
        self.plan = plan
        self.start = start
        self.pregrasp = opened
        self._place(scenario, plan)
        if opened is not None:
            self.set_joint_positions(opened.q)
            p.performCollisionDetection(physicsClientId=self.client)
        pos, orn = p.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
        self._constraint = p.createConstraint(
            self.obj, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], pos, [0, 0, 0, 1], orn,
            physicsClientId=self.client,
        )  # fmt: skip
        p.changeConstraint(self._constraint, maxForce=1e4, physicsClientId=self.client)
        self.tick = 0
        self.applied_effort = np.zeros(NUM_JOINTS)
        self._wrench = None
        self._release_offset = np.zeros(3)
        self._few_contacts_since = None
        self.dropped = False
        self.drop_time = -1.0
        self._release_at = None
        if start == "grasp":
            self.release(0.0 if scenario.hold_time <= 0.0 else scenario.hold_time)
        self._update_contacts()
        return plan

    @property
    def release_time(self) -> float | None:
        """When the start-up hold ends [s of world time]; None: not yet asked (the open start before release())."""
        return self._release_at

    def release(self, delay: float | None = None) -> float | None:
        """Let the fixture go `delay` seconds from now (None: the scenario's hold_time), with the soft ramp.

        The last release_time of the delay ramps the hold's force limit down (_ramp_hold). An earlier
        release already asked for stands; returns when the hold ends (None if the object is not held).
        """
        if self._constraint is None:
            return None
        if delay is None:
            delay = self.scenario.hold_time if self.scenario is not None else 0.0
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f"the release delay must be finite and >= 0 s, got {delay}")
        at = self.time + delay
        if self._release_at is None or at < self._release_at:
            self._release_at = at
        if self._release_at - self.time <= 1e-12:
            self._release()
        return self._release_at

    def _ramp_hold(self) -> None:
        # A soft hand-over: in the last release_time of the hold the constraint's force limit falls
        # linearly to zero, so the squeeze takes the object over without a jump at release.
        if self._release_at is None:
            return  # the open start's fixture: held until release() is called
        remaining = self._release_at - self.time
        if remaining <= 1e-12:
            self._release()
        elif remaining < self.settings.release_time:
            force = self.settings.release_force * remaining / self.settings.release_time
            p.changeConstraint(self._constraint, maxForce=force, physicsClientId=self.client)

    def _release(self) -> None:
        if self._constraint is not None:
            p.removeConstraint(self._constraint, physicsClientId=self.client)
            self._constraint = None
        self._release_offset = self._offset_from_tips()

    def _offset_from_tips(self) -> np.ndarray:
        # Object centre of mass relative to the centroid of the grasping tips: it stays put while
        # the hand carries the object, and grows when the object leaves the hand.
        pos, _ = p.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
        tips = self.fingertip_positions()[[FINGERS.index(f) for f in GRASP_FINGERS]]
        return np.asarray(pos) - tips.mean(axis=0)

    def set_joint_positions(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Teleport the hand joints (set-up and tests only)."""
        qd = np.zeros(NUM_JOINTS) if qd is None else qd
        for j, angle, rate in zip(self.joint_ids, q, qd, strict=True):
            p.resetJointState(self.hand, j, float(angle), float(rate), physicsClientId=self.client)

    # -- stepping ----------------------------------------------------------------------------

    def apply_wrench(self, force: np.ndarray, torque: np.ndarray, duration: float) -> None:
        """External wrench at the object's centre of mass (palm frame) for duration [s] of sim time."""
        force, torque = np.asarray(force, dtype=float), np.asarray(torque, dtype=float)
        if (
            force.shape != (3,)
            or torque.shape != (3,)
            or not (np.all(np.isfinite(force)) and np.all(np.isfinite(torque)))
        ):
            raise ValueError("wrench needs finite 3-vectors")
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration must be finite and > 0, got {duration}")
        if self.obj is None:
            raise RuntimeError("no object: reset to a scenario first")
        self._wrench = (force, torque)
        self._wrench_until = self.time + duration

    def write(self, effort: ArrayLike) -> np.ndarray:
        """Hand.write: one control tick with the 16 joint torques [N·m] held for every physics substep.

        Returns the torques applied (within the torque limit); ValueError for a wrong shape or a
        non-finite value, before anything moves.
        """
        effort = np.asarray(effort, dtype=float)
        if effort.shape != (NUM_JOINTS,) or not np.all(np.isfinite(effort)):
            raise ValueError(f"effort must be {NUM_JOINTS} finite values")
        s = self.settings
        self.applied_effort = np.clip(effort, -s.torque_limit, s.torque_limit)
        for _ in range(s.substeps):
            states = p.getJointStates(self.hand, self.joint_ids, physicsClientId=self.client)
            qd = np.fromiter((st[1] for st in states), float, NUM_JOINTS)
            torque = self.applied_effort - s.viscous_friction * qd
            p.setJointMotorControlArray(
                self.hand, self.joint_ids, p.TORQUE_CONTROL, forces=torque.tolist(), physicsClientId=self.client
            )
            if self._wrench is not None and self.obj is not None:
                pos, _ = p.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
                p.applyExternalForce(
                    self.obj, -1, self._wrench[0].tolist(), pos, p.WORLD_FRAME, physicsClientId=self.client
                )
                p.applyExternalTorque(
                    self.obj, -1, self._wrench[1].tolist(), p.WORLD_FRAME, physicsClientId=self.client
                )
            p.stepSimulation(physicsClientId=self.client)
        self.tick += 1
        if self._wrench is not None and self.time >= self._wrench_until - 1e-12:
            self._wrench = None
        if self._constraint is not None and self.scenario is not None:
            self._ramp_hold()
        self._update_contacts()
        self._update_drop()
        return self.applied_effort.copy()

    # -- state -------------------------------------------------------------------------------

    def read(self, timeout: float = 0.0) -> JointReading:
        """Hand.read: the joints now (simulated time, driver order); never waits (timeout unused)."""
        del timeout
        states = p.getJointStates(self.hand, self.joint_ids, physicsClientId=self.client)
        q = np.fromiter((st[0] for st in states), float, NUM_JOINTS)
        qd = np.fromiter((st[1] for st in states), float, NUM_JOINTS)
        return JointReading(self.time, q, qd, self.applied_effort.copy())

    def fingertip_positions(self) -> np.ndarray:
        """(4, 3) tip-sphere centres from pybullet, fingers index, middle, ring, thumb."""
        return np.array(
            [
                p.getLinkState(self.hand, self.tip_links[f], computeForwardKinematics=1, physicsClientId=self.client)[4]
                for f in FINGERS
            ]
        )

    def fingertip_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(4, 3) origins and (4, 3, 3) rotations (columns: the axes) of the link_*_tip frames, palm frame.

        The fingertip frame of TactileContact: origin at the tip-sphere centre, axes of the distal link.
        """
        links = [self.tip_links[f] for f in FINGERS]
        states = p.getLinkStates(self.hand, links, computeForwardKinematics=1, physicsClientId=self.client)
        positions = np.array([state[4] for state in states])
        rotations = np.array([p.getMatrixFromQuaternion(state[5], physicsClientId=self.client) for state in states])
        return positions, rotations.reshape(len(FINGERS), 3, 3)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the object's frame in the palm frame: (its geometric centre [m], quaternion x, y, z, w).

        object_state() gives the centre of mass; the two differ by the scenario's com_offset.
        """
        if self.obj is None or self._object_spec is None:
            raise RuntimeError("no object: reset to a scenario first")
        com, orn = p.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
        R = np.reshape(p.getMatrixFromQuaternion(orn, physicsClientId=self.client), (3, 3))
        return np.asarray(com) - R @ np.asarray(self._object_spec.com_offset), np.asarray(orn)

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """Joint torques [N·m] that hold the hand still at q under this world's gravity."""
        tau = p.calculateInverseDynamics(
            self.hand, list(map(float, q)), [0.0] * NUM_JOINTS, [0.0] * NUM_JOINTS, physicsClientId=self.client
        )
        return np.asarray(tau)

    def contacts(self) -> list[ContactInfo]:
        """Per fingertip (index, middle, ring, thumb): contact with the object."""
        return self._contacts

    def object_state(self) -> ObjectInfo:
        """Ground truth of the object."""
        if self.obj is None:
            raise RuntimeError("no object: reset to a scenario first")
        pos, orn = p.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
        lin, ang = p.getBaseVelocity(self.obj, physicsClientId=self.client)
        return ObjectInfo(
            position=np.asarray(pos),
            orientation=np.asarray(orn),
            linear_velocity=np.asarray(lin),
            angular_velocity=np.asarray(ang),
            held=self.held,
            dropped=self.dropped,
            drop_time=self.drop_time,
            contacts=sum(c.in_contact for c in self._contacts),
        )

    def link_clearance(self) -> float:
        """Smallest distance [m] between a non-tip hand link (palm included) and the object."""
        closest = 1.0
        for link in self.non_tip_links:
            points = p.getClosestPoints(self.hand, self.obj, 0.05, linkIndexA=link, physicsClientId=self.client)
            for pt in points:
                closest = min(closest, pt[8])
        return closest

    def virtual_frame_beta(self) -> float:
        """β of the controller's XYZ Euler angles for the current tips (singular at |β| = π/2)."""
        tips = fingertip_positions(self.read().position)
        return euler_beta(tips[[FINGERS.index(f) for f in GRASP_FINGERS]])

    def _update_contacts(self) -> None:
        if self.obj is None:
            return
        obj_pos, _ = p.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
        obj_lin, obj_ang = p.getBaseVelocity(self.obj, physicsClientId=self.client)
        obj_pos, obj_lin, obj_ang = np.asarray(obj_pos), np.asarray(obj_lin), np.asarray(obj_ang)
        result = []
        for f in FINGERS:
            link = self.tip_links[f]
            points = p.getContactPoints(self.hand, self.obj, linkIndexA=link, physicsClientId=self.client)
            info = ContactInfo(f)
            if points:
                state = p.getLinkState(self.hand, link, computeLinkVelocity=1, physicsClientId=self.client)
                tip_pos, tip_lin, tip_ang = np.asarray(state[0]), np.asarray(state[6]), np.asarray(state[7])
                force, slip, where = 0.0, 0.0, np.zeros(3)
                for pt in points:
                    on_tip, on_obj, normal = np.asarray(pt[5]), np.asarray(pt[6]), np.asarray(pt[7])
                    v_tip = tip_lin + np.cross(tip_ang, on_tip - tip_pos)
                    v_obj = obj_lin + np.cross(obj_ang, on_obj - obj_pos)
                    rel = v_tip - v_obj
                    tangential = rel - (rel @ normal) * normal
                    force += pt[9]
                    slip = max(slip, float(np.linalg.norm(tangential)))
                    where += 0.5 * (on_tip + on_obj)
                info = ContactInfo(f, True, float(force), slip, where / len(points))
            result.append(info)
        self._contacts = result

    def _update_drop(self) -> None:
        if self.dropped or self.held or self.obj is None:
            return
        s = self.settings
        touching = sum(c.in_contact for c in self._contacts)
        if touching < s.drop_min_contacts:
            if self._few_contacts_since is None:
                self._few_contacts_since = self.time
        else:
            self._few_contacts_since = None
        moved = float(np.linalg.norm(self._offset_from_tips() - self._release_offset))
        lost = (
            self._few_contacts_since is not None and self.time - self._few_contacts_since >= s.drop_contact_time - 1e-12
        )
        if moved > s.drop_distance or lost:
            self.dropped = True
            self.drop_time = self.time if moved > s.drop_distance else self._few_contacts_since

    def close(self) -> None:
        """Disconnect the pybullet client and remove the generated URDFs."""
        if self._planner is not None:
            self._planner.close()
            self._planner = None
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1
        self._tmp.cleanup()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> quaternion (x, y, z, w)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)
