"""The driver node in this process on a virtual bus: the ways out that must end in zero torque.

In-process so that the fault can be put exactly where it hurts (the session thread raising, the
context shut down under a pending callback, a KeyboardInterrupt inside the shutdown itself) and the
outcome read from the emulated hand's own state and counters, not from timing.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from allegro_can_driver.testing import emulated_driver_parameters

pytestmark = pytest.mark.integration


@pytest.fixture
def context(ros_domain: int) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def make_driver(context: Any, **params: Any) -> Any:
    from rclpy.parameter import Parameter

    from allegro_can_driver.node import AllegroDriver

    values = emulated_driver_parameters("safety", diagnostics_period=0.1, **params)
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    return AllegroDriver(context=context, parameter_overrides=overrides)


ROUNDS = 400  # executor rounds a wait may take: a bound, not a timed check


def test_a_dying_session_thread_ends_in_zero_torque_servo_off_and_leaves_active(context, spin):
    from diagnostic_msgs.msg import DiagnosticStatus

    node = make_driver(context)
    try:
        assert node.autostart()
        hand, session = node.emulator, node.session
        session.write(np.full(16, 0.1))
        assert spin(node, lambda: session.write(np.full(16, 0.1)).any() and hand.pwm.any(), rounds=ROUNDS)
        assert hand.servo_on
        assert hand.pwm.any()
        real_read, reads = session.read, [0]

        def read_then_die(timeout: float) -> Any:
            reads[0] += 1
            if reads[0] == 5:
                raise RuntimeError("injected: the CAN library raised out of read")
            return real_read(timeout)

        session.read = read_then_die
        assert spin(node, lambda: node._state_machine.current_state[1] == "inactive", rounds=ROUNDS)
        assert "injected" in node.session_failure
        assert node.session_failures == 1
        assert spin(node, lambda: not hand.servo_on and hand.periods_ms == [0, 0, 0, 0], rounds=ROUNDS)
        assert hand.pwm.tolist() == [0] * 16
        level, message = node._level(session)
        assert level == DiagnosticStatus.ERROR
        assert "session thread died" in message
        assert node._active is False
        # A command now is ignored (not active): nothing reaches the hand.
        node._on_command(_command(0.2))
        assert hand.pwm.tolist() == [0] * 16
    finally:
        node.shutdown_hardware()
        node.destroy_node()


def _command(value: float) -> Any:
    from sensor_msgs.msg import JointState

    from allegro_description import JOINT_NAMES

    return JointState(name=list(JOINT_NAMES), effort=[value] * 16)


def test_diagnostics_after_the_context_is_shut_down_do_not_raise(context):
    # Ctrl-C: rclpy's signal handler shuts the context down from another thread; a diagnostics timer
    # the executor had already picked then published on a dead context (RCLError out of spin_once:
    # the driver exited 1 instead of 0, the vcan node test's "cause not known").
    node = make_driver(context)
    try:
        assert node.autostart()
        context.try_shutdown()
        node._publish_diagnostics()  # before the fix: RCLError "publisher's context is invalid"
    finally:
        node.shutdown_hardware()
        node.destroy_node()


def test_the_shutdown_path_survives_a_second_ctrl_c(context, spin):
    from allegro_can_driver import node as driver_module

    node = make_driver(context)
    hand = None
    try:
        assert node.autostart()
        hand = node.emulator
        node.session.write(np.full(16, 0.1))
        assert spin(node, lambda: node.session.write(np.full(16, 0.1)).any() and hand.pwm.any(), rounds=ROUNDS)
        real_halt = node._halt

        def halt_with_a_second_ctrl_c() -> None:
            os.kill(os.getpid(), signal.SIGINT)  # a KeyboardInterrupt would be raised right here
            real_halt()

        node._halt = halt_with_a_second_ctrl_c
        emulator = node.emulator
        previous = signal.getsignal(signal.SIGINT)
        try:
            driver_module.finish(node)  # what main's finally runs
        finally:
            signal.signal(signal.SIGINT, previous)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        node = None
        # the emulator was stopped by the shutdown; its last state is what the hand was told
        assert not emulator.servo_on
        assert emulator.pwm.tolist() == [0] * 16
        assert emulator.periods_ms == [0, 0, 0, 0]
    finally:
        if node is not None:
            node.shutdown_hardware()
            node.destroy_node()
