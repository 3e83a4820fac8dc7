"""The singular-perturbation composite law of the literature, as a baseline."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller, HoldRule, SampledLaw
from fjr_pin.control.baselines import CompositePID

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.robot.reference import Reference

__all__ = ["SPComposite"]


class SPComposite(CompositePID):
    r"""The singular-perturbation composite law of the literature, as a baseline.

    After Spong (1987) and Spong, Khorasani & Kokotović (1987):

    .. math::
        u &= (M(q) + J)\big(\ddot q_d - K_d\dot e - K_p e\big) + C(q,\dot q)\dot q + g(q)
             + (D_l + D_m)\dot q + J K^{-1}\ddot\tau_d
             + K_v\big(K^{-1}\dot\tau_d - (\dot\theta - \dot q)\big),

    with e = q − q_d(t) [rad] and τ_d(t) = M(q_d)q̈_d + C(q_d, q̇_d)q̇_d + g(q_d) + D_l q̇_d
    the link torque the reference needs [N·m].  The first line is computed torque on the
    slow (rigid, θ = q) model, whose inertia includes the rotors; J K⁻¹τ̈_d is the
    first-order correction of the fast time scale, the motor torque that accelerates the
    spring twist K⁻¹τ_d the reference needs; the last term damps the twist rate about
    K⁻¹τ̇_d.  K⁻¹τ_d = θ*(t) − q_d(t) of the exact inverse dynamics, so both corrections
    come from x*(t) and u*(t) (see :meth:`_flexible_rows`).  It leaves out
    the motor-damping term D_m K⁻¹τ̇_d of the exact feedforward, as the literature's law
    does.

    It is :class:`CompositePID` with no integral action, ``twist_reference="desired"``
    and the flexible feedforward; :mod:`fjr_pin.control.tuning` tunes it by the same
    protocol as the other baselines (``BASELINE_SPACES["SP composite"]``).

    Parameters
    ----------
    robot, reference
        Design model and joint reference.
    proportional_gain : float or (n,)
        K_p [s⁻²] (on e, multiplied by the inertia M(q) + J).
    derivative_gain : float or (n,)
        K_d [s⁻¹].
    fast_damping : float, (n,) or "auto"
        K_v [N·m·s/rad]; ``"auto"``:
        :func:`~fjr_pin.control.baselines.auto_fast_damping` (twist damping ratio 0.7).
    hold : {"average", "midpoint", "start"}
        How ``sampled`` averages the reference terms (q̈_d and J K⁻¹τ̈_d) over a hold
        interval.

    Default tuning
    --------------
    A double pole of the slow error dynamics ë + K_d ė + K_p e = 0 at −ω_s, ω_s = 3 rad/s:
    K_p = ω_s² = 9, K_d = 2ω_s = 6 (the conservative bandwidth of :class:`CompositePID`;
    tune it per robot).
    """

    name = "SP composite"

    def __init__(
        self,
        robot: FlexibleJointRobot,
        reference: Reference,
        *,
        proportional_gain: ArrayLike = 9.0,
        derivative_gain: ArrayLike = 6.0,
        fast_damping: ArrayLike | str = "auto",
        hold: HoldRule = "average",
    ) -> None:
        super().__init__(robot, reference, proportional_gain=proportional_gain,
                         derivative_gain=derivative_gain, integral_gain=0.0,
                         fast_damping=fast_damping, twist_reference="desired", hold=hold)
        self.name = "SP composite"

    def _flexible_rows(self, ts: FloatArray) -> FloatArray:
        r"""J K⁻¹τ̈_d(t) at the times ``ts`` (m,) [N·m], rows (m, n).

        With the exact flexible-joint inverse dynamics θ* = q_d + K⁻¹τ_d (τ_d the link
        torque the reference needs, damping included) and the motor equation
        J θ̈* + D_m θ̇* + K(θ* − q_d) = u*, the term is J(θ̈* − q̈_d) =
        u* − D_m θ̇* − K(θ* − q_d) − J q̈_d: no derivative beyond those of u*.
        """
        n = self.n_joints
        tt = np.asarray(ts, dtype=float).reshape(-1)
        pairs = [self.desired(float(t)) for t in tt]  # x*, u* from the controller's memo
        xs = np.array([x for x, _ in pairs]).reshape(-1, 4 * n)
        us = np.array([u for _, u in pairs]).reshape(-1, n)
        acc_d = np.asarray(self.reference.derivatives(tt)[2], dtype=float).reshape(-1, n)
        robot = self.robot
        twist = xs[:, 2 * n:3 * n] - xs[:, :n]
        out: FloatArray = (us - robot.motor_damping * xs[:, 3 * n:] - robot.stiffness * twist
                           - robot.motor_inertia * acc_d)
        return out

    def _law(self, t: float, x: FloatArray, x_star: FloatArray,
             period: float | None, integral: FloatArray | None = None) -> FloatArray:
        """The composite law of :class:`CompositePID` plus the held J K⁻¹τ̈_d."""
        u: FloatArray = (super()._law(t, x, x_star, period, integral)
                         + self._held("flex_ff", t, period, self._flexible_rows))
        return u

    def _group_law(self, ctrls: Sequence[Controller] | None, times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
        """The stacked law of :class:`CompositePID` plus the held J K⁻¹τ̈_d.

        One row per sample time, added to every loop's row.
        """
        inner = super()._group_law(ctrls, times, periods)
        flex = self._held_many("flex_ff", times.tolist(), periods.tolist(),
                               self._flexible_rows)

        def law(k: int, X: NDArray[np.float64], pos: NDArray[np.intp] | None = None
                ) -> NDArray[np.float64]:
            U: NDArray[np.float64] = inner(k, X, pos) + flex[k]  # type: ignore[call-arg]
            return U

        return law

    def __repr__(self) -> str:
        return (
            f"SPComposite(Kp={self.proportional_gain.tolist()}, "
            f"Kd={self.derivative_gain.tolist()}, "
            f"Kv={np.round(self.fast_damping, 4).tolist()})"
        )
