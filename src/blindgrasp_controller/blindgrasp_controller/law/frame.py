"""The virtual (task) frame of the paper, from fingertip points only.

x = (p_a, γ_a): p_a the centroid of the n tip points; R_pa = [ρx ρy ρz] from tips 1, 2, 3
(index, middle, thumb by default); γ_a the XYZ Euler angles of R_pa (R = Rx(α) Ry(β) Rz(γ)),
with β = asin(ρz1) (the paper prints sqrt(1 - ρz1²), which is cos β) and atan2 for α, γ. The frame
itself is allegro_description.frame (the simulator and the trial analysis use the same one); this
module adds its derivatives and the wrench maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from allegro_description import transforms
from allegro_description.frame import virtual_frame
from allegro_description.joints import FINGERS
from blindgrasp_controller.hand_model import HandModel, skew

# The shared XYZ Euler convention (allegro_description.transforms): R = Rx(α) Ry(β) Rz(γ).
wrap_angle = transforms.wrap_angle
euler_xyz = transforms.euler_xyz_angles
rotation_xyz = transforms.euler_xyz_matrix


_TWO_PI = 2.0 * np.pi


def wrap_angles3(values: np.ndarray) -> list[float]:
    """wrap_angle of three angles in plain floats (Python's % is np.mod's floored remainder)."""
    a, b, c = values.tolist()
    return [np.pi - (np.pi - a) % _TWO_PI, np.pi - (np.pi - b) % _TWO_PI, np.pi - (np.pi - c) % _TWO_PI]


def s_matrix(gamma: np.ndarray) -> np.ndarray:
    """S(γ) with ω_a = S(γ) γ̇ (angular velocity in the palm frame) for XYZ Euler angles."""
    a, b = gamma[0], gamma[1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    return np.array([[1.0, 0.0, sb], [0.0, ca, -sa * cb], [0.0, sa, ca * cb]])


def s_solve(gamma: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """γ̇ = S(γ)⁻¹ ω in closed form (det S = cos β; the caller keeps cos β away from 0)."""
    return np.array(_s_solve(float(gamma[0]), float(gamma[1]), *np.asarray(omega, dtype=float).tolist()))


def _s_solve(a: float, b: float, wx: float, wy: float, wz: float) -> tuple[float, float, float]:
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    rate_gamma = (ca * wz - sa * wy) / cb
    return wx - sb * rate_gamma, ca * wy + sa * wz, rate_gamma


def s_transpose_solve(gamma: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Y = S(γ)⁻ᵀ u in closed form: the moment whose Euler-angle generalised force is u."""
    a, b = float(gamma[0]), float(gamma[1])
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    u1, u2, u3 = np.asarray(torque, dtype=float).tolist()
    w = (u3 - sb * u1) / cb  # = -sa y2 + ca y3
    return np.array([u1, ca * u2 - sa * w, sa * u2 + ca * w])


def p_matrix(gamma: np.ndarray) -> np.ndarray:
    """P = blockdiag(I3, S(γ)): (ṗ_a, ω_a) = P ẋ."""
    out = np.eye(6)
    out[3:, 3:] = s_matrix(gamma)
    return out


def grasp_matrix(tips: np.ndarray, centroid: np.ndarray) -> np.ndarray:
    """Ĝ (6, 3n) = [[I ... I], [(p_t1 - p_a)× ... (p_tn - p_a)×]]."""
    n = tips.shape[0]
    out = np.zeros((6, 3 * n))
    for i in range(n):
        out[:3, 3 * i : 3 * i + 3] = np.eye(3)
        out[3:, 3 * i : 3 * i + 3] = skew(tips[i] - centroid)
    return out


class GraspGram(NamedTuple):
    """ĜĜᵀ = [[n I, -[s]×], [[s]×, M]] of grasp_matrix(tips, origin) in closed form."""

    n: float  # number of tips
    s: list[float]  # Σ r_i over the lever arms r_i = p_ti - origin
    m: list[float]  # Σ (|r_i|² I - r_i r_iᵀ), row-major 3x3
    levers: list[tuple[float, float, float]]  # r_i


def grasp_gram(tips: np.ndarray, origin: np.ndarray) -> GraspGram:
    """ĜĜᵀ of grasp_matrix(tips, origin) in closed form (plain floats: no Ĝ, no 6x6 product)."""
    ox, oy, oz = np.asarray(origin, dtype=float).tolist()
    sx = sy = sz = 0.0
    mxx = myy = mzz = mxy = mxz = myz = 0.0
    levers = []
    for px, py, pz in np.asarray(tips, dtype=float).tolist():
        rx, ry, rz = px - ox, py - oy, pz - oz
        levers.append((rx, ry, rz))
        sx, sy, sz = sx + rx, sy + ry, sz + rz
        xx, yy, zz = rx * rx, ry * ry, rz * rz
        mxx, myy, mzz = mxx + yy + zz, myy + xx + zz, mzz + xx + yy
        mxy, mxz, myz = mxy - rx * ry, mxz - rx * rz, myz - ry * rz
    return GraspGram(float(len(levers)), [sx, sy, sz], [mxx, mxy, mxz, mxy, myy, myz, mxz, myz, mzz], levers)


def grasp_gram_eigenvalues(tips: np.ndarray, origin: np.ndarray, gram: GraspGram | None = None) -> tuple[float, float]:
    """Smallest and largest eigenvalue of ĜĜᵀ (6x6) without forming Ĝ.

    About the tips' centroid s = 0 and ĜĜᵀ = blockdiag(n I, M): n and M's closed-form eigenvalues
    (the trigonometric solution of a symmetric 3x3); about another point, eigvalsh of the 6x6.
    """
    n, (sx, sy, sz), m, _ = gram if gram is not None else grasp_gram(tips, origin)
    scale = n + m[0] + m[4] + m[8]
    if abs(sx) + abs(sy) + abs(sz) > 1e-12 * scale:
        a = np.zeros((6, 6))
        a[0, 0] = a[1, 1] = a[2, 2] = n
        lower = np.array([[0.0, -sz, sy], [sz, 0.0, -sx], [-sy, sx, 0.0]])
        a[3:, :3], a[:3, 3:] = lower, lower.T
        a[3:, 3:] = np.reshape(m, (3, 3))
        eigen = np.linalg.eigvalsh(a)
        return float(eigen[0]), float(eigen[-1])
    low, high = symmetric3_eigenvalue_range(m)
    return min(n, low), max(n, high)


def symmetric3_eigenvalue_range(m: list[float]) -> tuple[float, float]:
    """(λ_min, λ_max) of a symmetric 3x3 (row-major list), closed form (Smith 1961)."""
    a00, a01, a02, _, a11, a12, _, _, a22 = m
    off = a01 * a01 + a02 * a02 + a12 * a12
    mean = (a00 + a11 + a22) / 3.0
    d0, d1, d2 = a00 - mean, a11 - mean, a22 - mean
    p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off
    if p2 <= 0.0 or off <= 1e-30 * p2:  # diagonal (or a multiple of I)
        return min(a00, a11, a22), max(a00, a11, a22)
    p = math.sqrt(p2 / 6.0)
    # det((A - mean I) / p) / 2 = cos 3φ
    b00, b11, b22, b01, b02, b12 = d0 / p, d1 / p, d2 / p, a01 / p, a02 / p, a12 / p
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = math.acos(max(-1.0, min(1.0, 0.5 * det))) / 3.0
    high = mean + 2.0 * p * math.cos(phi)
    low = mean + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return low, high


def grasp_solve_forces(
    tips: np.ndarray, origin: np.ndarray, wrench: np.ndarray, gram: GraspGram | None = None
) -> np.ndarray:
    """Ĝᵀ(ĜĜᵀ)⁻¹ w (3n,): the least tip forces that apply the wrench w (6,) about origin, closed form.

    With y = (ĜĜᵀ)⁻¹ w split as (y_f, y_m) (Schur complement on the n I block): M' y_m = w_m - s × w_f / n,
    M' = M - (|s|² I - s sᵀ)/n, y_f = (w_f + s × y_m)/n; the tip forces are y_f + y_m × r_i.
    """
    n, (sx, sy, sz), m, levers = gram if gram is not None else grasp_gram(tips, origin)
    fx, fy, fz, tx, ty, tz = np.asarray(wrench, dtype=float).tolist()
    ss = (sx * sx + sy * sy + sz * sz) / n
    a00, a01, a02 = m[0] - ss + sx * sx / n, m[1] + sx * sy / n, m[2] + sx * sz / n
    a11, a12, a22 = m[4] - ss + sy * sy / n, m[5] + sy * sz / n, m[8] - ss + sz * sz / n
    bx = tx - (sy * fz - sz * fy) / n
    by = ty - (sz * fx - sx * fz) / n
    bz = tz - (sx * fy - sy * fx) / n
    # Symmetric 3x3 solve by the adjugate.
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    yx = (c00 * bx + c01 * by + c02 * bz) / det
    yy = (c01 * bx + c11 * by + c12 * bz) / det
    yz = (c02 * bx + c12 * by + c22 * bz) / det
    px = (fx + sy * yz - sz * yy) / n
    py = (fy + sz * yx - sx * yz) / n
    pz = (fz + sx * yy - sy * yx) / n
    out = []
    for rx, ry, rz in levers:
        out += (px + yy * rz - yz * ry, py + yz * rx - yx * rz, pz + yx * ry - yy * rx)
    return np.array(out)


def internal_force(tips: np.ndarray, centroid: np.ndarray, gain: float) -> np.ndarray:
    """u_f (3n,) = k_f (p_a - p_t1, ..., p_a - p_tn): a squeeze towards the centroid, in ker Ĝ."""
    return (gain * (centroid[None, :] - tips)).reshape(-1)


@dataclass(frozen=True)
class VirtualFrame:
    """The virtual frame of n tip points and its first derivatives w.r.t. the tip points.

    The derivative matrices are computed on first use; the control loop needs only ``velocity``.
    """

    tips: np.ndarray  # (n, 3) [m]
    centroid: np.ndarray  # p_a (3,) [m]
    rotation: np.ndarray  # R_pa (3, 3), columns ρx, ρy, ρz
    euler: np.ndarray  # γ_a (3,) [rad]
    _dy_norm: float  # |p_t1 - p_t2|
    _cz: np.ndarray  # (p_t3 - p_t1) × (p_t2 - p_t1)
    _cz_norm: float

    @property
    def x(self) -> np.ndarray:
        """The task-frame state x = (p_a, γ_a) (6,)."""
        return np.concatenate([self.centroid, self.euler])

    def grasp_matrix(self) -> np.ndarray:
        """Ĝ (6, 3n) at these tips."""
        return grasp_matrix(self.tips, self.centroid)

    def angular_velocity(self, tip_velocities: np.ndarray) -> np.ndarray:
        """ω_a (3,) of the frame for tip velocities (n, 3) [m/s].

        ρ̇y = (I - ρyρyᵀ) ḋ/|d|, ρ̇z = (I - ρzρzᵀ) ċ/|c|, ρ̇x = ρ̇y × ρz + ρy × ρ̇z, ω = ½ Σ ρ_l × ρ̇_l;
        in plain floats, which is ~4x faster than NumPy on 3-vectors.
        """
        (xx, yx, zx), (xy, yy, zy), (xz, yz, zz) = self.rotation.tolist()  # rows: ρx_i, ρy_i, ρz_i
        (p1x, p1y, p1z), (p2x, p2y, p2z), (p3x, p3y, p3z) = self.tips[:3].tolist()
        (v1x, v1y, v1z), (v2x, v2y, v2z), (v3x, v3y, v3z) = tip_velocities[:3].tolist()
        dx, dy, dz = v1x - v2x, v1y - v2y, v1z - v2z
        k = yx * dx + yy * dy + yz * dz
        ny = self._dy_norm
        ydx, ydy, ydz = (dx - yx * k) / ny, (dy - yy * k) / ny, (dz - yz * k) / ny
        ax, ay, az = v3x - v1x, v3y - v1y, v3z - v1z  # ȧ, a = p3 - p1
        bx, by, bz = p2x - p1x, p2y - p1y, p2z - p1z  # b
        cx_, cy_, cz_ = p3x - p1x, p3y - p1y, p3z - p1z  # a
        ex, ey, ez = v2x - v1x, v2y - v1y, v2z - v1z  # ḃ
        # ċ = ȧ × b + a × ḃ
        cdx = ay * bz - az * by + cy_ * ez - cz_ * ey
        cdy = az * bx - ax * bz + cz_ * ex - cx_ * ez
        cdz = ax * by - ay * bx + cx_ * ey - cy_ * ex
        k = zx * cdx + zy * cdy + zz * cdz
        nz = self._cz_norm
        zdx, zdy, zdz = (cdx - zx * k) / nz, (cdy - zy * k) / nz, (cdz - zz * k) / nz
        # ρ̇x = ρ̇y × ρz + ρy × ρ̇z
        xdx = ydy * zz - ydz * zy + yy * zdz - yz * zdy
        xdy = ydz * zx - ydx * zz + yz * zdx - yx * zdz
        xdz = ydx * zy - ydy * zx + yx * zdy - yy * zdx
        wx = (xy * xdz - xz * xdy) + (yy * ydz - yz * ydy) + (zy * zdz - zz * zdy)
        wy = (xz * xdx - xx * xdz) + (yz * ydx - yx * ydz) + (zz * zdx - zx * zdz)
        wz = (xx * xdy - xy * xdx) + (yx * ydy - yy * ydx) + (zx * zdy - zy * zdx)
        return np.array([0.5 * wx, 0.5 * wy, 0.5 * wz])

    def velocity(self, tip_velocities: np.ndarray) -> np.ndarray:
        """ẋ = (ṗ_a, γ̇_a) (6,) for tip velocities (n, 3); γ̇ = S(γ)⁻¹ ω_a (caller checks cos β)."""
        wx, wy, wz = self.angular_velocity(tip_velocities).tolist()
        rows = tip_velocities.tolist()
        vx, vy, vz = rows[0]
        for ux, uy, uz in rows[1:]:
            vx, vy, vz = vx + ux, vy + uy, vz + uz
        n = len(rows)
        alpha, beta, _ = self.euler.tolist()
        return np.array([vx / n, vy / n, vz / n, *_s_solve(alpha, beta, wx, wy, wz)])

    def columns_vjp(self, weights: np.ndarray) -> np.ndarray:
        """Σ_l (∂ρ_l/∂p_t)ᵀ w_l (3n,) for column weights w = [w_x w_y w_z] (3, 3), without the matrices."""
        # In plain floats (a fifth of the NumPy form's time on 3-vectors); rows of R: (ρx_i, ρy_i, ρz_i).
        (_, yx, zx), (_, yy, zy), (_, yz, zz) = self.rotation.tolist()
        (ax_, ay_, az_), (bx_, by_, bz_), (cx_, cy_, cz_) = weights.tolist()  # rows: (w_x_i, w_y_i, w_z_i)
        # ρx = ρy × ρz: its weight w_x moves onto ρy (as ρz × w_x) and onto ρz (as -ρy × w_x).
        uyx = ay_ + (zy * cx_ - zz * bx_)
        uyy = by_ + (zz * ax_ - zx * cx_)
        uyz = cy_ + (zx * bx_ - zy * ax_)
        uzx = az_ - (yy * cx_ - yz * bx_)
        uzy = bz_ - (yz * ax_ - yx * cx_)
        uzz = cz_ - (yx * bx_ - yy * ax_)
        k = yx * uyx + yy * uyy + yz * uyz
        ny = self._dy_norm
        gx, gy, gz = (uyx - yx * k) / ny, (uyy - yy * k) / ny, (uyz - yz * k) / ny
        k = zx * uzx + zy * uzy + zz * uzz
        nz = self._cz_norm
        hx, hy, hz = (uzx - zx * k) / nz, (uzy - zy * k) / nz, (uzz - zz * k) / nz
        (p1x, p1y, p1z), (p2x, p2y, p2z), (p3x, p3y, p3z) = self.tips[:3].tolist()
        ax, ay, az = p3x - p1x, p3y - p1y, p3z - p1z  # a = p3 - p1
        bx, by, bz = p2x - p1x, p2y - p1y, p2z - p1z  # b = p2 - p1
        ahx, ahy, ahz = ay * hz - az * hy, az * hx - ax * hz, ax * hy - ay * hx  # a × h
        bhx, bhy, bhz = by * hz - bz * hy, bz * hx - bx * hz, bx * hy - by * hx  # b × h
        out = [gx + ahx - bhx, gy + ahy - bhy, gz + ahz - bhz, -gx - ahx, -gy - ahy, -gz - ahz, bhx, bhy, bhz]
        return np.array(out + [0.0] * (3 * self.tips.shape[0] - 9))

    @cached_property
    def d_columns(self) -> np.ndarray:
        """(3, 3, 3n): d_columns[l] = ∂ρ_l/∂p_t for l = x, y, z (d(v/|v|) = (I - ρρᵀ) dv / |v|)."""
        n = self.tips.shape[0]
        _, rho_y, rho_z = self.rotation.T
        d_dy = np.zeros((3, 3 * n))
        d_dy[:, 0:3], d_dy[:, 3:6] = np.eye(3), -np.eye(3)
        d_y = (np.eye(3) - np.outer(rho_y, rho_y)) @ d_dy / self._dy_norm
        a, b = self.tips[2] - self.tips[0], self.tips[1] - self.tips[0]
        d_cz = np.zeros((3, 3 * n))  # d(a × b) = -b × da + a × db, da = dp3 - dp1, db = dp2 - dp1
        sb, sa = skew(b), skew(a)
        d_cz[:, 0:3] = sb - sa
        d_cz[:, 3:6] = sa
        d_cz[:, 6:9] = -sb
        d_z = (np.eye(3) - np.outer(rho_z, rho_z)) @ d_cz / self._cz_norm
        d_x = -skew(rho_z) @ d_y + skew(rho_y) @ d_z
        return np.stack([d_x, d_y, d_z])

    @cached_property
    def omega_map(self) -> np.ndarray:
        """W (3, 3n) with ω_a = W ṗ_t."""
        d_x, d_y, d_z = self.d_columns
        rho_x, rho_y, rho_z = self.rotation.T
        return 0.5 * (skew(rho_x) @ d_x + skew(rho_y) @ d_y + skew(rho_z) @ d_z)

    def task_jacobian_tips(self, min_cos_beta: float = 1e-6) -> np.ndarray:
        """∂x/∂p_t (6, 3n): centroid rows and S(γ)⁻¹ W; raises if cos β < min_cos_beta."""
        if np.cos(self.euler[1]) < min_cos_beta:
            raise FloatingPointError(f"orientation singular: beta = {self.euler[1]:.3f} rad (cos beta ~ 0)")
        n = self.tips.shape[0]
        out = np.empty((6, 3 * n))
        out[:3] = np.tile(np.eye(3), n) / n
        out[3:] = np.linalg.solve(s_matrix(self.euler), self.omega_map)
        return out


def compute_frame(tips: np.ndarray) -> VirtualFrame:
    """Virtual frame of n >= 3 tip points (n, 3); orientation from tips 0, 1, 2 (allegro_description.frame).

    The same arithmetic as allegro_description.frame.tip_frame and transforms.euler_xyz_angles, in
    plain floats (a fifth of their time on three points); test_frame checks the two agree.
    """
    tips = np.asarray(tips, dtype=float)
    if tips.ndim != 2 or tips.shape[1] != 3 or tips.shape[0] < 3:
        raise ValueError(f"tips must have shape (n >= 3, 3), got {tips.shape}")
    rows = tips.tolist()
    (p1x, p1y, p1z), (p2x, p2y, p2z), (p3x, p3y, p3z) = rows[0], rows[1], rows[2]
    cx, cy, cz = p1x + p2x + p3x, p1y + p2y + p3y, p1z + p2z + p3z
    for px, py, pz in rows[3:]:
        cx, cy, cz = cx + px, cy + py, cz + pz
    n = len(rows)
    dx, dy, dz = p1x - p2x, p1y - p2y, p1z - p2z
    ny = math.sqrt(dx * dx + dy * dy + dz * dz)
    ax, ay, az = p3x - p1x, p3y - p1y, p3z - p1z
    bx, by, bz = p2x - p1x, p2y - p1y, p2z - p1z
    zx, zy, zz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    nz = math.sqrt(zx * zx + zy * zy + zz * zz)
    if ny < 1e-9 or nz < 1e-12:
        raise ValueError("tip points are coincident or collinear: the virtual frame is undefined")
    yx, yy, yz = dx / ny, dy / ny, dz / ny
    ux, uy, uz = zx / nz, zy / nz, zz / nz
    xx, xy, xz = yy * uz - yz * uy, yz * ux - yx * uz, yx * uy - yy * ux
    euler = (math.atan2(-uy, uz), math.asin(max(-1.0, min(1.0, ux))), math.atan2(-yx, xx))
    return VirtualFrame(
        tips,
        np.array([cx / n, cy / n, cz / n]),
        np.array([[xx, yx, ux], [xy, yy, uy], [xz, yz, uz]]),
        np.array(euler),
        ny,
        np.array([zx, zy, zz]),
        nz,
    )


def virtual_frame_of_joints(
    q: np.ndarray, model: HandModel | None = None, fingers: tuple[str, ...] = ("index", "middle", "thumb")
) -> np.ndarray:
    """X (6,) from joint angles q (16,): what the controller computes, e.g. to re-evaluate recorded trials."""
    model = model if model is not None else _default_model()
    tips = model.fingertip_positions(q)
    return virtual_frame(tips[[FINGERS.index(f) for f in fingers]])


_MODEL: list[HandModel] = []


def _default_model() -> HandModel:
    if not _MODEL:
        _MODEL.append(HandModel())
    return _MODEL[0]
