"""Named joint postures of the hand (POSTURE mode), read from a YAML table and checked against the limits.

Pure Python (PyYAML, no rclpy). A table maps a name to 16 joint angles [rad] in driver order, given
as a list of 16 numbers or as a map of all 16 joint names (allegro_description.joints) to angles.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from allegro_description.geometry import joint_limits
from allegro_description.joints import JOINT_NAMES, NUM_JOINTS, NamedValuesError, in_driver_order

PACKAGE = "blindgrasp_controller"
DEFAULT_FILE_NAME = "postures.yaml"


def check_posture(name: str, values: Any) -> np.ndarray:
    """16 angles in driver order from a list or a joint-name map; ValueError unless finite and inside the limits."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"posture names must be non-empty strings, got {name!r}")
    if isinstance(values, Mapping):
        try:
            q = in_driver_order([str(k) for k in values], [float(v) for v in values.values()], "angle")
        except (NamedValuesError, TypeError, ValueError) as exc:
            raise ValueError(f"posture {name!r}: {exc}") from None
    else:
        try:
            q = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"posture {name!r}: not a list of numbers: {values!r}") from None
        if q.shape != (NUM_JOINTS,):
            raise ValueError(f"posture {name!r}: needs {NUM_JOINTS} joint angles, got shape {q.shape}")
    bad = np.flatnonzero(~np.isfinite(q))
    if bad.size:
        raise ValueError(f"posture {name!r}: {JOINT_NAMES[bad[0]]} is {q[bad[0]]} (NaN or inf)")
    for i, (lo, hi) in enumerate(joint_limits()):
        if not lo <= q[i] <= hi:
            raise ValueError(
                f"posture {name!r}: {JOINT_NAMES[i]} = {q[i]:.4f} rad is outside its limits [{lo}, {hi}] rad"
            )
    return q


def parse_table(data: Any, source: str = "posture table") -> dict[str, np.ndarray]:
    """{name: (16,) angles} from the YAML document (a `postures:` map); ValueError naming the fault."""
    if not isinstance(data, Mapping) or not isinstance(data.get("postures"), Mapping):
        raise ValueError(f"{source}: expected a top-level 'postures:' map of name -> 16 joint angles")
    table = data["postures"]
    if not table:
        raise ValueError(f"{source}: no postures defined")
    try:
        return {str(name): check_posture(str(name), values) for name, values in table.items()}
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def load_table(path: str | Path) -> dict[str, np.ndarray]:
    """The posture table of a YAML file; ValueError if it cannot be read or is invalid."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"cannot read posture file {path}: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"posture file {path} is no valid YAML: {exc}") from None
    return parse_table(data, str(path))


def default_file() -> Path:
    """The shipped table: next to the sources (symlink install, tests) or in the package's share/ config."""
    here = Path(__file__).resolve().parent.parent / "config" / DEFAULT_FILE_NAME
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory  # noqa: PLC0415 - ROS only when needed

        return Path(get_package_share_directory(PACKAGE)) / "config" / DEFAULT_FILE_NAME
    except (ImportError, LookupError):
        return here


@lru_cache(maxsize=1)
def _default_table() -> tuple[tuple[str, tuple[float, ...]], ...]:
    return tuple((name, tuple(q.tolist())) for name, q in load_table(default_file()).items())


def default_table() -> dict[str, np.ndarray]:
    """A fresh copy of the shipped table (home, ready, open)."""
    return {name: np.array(q) for name, q in _default_table()}


def table_from(posture_file: str) -> dict[str, np.ndarray]:
    """posture_file parameter -> table: "" is the shipped one."""
    return default_table() if not posture_file else load_table(posture_file)
