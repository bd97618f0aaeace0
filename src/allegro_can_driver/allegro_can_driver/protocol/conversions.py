"""Unit conversions and the per-joint PWM clamps of the V4 (allegro-v4.md, "Conversions and limits").

Encoder counts to radians is what every working V4 driver uses; torque is a PWM count with no
published calibration, so N·m ↔ PWM takes a configurable scale [PWM counts per N·m].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

NUM_JOINTS = 16
RAD_PER_COUNT = (333.3 / 65536.0) * math.pi / 180.0
INT16_MIN = -32768
INT16_MAX = 32767
# Per-joint PWM clamps in driver order: index, middle, ring share one set; the thumb has its own.
_FINGER_PWM = (375, 675, 450, 285)
_THUMB_PWM = (525, 405, 270, 270)
PWM_CLAMPS: NDArray[np.int64] = np.array(_FINGER_PWM * 3 + _THUMB_PWM, dtype=np.int64)
PWM_CLAMPS.setflags(write=False)
# Vendor and third-party code: 1.0 "torque unit" = 1200 PWM (12 V). Uncalibrated; a parameter.
DEFAULT_PWM_PER_NM = 1200.0
DEFAULT_MAX_TORQUE_NM = 0.65  # the paper's per-motor limit; spec sheet 0.70
SPEC_MAX_TORQUE_NM = 0.70  # the V4 spec sheet's maximum motor torque: the highest N·m limit a session takes
# The highest scale a session takes, 10x the vendor convention. 1200 PWM is the full 12 V, so a motor
# that reaches the spec's 0.70 N·m at all does so at <= 1200/0.70 ≈ 1714 PWM/N·m: this leaves 7x for
# friction and calibration error. At 12000 every PWM clamp is reached below 675/12000 ≈ 0.056 N·m
# (8 % of the spec torque): a larger scale makes every command but the tiniest a clamp (bang-bang).
MAX_PWM_PER_NM = 10.0 * DEFAULT_PWM_PER_NM


def counts_to_rad(counts: ArrayLike) -> NDArray[np.float64]:
    """Encoder counts (int16) to joint angle [rad]."""
    return np.asarray(counts, dtype=np.float64) * RAD_PER_COUNT


def rad_to_counts(angle: ArrayLike) -> NDArray[np.int64]:
    """Joint angle [rad] to the nearest encoder count, saturated to int16 (used by the emulator)."""
    counts = np.rint(np.asarray(angle, dtype=np.float64) / RAD_PER_COUNT)
    return np.clip(counts, INT16_MIN, INT16_MAX).astype(np.int64)


def check_scale(pwm_per_nm: float) -> float:
    """Return the scale if finite and positive, else ValueError."""
    if not math.isfinite(pwm_per_nm) or pwm_per_nm <= 0.0:
        raise ValueError(f"torque scale must be a finite positive PWM/N·m, got {pwm_per_nm!r}")
    return float(pwm_per_nm)


def nm_to_pwm(
    torque: ArrayLike, pwm_per_nm: float = DEFAULT_PWM_PER_NM, max_torque_nm: float = DEFAULT_MAX_TORQUE_NM
) -> NDArray[np.int64]:
    """16 joint torques [N·m] to PWM counts: N·m limit, scale, the per-joint PWM clamps, round.

    The PWM clamps hold whatever the torques, the scale and the N·m limit are, with the sign of
    the torque: everything is clipped as floats before the integer cast, so a huge or infinite
    product saturates at the clamp instead of wrapping round int64 (which gave INT64_MIN, i.e. full
    negative PWM). ±inf torques and ``max_torque_nm = inf`` (no N·m limit) are fine. NaN torques
    give ValueError: NaN has no sign, and a caller must never get a silent zero or a saturated
    value from it. The scale must be finite and positive (an infinite one makes 0 N·m NaN).
    What a session accepts is bounded further (``SessionConfig.validate``).
    """
    tau = np.asarray(torque, dtype=np.float64)
    if tau.shape != (NUM_JOINTS,):
        raise ValueError(f"expected {NUM_JOINTS} torques, got shape {tau.shape}")
    if np.any(np.isnan(tau)):
        raise ValueError("torques must not be NaN")
    check_scale(pwm_per_nm)
    if math.isnan(max_torque_nm) or max_torque_nm < 0.0:
        raise ValueError(f"torque limit must be >= 0 N·m (inf = none), got {max_torque_nm!r}")
    limited = np.clip(tau, -max_torque_nm, max_torque_nm)
    with np.errstate(over="ignore"):
        scaled = limited * pwm_per_nm  # may overflow to ±inf: the sign survives
    return _clip_to_clamps(scaled)


def pwm_to_nm(pwm: ArrayLike, pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> NDArray[np.float64]:
    """PWM counts to the torque [N·m] they stand for under the scale."""
    return np.asarray(pwm, dtype=np.float64) / check_scale(pwm_per_nm)


def clamp_pwm(pwm: ArrayLike) -> NDArray[np.int64]:
    """Apply the per-joint PWM clamps to 16 PWM counts (any size, ±inf included; NaN: ValueError)."""
    values = np.asarray(pwm, dtype=np.float64)
    if values.shape != (NUM_JOINTS,):
        raise ValueError(f"expected {NUM_JOINTS} PWM values, got shape {values.shape}")
    if np.any(np.isnan(values)):
        raise ValueError("PWM values must not be NaN")
    return _clip_to_clamps(values)


def _clip_to_clamps(pwm: NDArray[np.float64]) -> NDArray[np.int64]:
    # Clip as floats, then round and cast: every value is within ±675 before it becomes an integer.
    return np.rint(np.clip(pwm, -PWM_CLAMPS, PWM_CLAMPS)).astype(np.int64)
