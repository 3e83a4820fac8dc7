"""The plant's fast right-hand side for the simulator (pin.aba on a private Data, no checks)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from fjr_pin._validation import FloatArray
from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["Plant", "linear_part"]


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
        #: ``[L | 0]ᵀ`` of :func:`linear_part`, (4n + 1, 4n): ``[x, 1] @ LTa`` is ẋ except
        #: q̈ (those rows hold τ); the last row is the input/disturbance bias (:meth:`bias`)
        self.LTa = np.zeros((4 * n + 1, 4 * n))
        self.LTa[: 4 * n] = linear_part(*(np.broadcast_to(a, n) for a in (
            self.K, self.Jinv, self.Dl, self.Dm))).T

    def bias(self, u: FloatArray, w: FloatArray | None) -> None:
        """Set the last row of :attr:`LTa` to ``[0, w_l, 0, J⁻¹(u + w_m)]`` (w may be None)."""
        n = self.n
        row = self.LTa[4 * n]
        if w is None:
            np.multiply(u, self.Jinv, out=row[3 * n :])
        else:
            row[n : 2 * n] = w[:n]
            np.add(u, w[n:], out=row[3 * n :])
            row[3 * n :] *= self.Jinv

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




def linear_part(K: FloatArray, Jinv: FloatArray, Dl: FloatArray, Dm: FloatArray) -> FloatArray:
    r"""The constant matrix L of the Spong model's right-hand side, ``(..., 4n, 4n)``.

    With x = [q, q̇, θ, θ̇] the model is ẋ = L x + [0, w_l, 0, J⁻¹(u + w_m)] except in the
    rows of q̈, where L x holds the spring and damping torque τ = K(θ − q) − D_l q̇ that
    ABA turns into q̈ = ABA(q, q̇, τ + w_l).  ``K, Jinv, Dl, Dm`` are (n,) or stacked (B, n).
    """
    K, Jinv, Dl, Dm = (np.asarray(a, dtype=float) for a in (K, Jinv, Dl, Dm))
    n = K.shape[-1]
    L = np.zeros((*K.shape[:-1], 4 * n, 4 * n))
    i = np.arange(n)
    L[..., i, n + i] = 1.0                  # q̇
    L[..., n + i, i] = -K                   # τ = K(θ − q) − D_l q̇
    L[..., n + i, n + i] = -Dl
    L[..., n + i, 2 * n + i] = K
    L[..., 2 * n + i, 3 * n + i] = 1.0      # θ̇
    L[..., 3 * n + i, i] = Jinv * K         # θ̈ = J⁻¹(K(q − θ) − D_m θ̇) (+ J⁻¹u)
    L[..., 3 * n + i, 2 * n + i] = -Jinv * K
    L[..., 3 * n + i, 3 * n + i] = -Jinv * Dm
    return L
