"""A trial in one process without ROS: the simulator's World and the controller's law in lockstep.

The same TrialSpec, the same parameter mapping (runner.sim_parameters / runner.controller_parameters
over the nodes' defaults: blindgrasp_sim.parameters, blindgrasp_controller.params), the same
protocol (protocol.run_protocol) and the same metrics (metrics.compute_metrics on a TrialData) as
a recorded ROS trial; no bag, no processes. `sweep` runs its trials this way.

The simulator node's sensor models (blindgrasp_sim.physics.sensors, the same parameters and seed)
feed the law as the controller node's callbacks do: each tick, before the joint state, the pose
samples due then and the tactile reading, offered only to the task frame that uses them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from blindgrasp_controller.law.controller import Mode
from blindgrasp_trials.analysis.metrics import MetricsConfig, compute_metrics
from blindgrasp_trials.bags.trialdata import ContactSeries, ControllerSeries, JointSeries, ObjectSeries, TrialData
from blindgrasp_trials.campaigns.suites import TrialSpec, WrenchPulse
from blindgrasp_trials.orchestration.protocol import PREGRASP_POSTURE, ProtocolState, run_protocol
from blindgrasp_trials.orchestration.runner import controller_parameters, grasp_metadata, sim_parameters


class SensorFeed:
    """The simulator node's object-pose and tactile models on a World, offered to a law like the controller node.

    Both models run every tick whatever the task frame (their noise streams then match the
    simulator node's); a law gets the pose samples under ``object_pose`` and the contacts under
    ``contacts`` only, as the node's callbacks do.
    """

    def __init__(self, sim_params: dict[str, Any], law: Any) -> None:
        from blindgrasp_sim.physics.sensors import sensor_models  # noqa: PLC0415 - pybullet side only when used

        self.pose_sensor, self.tactile_sensor = sensor_models(sim_params)
        self.law = law
        self.pose_refused = 0
        self.contacts_refused = 0

    def feed(self, world: Any) -> None:
        """The sensors on the world's current tick (call before the law's step of that tick)."""
        from blindgrasp_controller.law.task_frame import contact_arrays  # noqa: PLC0415

        source = self.law.config.task_frame
        if self.pose_sensor.enabled:
            position, quaternion = world.object_pose()
            for sample in self.pose_sensor.update(world.time_ns, position, quaternion):
                if source == "object_pose" and self.law.offer_object_pose(
                    sample.stamp_ns * 1e-9, sample.position, sample.quaternion
                ):
                    self.pose_refused += 1
        if self.tactile_sensor is not None:
            readings = self.tactile_sensor.measure(world.contacts(), *world.fingertip_frames())
            if source != "contacts":
                return
            points, valid, reason = contact_arrays((r.finger, r.valid, r.point) for r in readings)
            if reason:
                self.law.refuse_contacts(reason)
            else:
                reason = self.law.offer_contacts(world.time, points, valid)
            self.contacts_refused += bool(reason)


class InProcessHand:
    """The protocol's TrialHand on a World and a controller law in this process (recording every tick)."""

    def __init__(self, spec: TrialSpec, scenario: Any = None) -> None:
        """scenario: a blindgrasp_sim Scenario to run instead of the spec's (a study's variant of it)."""
        from blindgrasp_controller.law import make_controller  # noqa: PLC0415 - pybullet/law only when used
        from blindgrasp_controller.params import config_from, defaults, model_from  # noqa: PLC0415
        from blindgrasp_sim.parameters import physics_settings, start_arguments, start_scenario  # noqa: PLC0415
        from blindgrasp_sim.physics import World  # noqa: PLC0415
        from blindgrasp_sim.physics.pregrasp import GraspWatch  # noqa: PLC0415

        self.spec = spec
        self.sim_params = sim_parameters(spec)
        values = defaults()
        values.update(controller_parameters(spec))
        self.controller_params = values
        self.world = World(physics_settings(self.sim_params))
        self.scenario = scenario if scenario is not None else start_scenario(self.sim_params)
        self.plan = self.world.reset(self.scenario, **start_arguments(self.sim_params))
        config = config_from(values)
        if self.world.pregrasp is not None:  # the open start: the controller's table gets the pre-grasp
            config = dataclasses.replace(config, postures={**config.postures, PREGRASP_POSTURE: self.world.pregrasp.q})
        self.law = make_controller(values["controller"], config, model_from(values))
        self.torque_limit = float(values.get("torque_limit", 0.65))
        self.grasp_watch = GraspWatch()  # the simulator node's rule for the open start's fixture
        self.last_event = ""
        self.sensors = SensorFeed(self.sim_params, self.law)
        self.task_frame_ticks: dict[str, int] = {}  # cycles per source of x actually used (after fallbacks)
        self._rows: dict[str, list[Any]] = {k: [] for k in ROW_KEYS}
        self._effort = np.zeros(16)
        self.info: Any = None  # the law's latest StepInfo
        self._answer()

    # -- recording ---------------------------------------------------------------------------------

    def _answer(self) -> None:
        """The controller's answer to the current tick's joint state, recorded with the world's state."""
        t = self.world.time
        self.sensors.feed(self.world)
        reading = self.world.read()
        q, qd, applied = reading.position, reading.velocity, reading.effort
        effort, info = self.law.step(t, q, qd)
        self._effort = effort
        self.info = info
        if info.event:
            self.last_event = info.event
        took = self.grasp_watch.update(int(info.mode), info.event)
        if took and self.world.start == "open" and self.world.release_time is None:
            self.world.release(None)  # the fixture lets go hold_time from now (a no-op once free)
        self.task_frame_ticks[info.task_frame] = self.task_frame_ticks.get(info.task_frame, 0) + 1
        o = self.world.object_state()
        contacts = self.world.contacts()
        r = self._rows
        r["t"].append(t)
        r["q"].append(q)
        r["qd"].append(qd)
        r["applied"].append(applied)
        r["effort"].append(effort)
        r["x"].append(info.x)
        r["reference"].append(info.reference)
        r["goal"].append(info.reference_goal)
        r["tolerance"].append(info.tolerance)
        r["saturated"].append(info.saturated)
        r["mode"].append(int(info.mode))
        r["x_initial"].append(info.x_initial)
        r["attitude_base"].append(self.law.attitude_quaternion)
        r["position"].append(o.position)
        r["quaternion"].append(o.orientation)
        r["held"].append(o.held)
        r["dropped"].append(o.dropped)
        r["drop_time"].append(o.drop_time)
        r["contacts"].append(o.contacts)
        r["in_contact"].append([c.in_contact for c in contacts])
        r["normal_force"].append([c.normal_force for c in contacts])
        r["slip_speed"].append([c.slip_speed for c in contacts])

    def _tick(self) -> None:
        self.world.write(self._effort)
        self._answer()

    # -- TrialHand ---------------------------------------------------------------------------------

    def pause(self) -> None:
        pass  # time advances only when this hand steps

    def wait_for_controller(self) -> None:
        pass  # the law answered the first state in __init__

    def hold(self) -> None:
        ok, message = self.law.set_mode(Mode.HOLD, reset_integrator=True)
        if not ok:
            raise RuntimeError(f"the controller refused HOLD: {message}")

    def posture(self, name: str) -> None:
        ok, message = self.law.set_mode(Mode.POSTURE, posture=name)
        if not ok:
            raise RuntimeError(f"the controller refused POSTURE {name!r}: {message}")

    def grasp(self) -> None:
        ok, message = self.law.set_mode(Mode.GRASP)
        if not ok:
            raise RuntimeError(f"the controller refused GRASP: {message}")

    def controller_mode(self) -> tuple[int, str]:
        return int(self.law.mode), self.last_event

    def step(self) -> bool:
        self._tick()
        return self.world.held

    def sim_time(self) -> float:
        return self.world.time

    def set_reference(self, spec: TrialSpec) -> tuple[list[float], list[float]]:
        result = self.law.set_reference(0, spec.reference[:3], spec.reference[3:], spec.tolerance, spec.ramp_time)
        if not result.accepted:
            raise RuntimeError(f"the controller refused the reference: {result.message}")
        return list(map(float, result.reference_goal)), list(map(float, result.tolerance))

    def track(self) -> None:
        ok, message = self.law.set_mode(Mode.TRACK)
        if not ok:
            raise RuntimeError(f"the controller refused TRACK: {message}")

    def dropped(self) -> bool:
        return bool(self.world.dropped)

    def apply_wrench(self, pulse: WrenchPulse) -> None:
        self.world.apply_wrench(np.asarray(pulse.force), np.asarray(pulse.torque), pulse.duration)

    def run(self, until: float, stop: Callable[[float], bool], exact: bool) -> None:
        while self.world.time < until - 1e-9 and not stop(self.world.time):
            self._tick()

    # -- results -----------------------------------------------------------------------------------

    def trial_data(self, metadata: dict[str, Any]) -> TrialData:
        """What a bag of this run would hold, as the metrics read it."""
        a = {k: np.asarray(v) for k, v in self._rows.items()}
        n = a["t"].size
        t = a["t"].astype(float)
        return TrialData(
            controller=ControllerSeries(
                t=t,
                x=a["x"],
                reference=a["reference"],
                reference_goal=a["goal"],
                tolerance=a["tolerance"],
                saturated=a["saturated"].astype(bool),
                mode=a["mode"].astype(np.uint8),
                x_initial=a["x_initial"],
                attitude_base=a["attitude_base"],
                cycle=np.arange(n, dtype=np.int64),
            ),
            joints=JointSeries(t=t, position=a["q"], velocity=a["qd"], effort=a["applied"]),
            commands=JointSeries(t=t, position=np.zeros((n, 0)), velocity=np.zeros((n, 0)), effort=a["effort"]),
            object=ObjectSeries(
                t=t,
                position=a["position"],
                quaternion=a["quaternion"],
                held=a["held"].astype(bool),
                dropped=a["dropped"].astype(bool),
                drop_time=a["drop_time"].astype(float),
                contacts=a["contacts"].astype(np.int64),
            ),
            contacts=ContactSeries(
                t=t,
                in_contact=a["in_contact"].astype(bool),
                normal_force=a["normal_force"].astype(float),
                slip_speed=a["slip_speed"].astype(float),
            ),
            clock=t,
            metadata=metadata,
        )

    def sensing_counts(self) -> dict[str, Any]:
        """What the sensor models gave the law and what it used (the controller node's diagnostics' counts)."""
        pose = self.law.pose_estimator
        return {
            "task_frame_ticks": dict(self.task_frame_ticks),
            "object_pose_delivered": self.sensors.pose_sensor.delivered,
            "object_pose_dropped": self.sensors.pose_sensor.dropped,
            "object_pose_accepted": pose.accepted,
            "object_pose_refused": pose.refused,
            "object_rolling": float(pose.rolling),
            "contacts_refused": int(self.law.contacts_refused),
        }

    def close(self) -> None:
        self.world.close()


ROW_KEYS = (
    "t", "q", "qd", "applied", "effort", "x", "reference", "goal", "tolerance", "saturated", "mode", "x_initial",
    "attitude_base",
    "position", "quaternion", "held", "dropped", "drop_time", "contacts", "in_contact", "normal_force", "slip_speed",
)  # fmt: skip


def run_inprocess(
    spec: TrialSpec, *, stop_after_drop: bool = True, hand: InProcessHand | None = None
) -> dict[str, Any]:
    """Run one trial in this process; returns its metrics (metrics.compute_metrics), plus the grasp plan.

    hand: a fresh InProcessHand for spec (a subclass with a study's additions), closed here; None: a new one.
    """
    started = time.monotonic()
    hand = hand if hand is not None else InProcessHand(spec)
    try:
        state = run_protocol(
            hand,
            spec,
            stop_after_drop=stop_after_drop,
            state=ProtocolState(),
            grasp_timeout=float(hand.controller_params["grasp_timeout"]),
        )
        metadata = {
            "spec": spec.to_dict(),
            "sim_parameters": hand.sim_params,
            "controller_parameters": {k: hand.controller_params[k] for k in controller_parameters(spec)},
            "reference_time": state.reference_time,
            "release_time": state.release_time,
            "reference_goal": state.reference_goal,
            "tolerance_in_force": state.tolerance_in_force,
            "wrenches_applied": state.wrenches_applied,
            "end_time": state.end_time,
            "runner": "in-process (blindgrasp_trials.orchestration.inprocess)",
            **grasp_metadata(state),
        }
        data = hand.trial_data(metadata)
        metrics = compute_metrics(data, MetricsConfig(torque_limit=hand.torque_limit))
        metrics["trial"] = spec.to_dict()
        metrics["metadata"] = {k: v for k, v in metadata.items() if k != "spec"}
        metrics["grasp"] = {
            "tilt": float(hand.plan.tilt),
            "object_position": [float(v) for v in hand.plan.object_position],
            "motion_margins": [float(v) for v in hand.plan.motion_margins],
            "limit_margin": float(hand.plan.limit_margin),
        }
        metrics["sensing"] = hand.sensing_counts()
        metrics["wall_seconds"] = time.monotonic() - started
        return metrics
    finally:
        hand.close()
