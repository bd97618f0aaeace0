"""Graspable objects from primitives: inertia from geometry, URDF text and ray/surface queries.

Every object has its own frame at the geometric centre; the centre of mass may be offset from it
(``com_offset``, in the object frame) to model a grasp off the centre of mass, as the paper does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

SHAPES = ("sphere", "cube", "prism", "box", "cylinder")  # box: another name of the prism (x, y, z edges)


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid primitive object.

    ``size``: sphere (radius,), cube (edge,), prism (x, y, z edges), cylinder (radius, length);
    the cylinder's axis is the object's z axis. Lengths in m, mass in kg.
    """

    shape: str
    size: tuple[float, ...]
    mass: float
    friction: float = 1.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spinning_friction: float = 0.002
    rolling_friction: float = 0.0005
    # A mesh file (.obj/.stl) for the collision and visual shape; the primitive above stays its
    # stand-in for grasp planning and inertia (give the primitive that bounds the mesh). "" = none.
    mesh: str = ""

    def __post_init__(self) -> None:
        if self.shape == "box":
            object.__setattr__(self, "shape", "prism")
        expected = {"sphere": 1, "cube": 1, "prism": 3, "cylinder": 2}
        if self.shape not in expected:
            raise ValueError(f"unknown object shape {self.shape!r}; expected one of {SHAPES}")
        if len(self.size) != expected[self.shape]:
            raise ValueError(f"{self.shape} needs {expected[self.shape]} size values, got {len(self.size)}")
        values = [*self.size, self.mass, self.friction, *self.com_offset]
        if not all(math.isfinite(v) for v in values):
            raise ValueError("object parameters must be finite")
        if min(self.size) <= 0.0 or self.mass <= 0.0 or self.friction < 0.0:
            raise ValueError("object size and mass must be positive and friction non-negative")
        if len(self.com_offset) != 3:
            raise ValueError("com_offset needs 3 values")
        if self.mesh and not self.mesh.lower().endswith((".obj", ".stl")):
            raise ValueError(f"mesh must be an .obj or .stl file, got {self.mesh!r}")

    def with_changes(self, **changes: object) -> ObjectSpec:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]

    @property
    def half_extents(self) -> np.ndarray:
        """Half sizes of the bounding box along the object's x, y, z [m]."""
        s = self.size
        if self.shape == "sphere":
            return np.full(3, s[0])
        if self.shape == "cube":
            return np.full(3, s[0] / 2)
        if self.shape == "prism":
            return np.asarray(s, dtype=float) / 2
        return np.array([s[0], s[0], s[1] / 2])

    def centroid_inertia(self) -> np.ndarray:
        """3x3 inertia [kg m²] of the uniform solid about its geometric centre."""
        m, s = self.mass, self.size
        if self.shape == "sphere":
            return np.eye(3) * 0.4 * m * s[0] ** 2
        if self.shape in ("cube", "prism"):
            a, b, c = (s[0], s[0], s[0]) if self.shape == "cube" else s
            return np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12.0
        r, h = s
        side = m * (3 * r * r + h * h) / 12.0
        return np.diag([side, side, 0.5 * m * r * r])

    def inertia(self) -> np.ndarray:
        """3x3 inertia about the centre of mass: the solid's, moved by the parallel-axis rule.

        The offset centre of mass stands for hidden ballast; inertia about the geometric centre is
        kept, so about the offset centre of mass it is I_c - m (|d|² I - d dᵀ) clipped to stay
        positive definite (never below half the centroid value).
        """
        d = np.asarray(self.com_offset, dtype=float)
        I_c = self.centroid_inertia()
        inertia = I_c - self.mass * (d @ d * np.eye(3) - np.outer(d, d))
        w, V = np.linalg.eigh(inertia)
        w = np.maximum(w, 0.5 * np.min(np.linalg.eigvalsh(I_c)))
        return V @ np.diag(w) @ V.T

    def urdf(self, name: str = "object") -> str:
        """URDF of the object: one link, collision = visual = the primitive, inertial at the CoM."""
        s = self.size
        if self.shape == "sphere":
            geom = f'<sphere radius="{s[0]:.6g}"/>'
        elif self.shape == "cube":
            geom = f'<box size="{s[0]:.6g} {s[0]:.6g} {s[0]:.6g}"/>'
        elif self.shape == "prism":
            geom = f'<box size="{s[0]:.6g} {s[1]:.6g} {s[2]:.6g}"/>'
        else:
            geom = f'<cylinder radius="{s[0]:.6g}" length="{s[1]:.6g}"/>'
        if self.mesh:
            geom = f'<mesh filename="{self.mesh}" scale="1 1 1"/>'
        inertia = self.inertia()
        cx, cy, cz = self.com_offset
        return (
            f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="{name}">\n'
            f'    <inertial>\n      <origin xyz="{cx:.6g} {cy:.6g} {cz:.6g}" rpy="0 0 0"/>\n'
            f'      <mass value="{self.mass:.6g}"/>\n'
            f'      <inertia ixx="{inertia[0, 0]:.6g}" ixy="{inertia[0, 1]:.6g}" ixz="{inertia[0, 2]:.6g}" '
            f'iyy="{inertia[1, 1]:.6g}" iyz="{inertia[1, 2]:.6g}" izz="{inertia[2, 2]:.6g}"/>\n    </inertial>\n'
            f"    <visual>\n      <geometry>{geom}</geometry>\n"
            f'      <material name="object"><color rgba="0.8 0.3 0.2 1"/></material>\n    </visual>\n'
            f"    <collision>\n      <geometry>{geom}</geometry>\n    </collision>\n"
            f"  </link>\n</robot>\n"
        )

    def ray_hit(self, origin: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """First intersection of a ray with the surface (object frame): (point, outward normal) or None."""
        o = np.asarray(origin, dtype=float)
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        if self.shape == "sphere":
            return _ray_sphere(o, d, self.size[0])
        if self.shape in ("cube", "prism"):
            return _ray_box(o, d, self.half_extents)
        return _ray_cylinder(o, d, self.size[0], self.size[1] / 2)


def _ray_sphere(o: np.ndarray, d: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray] | None:
    b = o @ d
    disc = b * b - (o @ o - r * r)
    if disc < 0:
        return None
    t = -b - math.sqrt(disc)
    if t < 0:
        return None
    p = o + t * d
    return p, p / np.linalg.norm(p)


def _ray_box(o: np.ndarray, d: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    t_near, t_far, axis = -math.inf, math.inf, -1
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if abs(o[k]) > h[k]:
                return None
            continue
        t1, t2 = (-h[k] - o[k]) / d[k], (h[k] - o[k]) / d[k]
        t1, t2 = min(t1, t2), max(t1, t2)
        if t1 > t_near:
            t_near, axis = t1, k
        t_far = min(t_far, t2)
    if t_near > t_far or t_near < 0 or axis < 0:
        return None
    p = o + t_near * d
    n = np.zeros(3)
    n[axis] = -np.sign(d[axis])
    return p, n


def _ray_cylinder(o: np.ndarray, d: np.ndarray, r: float, half: float) -> tuple[np.ndarray, np.ndarray] | None:
    hits: list[tuple[float, np.ndarray]] = []
    a = d[0] ** 2 + d[1] ** 2
    if a > 1e-12:
        b = o[0] * d[0] + o[1] * d[1]
        disc = b * b - a * (o[0] ** 2 + o[1] ** 2 - r * r)
        if disc >= 0:
            t = (-b - math.sqrt(disc)) / a
            p = o + t * d
            if t >= 0 and abs(p[2]) <= half:
                hits.append((t, np.array([p[0], p[1], 0.0]) / r))
    if abs(d[2]) > 1e-12:
        for cap in (-half, half):
            t = (cap - o[2]) / d[2]
            p = o + t * d
            if t >= 0 and p[0] ** 2 + p[1] ** 2 <= r * r and np.sign(d[2]) != np.sign(cap):
                hits.append((t, np.array([0.0, 0.0, np.sign(cap)])))
    if not hits:
        return None
    t, n = min(hits, key=lambda h: h[0])
    return o + t * d, n


def signed_distance(obj: ObjectSpec, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of (N, 3) object-frame points to the surface (negative inside)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if obj.shape == "sphere":
        return np.linalg.norm(pts, axis=1) - obj.size[0]
    if obj.shape in ("cube", "prism"):
        q = np.abs(pts) - obj.half_extents
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(np.max(q, axis=1), 0.0)
    r, half = obj.size[0], obj.size[1] / 2
    d = np.column_stack([np.linalg.norm(pts[:, :2], axis=1) - r, np.abs(pts[:, 2]) - half])
    return np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(np.max(d, axis=1), 0.0)


def distance_gradient(obj: ObjectSpec, points: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(N, 3) gradient of the signed distance (object frame), by central differences."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    grad = np.zeros_like(pts)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        grad[:, k] = (signed_distance(obj, pts + e) - signed_distance(obj, pts - e)) / (2 * h)
    return grad
