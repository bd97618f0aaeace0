"""User-defined objects: a primitive with size, mass, friction (and a mesh) from text or YAML (no rclpy).

The result is the simulator node's parameters (object_shape, object_size, mass, friction,
com_offset, object_mesh), checked by building the ObjectSpec they describe, so a bad object is
refused with the reason before any process starts.

Text: ``SHAPE:KEY=VALUE,...``, e.g. ``sphere:r=0.03,mass=0.15,mu=1.5``:

| shape | size keys [m] |
|---|---|
| sphere | r |
| cube | a (edge) |
| box (= prism) | x, y, z (edges) |
| cylinder | r, h (axis along the object's z) |

Common keys: mass [kg] (required), mu (object friction; the tips' is 1.0), com=DX/DY/DZ [m]
(centre of mass from the centre, object frame), mesh=PATH (.obj/.stl: collision and visual
shape; the primitive is its stand-in for planning and inertia).

YAML: the same keys as a mapping, with ``shape:``; ``size: [...]`` may replace the size keys and
``friction`` / ``com_offset`` the short names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from blindgrasp_sim.physics.objects import ObjectSpec

SIZE_KEYS: dict[str, tuple[str, ...]] = {
    "sphere": ("r",),
    "cube": ("a",),
    "box": ("x", "y", "z"),
    "prism": ("x", "y", "z"),
    "cylinder": ("r", "h"),
}
COMMON_KEYS = ("mass", "mu", "friction", "com", "com_offset", "mesh", "size", "shape")


def parse_object(text: str) -> dict[str, Any]:
    """``SHAPE:KEY=VALUE,...`` -> simulator parameters; ValueError with the reason."""
    shape, sep, rest = text.strip().partition(":")
    if not sep:
        raise ValueError(f"an object is SHAPE:KEY=VALUE,... (e.g. sphere:r=0.03,mass=0.15,mu=1.5), got {text!r}")
    values: dict[str, Any] = {"shape": shape.strip().lower()}
    for item in filter(None, (i.strip() for i in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"object {text!r}: {item!r} is not KEY=VALUE")
        key = key.strip().lower()
        if key in values:
            raise ValueError(f"object {text!r}: {key} given twice")
        values[key] = value.strip()
    return object_parameters(values)


def load_object_file(path: Path) -> dict[str, Any]:
    """A YAML object file -> simulator parameters."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read object file {path}: {exc}") from None
    if not isinstance(data, Mapping):
        raise ValueError(f"object file {path}: expected a mapping with shape, size, mass, ...")
    return object_parameters(data)


def _number(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"object {name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"object {name} must be finite, got {value!r}")
    return number


def object_parameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """A mapping (module docstring) -> simulator parameters, validated through ObjectSpec."""
    shape = str(values.get("shape", "")).lower()
    if shape not in SIZE_KEYS:
        raise ValueError(f"object shape must be one of {', '.join(SIZE_KEYS)}, got {shape!r}")
    keys = SIZE_KEYS[shape]
    unknown = set(values) - set(keys) - set(COMMON_KEYS)
    if unknown:
        raise ValueError(f"unknown object keys {sorted(unknown)} for a {shape}; size keys: {', '.join(keys)}")
    if "size" in values:
        raw = values["size"]
        size = [_number("size", v) for v in (raw if isinstance(raw, list | tuple) else [raw])]
    else:
        missing = [k for k in keys if k not in values]
        if missing:
            raise ValueError(f"a {shape} needs {', '.join(keys)} [m]; missing {', '.join(missing)}")
        size = [_number(k, values[k]) for k in keys]
    if "mass" not in values:
        raise ValueError("an object needs its mass [kg] (mass=...)")
    mass = _number("mass", values["mass"])
    friction = _number("friction", values.get("mu", values.get("friction", 1.0)))
    com = values.get("com", values.get("com_offset", (0.0, 0.0, 0.0)))
    if isinstance(com, str):
        com = com.split("/")
    com_offset = [_number("com", v) for v in com]
    mesh = str(values.get("mesh", "") or "")
    if mesh and not Path(mesh).is_file():
        raise ValueError(f"object mesh {mesh!r} does not exist")
    if mesh:
        mesh = str(Path(mesh).resolve())
    # Validated as the simulator will build it (sizes, mass > 0, friction >= 0, 3 com values, mesh type).
    ObjectSpec(shape, tuple(size), mass=mass, friction=friction, com_offset=tuple(com_offset), mesh=mesh)  # type: ignore[arg-type]
    params: dict[str, Any] = {
        "object_shape": "prism" if shape == "box" else shape,
        "object_size": size,
        "mass": mass,
        "friction": friction,
        "com_offset": com_offset,
    }
    if mesh:
        params["object_mesh"] = mesh
    return params
