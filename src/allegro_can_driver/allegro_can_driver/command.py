"""Validation of named effort commands (architecture.md): 16 names in any order, finite N·m."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from allegro_description import JOINT_NAMES, NUM_JOINTS

_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}


class CommandError(ValueError):
    """An effort command that must be rejected; the message says why."""


def efforts_in_driver_order(names: Sequence[str], efforts: Sequence[float]) -> NDArray[np.float64]:
    """Efforts [N·m] reordered to driver order; CommandError on any mismatch or non-finite value."""
    if len(names) != NUM_JOINTS:
        raise CommandError(f"expected {NUM_JOINTS} joint names, got {len(names)}")
    if len(efforts) != len(names):
        raise CommandError(f"{len(names)} names but {len(efforts)} efforts")
    out = np.empty(NUM_JOINTS, dtype=np.float64)
    seen = [False] * NUM_JOINTS
    for name, effort in zip(names, efforts, strict=True):
        index = _INDEX.get(name)
        if index is None:
            raise CommandError(f"unknown joint name {name!r}")
        if seen[index]:
            raise CommandError(f"joint name {name!r} repeated")
        value = float(effort)
        if not math.isfinite(value):
            raise CommandError(f"non-finite effort {value} for {name}")
        seen[index] = True
        out[index] = value
    return out
