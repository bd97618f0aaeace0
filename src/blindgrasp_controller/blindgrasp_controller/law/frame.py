"""The virtual (task) frame of the paper, from fingertip points only.

x = (p_a, γ_a): p_a the centroid of the n tip points; R_pa = [ρx ρy ρz] from tips 1, 2, 3
(index, middle, thumb by default); γ_a the XYZ Euler angles of R_pa (R = Rx(α) Ry(β) Rz(γ)),
with β = asin(ρz1) (the paper prints sqrt(1 - ρz1²), which is cos β) and atan2 for α, γ. The frame
itself is allegro_description.frame (the simulator and the trial analysis use the same one); this
module adds its derivatives and the wrench maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from allegro_description import transforms
from allegro_description.frame import tip_frame, virtual_frame
from allegro_description.joints import FINGERS
from blindgrasp_controller.hand_model import HandModel, cross, skew

# The shared XYZ Euler convention (allegro_description.transforms): R = Rx(α) Ry(β) Rz(γ).
wrap_angle = transforms.wrap_angle
euler_xyz = transforms.euler_xyz_angles
rotation_xyz = transforms.euler_xyz_matrix


def s_matrix(gamma: np.ndarray) -> np.ndarray:
    """S(γ) with ω_a = S(γ) γ̇ (angular velocity in the palm frame) for XYZ Euler angles."""
    a, b = gamma[0], gamma[1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    return np.array([[1.0, 0.0, sb], [0.0, ca, -sa * cb], [0.0, sa, ca * cb]])


def s_solve(gamma: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """γ̇ = S(γ)⁻¹ ω in closed form (det S = cos β; the caller keeps cos β away from 0)."""
    a, b = float(gamma[0]), float(gamma[1])
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    wx, wy, wz = omega.tolist()
    rate_gamma = (ca * wz - sa * wy) / cb
    return np.array([wx - sb * rate_gamma, ca * wy + sa * wz, rate_gamma])


def s_transpose_solve(gamma: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Y = S(γ)⁻ᵀ u in closed form: the moment whose Euler-angle generalised force is u."""
    a, b = float(gamma[0]), float(gamma[1])
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    u1, u2, u3 = torque.tolist()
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
        omega = self.angular_velocity(tip_velocities)
        return np.concatenate([tip_velocities.mean(axis=0), s_solve(self.euler, omega)])

    def columns_vjp(self, weights: np.ndarray) -> np.ndarray:
        """Σ_l (∂ρ_l/∂p_t)ᵀ w_l (3n,) for column weights w = [w_x w_y w_z] (3, 3), without the matrices."""
        _, rho_y, rho_z = self.rotation.T
        w_x, w_y, w_z = weights.T
        # ρx = ρy × ρz: its weight moves onto ρy (as ρz × w_x) and onto ρz (as -ρy × w_x).
        u_y = w_y + cross(rho_z, w_x)
        u_z = w_z - cross(rho_y, w_x)
        g_y = (u_y - rho_y * (rho_y @ u_y)) / self._dy_norm
        h = (u_z - rho_z * (rho_z @ u_z)) / self._cz_norm
        a, b = self.tips[2] - self.tips[0], self.tips[1] - self.tips[0]
        a_h, b_h = cross(a, h), cross(b, h)
        out = np.zeros(3 * self.tips.shape[0])
        out[0:3] = g_y + a_h - b_h
        out[3:6] = -g_y - a_h
        out[6:9] = b_h
        return out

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
    """Virtual frame of n >= 3 tip points (n, 3); orientation from tips 0, 1, 2 (allegro_description.frame)."""
    f = tip_frame(tips)
    return VirtualFrame(
        np.asarray(tips, dtype=float), f.centroid, f.rotation, euler_xyz(f.rotation), f.dy_norm, f.cz, f.cz_norm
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
