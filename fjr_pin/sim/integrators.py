"""Explicit embedded Runge–Kutta tableaus for the sampled-mode integrator of :mod:`fjr_pin.sim`.

Dormand–Prince 5(4) (the ``RK45`` tableau of ``solve_ivp``): nodes c, stage weights a_i, the
5th-order weights b (the last row of A, FSAL) and E = b − b̂ (5th minus embedded 4th order).
The step-size controller is h ← h·min(FAC_MAX, max(FAC_MIN, SAFETY·err^{-1/5})).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DOPRI5_A", "DOPRI5_C", "DOPRI5_E", "SAFETY", "FAC_MIN", "FAC_MAX"]

# ------------------------------------------------------------------ Dormand–Prince 5(4)
DOPRI5_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
DOPRI5_A = [
    np.array([1 / 5]),
    np.array([3 / 40, 9 / 40]),
    np.array([44 / 45, -56 / 15, 32 / 9]),
    np.array([19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]),
    np.array([9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]),
    np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]),
]
#: 5th-order minus embedded 4th-order weights (7 stages, FSAL).
DOPRI5_E = np.array(
    [-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40]
)
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 10.0


