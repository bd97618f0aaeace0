"""Effort-command intake of the simulator (pure: no rclpy): validation, hold and timeout.

The contract (docs/architecture.md): a command names all 16 joints once, in any order, with finite
efforts [N·m]. Anything else is rejected and changes nothing. The last good command is applied
for at most ``timeout`` seconds of simulated time after it arrived, then zero effort.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from allegro_description.joints import NUM_JOINTS, NamedValuesError, in_driver_order


class CommandError(ValueError):
    """A command that is stale (stamped before a reset); the contract's violations are NamedValuesError."""


class CommandHold:
    """The command in force: the last good one while younger than ``timeout``, else zero."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._effort = np.zeros(NUM_JOINTS)
        self._received_at: float | None = None
        self.accepted = 0
        self.rejected = 0
        self.last_error = ""

    def offer(
        self,
        names: Sequence[str],
        efforts: Sequence[float],
        now: float,
        stamp_ns: int | None = None,
        not_before_ns: int | None = None,
    ) -> bool:
        """Take a command received at simulated time ``now`` [s]; False (and counted) if rejected.

        A command stamped before ``not_before_ns`` (e.g. computed before a reset) is stale.
        """
        try:
            if stamp_ns is not None and not_before_ns is not None and stamp_ns < not_before_ns:
                raise CommandError(
                    f"stale command stamped {stamp_ns * 1e-9:.3f} s, before {not_before_ns * 1e-9:.3f} s"
                )
            effort = in_driver_order(names, efforts, "effort")
        except (CommandError, NamedValuesError) as exc:
            self.rejected += 1
            self.last_error = str(exc)
            return False
        self._effort = effort
        self._received_at = now
        self.accepted += 1
        return True

    def age(self, now: float) -> float:
        """Seconds since the last good command, inf if none yet."""
        return math.inf if self._received_at is None else now - self._received_at

    def effort(self, now: float) -> np.ndarray:
        """(16,) effort to apply at simulated time ``now``: the held command or zero once stale."""
        if self.age(now) > self.timeout + 1e-12:
            return np.zeros(NUM_JOINTS)
        return self._effort.copy()

    def clear(self) -> None:
        """Forget the held command (after a reset)."""
        self._effort = np.zeros(NUM_JOINTS)
        self._received_at = None
