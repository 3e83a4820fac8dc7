"""The plant's fast right-hand side for the simulator (pin.aba on a private Data, no checks)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from fjr_pin._validation import FloatArray
from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["Plant"]



class Plant:
    """Fast right-hand side of the plant, ``rhs(y, u, w, out)`` with pin.aba directly.

    Same equations as :meth:`FlexibleJointRobot.dynamics`, without argument checks:
    q̈ = ABA(q, q̇, K(θ − q) − D_l q̇ + w_l), θ̈ = J⁻¹(u + w_m − D_m θ̇ − K(θ − q)).
    """

    def __init__(self, plant: FlexibleJointRobot) -> None:
        n = plant.n_joints
        self.n = n
        self.model = plant.model
        self.data = plant.model.createData()
        self.K = np.array(plant.stiffness, dtype=float)
        self.Jinv = 1.0 / np.array(plant.motor_inertia, dtype=float)
        self.Dl = np.array(plant.link_damping, dtype=float)
        self.Dm = np.array(plant.motor_damping, dtype=float)
        self.has_Dl = bool(np.any(self.Dl != 0.0))
        self.has_Dm = bool(np.any(self.Dm != 0.0))

        self.rhs = self._make_rhs()

    def _make_rhs(self) -> Callable[[FloatArray, FloatArray, FloatArray | None, FloatArray], None]:
        """The right-hand side as a closure over local constants (no attribute lookups)."""
        n = self.n
        n2, n3 = 2 * n, 3 * n
        K, Jinv, Dl, Dm = self.K, self.Jinv, self.Dl, self.Dm
        has_Dl, has_Dm = self.has_Dl, self.has_Dm
        model, data, aba = self.model, self.data, pin.aba

        def rhs(y: FloatArray, u: FloatArray, w: FloatArray | None, out: FloatArray) -> None:
            q = y[:n]
            v = y[n:n2]
            spring = y[n2:n3] - q
            spring *= K
            out[:n] = v
            out[n2:n3] = y[n3:]
            tau = spring
            mot = u - spring
            if w is not None:
                tau = tau + w[:n]
                mot += w[n:]
            if has_Dl:
                tau = tau - Dl * v
            if has_Dm:
                mot -= Dm * y[n3:]
            out[n:n2] = aba(model, data, q, v, tau)
            mot *= Jinv
            out[n3:] = mot

        return rhs


