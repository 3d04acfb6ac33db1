"""The experimental settings of Islam et al. (section 3), converted to SI.

The paper's numbers are in the units of the PHANToM's HDAPI: torque in mN·m, so inertial
parameters in g·m² (1 g·m²·s⁻² = 1 mN·m) and gravity parameters θ7, θ8 in mN·m
(docs/model.md §7; read literally in SI they would exceed the device by 10³–10⁵). Changing
the torque unit by 10³ leaves λ0, the observer (H1, H2, ε), the dwell times and the sampling
period unchanged, and scales gains, θ and Γ by 10⁻³. Each constant below gives the paper's
value and unit beside its conversion. Arrays are float64 and read-only.
"""

from __future__ import annotations

import numpy as np

from phantom_mmac.policies.candidates import CandidateGrid

MNM = 1e-3  # 1 mN·m = 1e-3 N·m
GM2 = 1e-3  # 1 g·m² = 1e-3 kg·m²


def _frozen(a: np.ndarray) -> np.ndarray:
    # Shared module constants: an in-place edit by one caller would silently change the others.
    a = np.asarray(a, dtype=np.float64)
    a.flags.writeable = False
    return a


LAMBDA0 = 2.0  # paper: λ0 = 2 [1/s]; λ = λ0 / (1 + ‖e1‖)
KP = _frozen(np.diag([750.0, 1200.0, 1200.0]) * MNM)  # paper: diag(750, 1200, 1200) mN·m/rad
KD = _frozen(np.diag([500.0, 800.0, 800.0]) * MNM)  # paper: diag(500, 800, 800) mN·m·s/rad

# θ̇ = −Γ Yᵀ S: Y and S do not depend on the torque unit, so Γ scales like θ, by 1e-3.
GAMMA_STATE_FEEDBACK = _frozen(500.0 * GM2 * np.eye(8))  # paper: Γ = 500·I₈ (Theorem 2 / CAC)
GAMMA_OUTPUT_FEEDBACK = _frozen(1.0 * GM2 * np.eye(8))  # paper: Γ = I₈ (output-feedback CAC)

# Observer (3): H1/ε in 1/s and H2/ε² in 1/s², with H1, H2 dimensionless (applied as H·I₃).
OBSERVER_H1 = 15.0  # paper: H1 = 15·I₃
OBSERVER_H2 = 5.0  # paper: H2 = 5·I₃
OBSERVER_EPSILON = 0.05  # paper: ε = 0.05 [s]

DWELL_STATE_FEEDBACK = 0.003  # paper: t_d = 0.003 s (Theorem 2)
DWELL_OUTPUT_FEEDBACK = 0.005  # paper: t_d = 0.005 s (Theorem 3)
K_F = 0.0  # paper: k_f1 = k_f2 = 0; slack k_f of V̇ + λmin(Π)‖e‖² ≤ k_f, in mW → W (×1e-3)
CONTROL_PERIOD = 0.005  # paper: sampling time 0.005 s (200 Hz)

# Half-widths of the grids Ω1 … Ω8: θ ∈ [−bound, +bound].
THETA_BOUND = _frozen(
    np.array([70.0, 80.0, 60.0, 120.0, 20.0, 20.0, 320.0, 320.0])
    * np.array([GM2] * 6 + [MNM] * 2)  # paper: θ1–θ6 in g·m², θ7, θ8 in mN·m
)

GRID_COUNT = 11
"""Default number of grid values per parameter.

The paper is ambiguous: it writes Ω1 = ∪_{i=1}^{11} Ω1i, "11 subsets", but lists the values
as {−70, −63, …, 63, 70}, a step of 7 that gives 21 values (likewise for Ω2 … Ω8). We take
11 evenly spaced values over the stated bounds (step 14 for θ1) by default; :func:`paper_grid`
takes the count as a parameter (21 reproduces the listed steps).
"""


def paper_grid(count: int = GRID_COUNT) -> CandidateGrid:
    """The grid Ω1 × … × Ω8: ``count`` evenly spaced values in ``[−THETA_BOUND, +THETA_BOUND]``.

    ``count`` ≥ 2 (an odd count includes θ = 0 exactly). SI: kg·m² for θ1–θ6, N·m for θ7, θ8.
    """
    return CandidateGrid.uniform(-THETA_BOUND, THETA_BOUND, count)
