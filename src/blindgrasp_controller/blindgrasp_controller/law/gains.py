"""PID gains of the manipulation law: given directly or through the ε rule, and the paper's profiles."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PidGains:
    """Diagonal task-frame gains (6,) each: translation [N/m, N/(m s), N s/m], rotation [N m/rad, ...]."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (6,) or not np.all(np.isfinite(value)) or np.any(value < 0.0):
                raise ValueError(f"{name} must be 6 finite values >= 0, got {value!r}")
            object.__setattr__(self, name, value)

    def scaled(
        self, kp: np.ndarray | None = None, ki: np.ndarray | None = None, kd: np.ndarray | None = None
    ) -> PidGains:
        """Per-axis scaled copy (e.g. a smaller K_d for a sampled plant)."""
        one = np.ones(6)
        return PidGains(
            self.kp * (one if kp is None else np.asarray(kp, dtype=float)),
            self.ki * (one if ki is None else np.asarray(ki, dtype=float)),
            self.kd * (one if kd is None else np.asarray(kd, dtype=float)),
        )


def epsilon_rule(m_bar: np.ndarray, k1: np.ndarray, k2: np.ndarray, epsilon: float) -> PidGains:
    """Eq. (PID gains as fl gains): K_p = M̄(K1 + K2/ε), K_i = M̄K1/ε, K_d = M̄(K2 + I/ε), diagonal."""
    m_bar, k1, k2 = (np.broadcast_to(np.asarray(v, dtype=float), (6,)) for v in (m_bar, k1, k2))
    if not np.isfinite(epsilon) or epsilon <= 0.0:
        raise ValueError(f"epsilon must be > 0, got {epsilon}")
    if np.any(m_bar <= 0.0) or np.any(k1 <= 0.0) or np.any(k2 <= 0.0):
        raise ValueError("M_bar, K1 and K2 must be positive")
    return PidGains(m_bar * (k1 + k2 / epsilon), m_bar * k1 / epsilon, m_bar * (k2 + 1.0 / epsilon))


# The paper's hardware gains (hand-tuned; not from the ε rule).
PAPER_HARDWARE = PidGains(
    kp=np.array([500.0, 500.0, 500.0, 0.28, 0.28, 0.28]),
    ki=np.array([50.0, 50.0, 50.0, 0.6, 0.6, 0.6]),
    kd=np.array([0.008, 0.008, 0.008, 0.16, 0.16, 0.16]),
)
# The paper's simulation: M̄ = diag(1, 1, 1, .01, .01, .01), K1 = I, K2 = 2.5 I, ε = 0.008.
PAPER_SIM_M_BAR = np.array([1.0, 1.0, 1.0, 0.01, 0.01, 0.01])
PAPER_SIM_K1 = 1.0
PAPER_SIM_K2 = 2.5
PAPER_SIM_EPSILON = 0.008
PAPER_SIMULATION = epsilon_rule(PAPER_SIM_M_BAR, np.full(6, PAPER_SIM_K1), np.full(6, PAPER_SIM_K2), PAPER_SIM_EPSILON)
PROFILES: dict[str, PidGains] = {"paper_hardware": PAPER_HARDWARE, "paper_simulation": PAPER_SIMULATION}
