"""An emulated V4 whose joints are the simulator's: the CAN firmware emulator driving the pybullet world.

:class:`PhysicsHand` is :class:`~allegro_can_driver.emulator.EmulatedHand` (servo on/off, periodic
read, RTR answers, temperatures, information frames) with the joint model replaced by
``blindgrasp_sim.physics.World``: each position period the hand applies the torques of the PWM it
last received (int16 counts, the V4's own quantisation, clamped per joint as the driver clamps
them, divided by the torque scale; zero with the servo off) for one 3 ms ``World.write`` per 3 ms of
period, then reports the world's joint angles (rounded to encoder counts by the frames). Until
:meth:`begin` the world stands still at the formed grasp (as the simulator node waits for the
controller's grasp); from then on the scenario's start-up hold (``hold_time``) runs on the hand's
ticks and the object is handed over as in the simulator. ``on_period`` (if set) is called after
every position period, from the hand's thread with its lock held (nothing else touches the world
meanwhile): the ROS side publishes the world's ground truth there.

Pure Python, no rclpy: the ROS side (ground-truth topics) is a separate layer.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import can
import numpy as np
from numpy.typing import NDArray

from allegro_can_driver.emulator import EmulatedHand, JointModel
from allegro_can_driver.protocol.conversions import NUM_JOINTS, PWM_CLAMPS
from allegro_description.timing import CONTROL_PERIOD

TICK = CONTROL_PERIOD  # s, one World.step


class PhysicsHand(EmulatedHand):
    """A V4 on a python-can bus whose joints are a blindgrasp_sim World."""

    def __init__(self, bus: can.BusABC, world: Any, device_id: int = 0, **kwargs: Any) -> None:
        self.world = world
        q = world.read().position
        kwargs.setdefault("model", JointModel())
        super().__init__(bus, device_id, posture=tuple(float(v) for v in q), **kwargs)
        self.q = np.asarray(q, dtype=np.float64)  # the world's angles, not clipped to the emulator's posture
        self.frozen = True
        self.ticks = 0  # world steps taken
        self.periods = 0  # position periods run (frozen or not)
        self.on_period: Callable[[], None] | None = None
        self._reported = 0

    def begin(self) -> None:
        """The physics runs from the next position period (the controller took the grasp)."""
        with self._lock:
            self.frozen = False

    def joint_torque(self) -> NDArray[np.float64]:
        """Torque [N·m] the joints feel: the received PWM within the V4's clamps, over the scale."""
        if not self.servo_on:
            return np.zeros(NUM_JOINTS)
        return np.clip(self.pwm, -PWM_CLAMPS, PWM_CLAMPS) / self.model.pwm_per_nm

    def step(self, dt: float) -> None:
        """Advance the world by dt [s] (whole 3 ms ticks) under the current torques."""
        if dt <= 0.0:
            return
        self.periods += 1
        if self.frozen:
            return
        tau = self.joint_torque()
        for _ in range(max(1, math.floor(dt / TICK + 0.5))):
            self.world.write(tau)
            self.ticks += 1
        reading = self.world.read()
        q, qd = reading.position, reading.velocity
        self.q, self.dq = np.asarray(q), np.asarray(qd)

    def _emit_due(self, now: float) -> None:
        super()._emit_due(now)  # steps and sends the position set (under the lock)
        if self.on_period is None:
            return
        with self._lock:
            if self.periods != self._reported:
                self._reported = self.periods
                self.on_period()

    def locked(self) -> Any:
        """The hand's lock: hold it to touch the world from another thread (a ROS service)."""
        return self._lock
