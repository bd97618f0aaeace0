"""Effort-command intake: contract checks, any order, hold and timeout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from allegro_description.joints import JOINT_NAMES
from blindgrasp_sim.commands import CommandHold


def test_any_order_maps_to_driver_order():
    hold = CommandHold(timeout=0.05)
    assert hold.offer(list(reversed(JOINT_NAMES)), [float(i) for i in range(16)], now=0.0)
    np.testing.assert_array_equal(hold.effort(0.0), np.arange(16)[::-1])


@pytest.mark.parametrize(
    ("names", "efforts", "text"),
    [
        (list(JOINT_NAMES[:15]), [0.0] * 15, "expected 16"),
        (list(JOINT_NAMES), [0.0] * 15, "16 names but 15"),
        ([*JOINT_NAMES[:15], "joint_16.0"], [0.0] * 16, "unknown joint name"),
        ([*JOINT_NAMES[:15], "joint_0.0"], [0.0] * 16, "named twice"),
        (list(JOINT_NAMES), [0.0] * 15 + [math.nan], "non-finite"),
        (list(JOINT_NAMES), [math.inf] + [0.0] * 15, "non-finite"),
    ],
)
def test_contract_violations_are_refused_counted_and_change_nothing(names, efforts, text):
    hold = CommandHold(timeout=0.05)
    assert hold.offer(list(JOINT_NAMES), [0.1] * 16, now=0.0)
    assert not hold.offer(names, efforts, now=0.01)
    assert hold.rejected == 1
    assert text in hold.last_error
    np.testing.assert_array_equal(hold.effort(0.02), np.full(16, 0.1))


def test_bad_command_keeps_previous_and_timeout_gives_zero():
    hold = CommandHold(timeout=0.05)
    np.testing.assert_array_equal(hold.effort(0.0), np.zeros(16))  # nothing received yet
    assert hold.offer(list(JOINT_NAMES), [0.1] * 16, now=1.0)
    assert not hold.offer(list(JOINT_NAMES), [math.nan] * 16, now=1.01)
    assert hold.rejected == 1
    assert "non-finite" in hold.last_error
    np.testing.assert_array_equal(hold.effort(1.03), np.full(16, 0.1))
    np.testing.assert_array_equal(hold.effort(1.05), np.full(16, 0.1))
    np.testing.assert_array_equal(hold.effort(1.051), np.zeros(16))
    hold.clear()
    assert math.isinf(hold.age(2.0))


def test_command_from_before_a_reset_is_stale():
    hold = CommandHold(timeout=0.05)
    assert not hold.offer(list(JOINT_NAMES), [0.1] * 16, now=2.0, stamp_ns=999_000_000, not_before_ns=1_002_000_000)
    assert "stale" in hold.last_error
    np.testing.assert_array_equal(hold.effort(2.0), np.zeros(16))
    assert hold.offer(list(JOINT_NAMES), [0.1] * 16, now=2.0, stamp_ns=1_002_000_000, not_before_ns=1_002_000_000)
