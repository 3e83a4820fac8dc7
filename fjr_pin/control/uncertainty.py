r"""The feedforward error a relative parameter error causes along a reference.

The tracking controller's feedforward (x*, u*) is the exact inverse dynamics of the
*design* model.  On a true plant whose parameters differ, x*(t) is no longer a solution:
it is one of the true plant driven by the equivalent torque disturbance w = [w_l; w_m]
that makes up the difference.  With the true parameters (M̃, ñ, K̃, J̃) and the nominal
x* = [q_d, q̇_d, θ*, θ̇*], u*,

.. math::

   w_l(t) &= \tilde M(q_d)\ddot q_d + \tilde n(q_d, \dot q_d) + D_l\dot q_d
             + \tilde K(q_d - \theta^*),\\
   w_m(t) &= \tilde J\ddot\theta^* + D_m\dot\theta^* + \tilde K(\theta^* - q_d) - u^*

(the left sides of the true model's equations at x*; both vanish for the nominal
parameters).  Each parameter p_i (the mass, rotational inertia about the centre of mass
and centre-of-mass position of every link, each spring K_j and rotor inertia J_j) is
p_i(1 + δ_i) with |δ_i| ≤ ε (``relative``), as in
:meth:`~fjr_pin.FlexibleJointRobot.perturbed`.  w is linear in the δ of the masses,
inertias, springs and rotor inertias (the rigid-body dynamics are linear in the inertial
parameters) and quadratic in those of the centres of mass.  To first order in ε the
disturbance is w ≈ Σᵢ δᵢ ∂w/∂δᵢ, so its size per channel is bounded by

.. math::  |w_c(t)| \le \bar w_c(t)
           = \varepsilon \sum_i \Big|\frac{\partial w_c}{\partial\delta_i}(t)\Big|,

the worst signs of all the δᵢ together.  The derivatives are central differences with
step ε, exact for a dependence that is at most quadratic (so exact here up to rounding).
In closed form, the spring and rotor terms are ∂w_l/∂δ_{K_j} = −τ_j,
∂w_m/∂δ_{K_j} = τ_j and ∂w_m/∂δ_{J_j} = J_jθ̈*_j, with τ = K(θ* − q_d) the link torque
the reference needs.

:func:`feedforward_error` evaluates w̄(t) on a time grid; the H∞ tracking design scales
its disturbance channels by the peaks max_t w̄(t) (``uncertainty=`` of
:class:`~fjr_pin.HinfTrackingController`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.robot.reference import Reference

__all__ = ["UNCERTAINTY", "UNCERTAIN_PARAMETERS", "FeedforwardError", "channel_error",
           "equivalent_disturbance", "feedforward_error"]

#: relative parameter error the default design tolerates (``uncertainty="auto"`` with the
#: auto penalty): the ±10 % of the paper's robustness study and of ``robot.perturbed()``
UNCERTAINTY = 0.1
#: the parameters the relative error applies to (those of ``robot.perturbed``)
UNCERTAIN_PARAMETERS = ("mass", "inertia", "com", "stiffness", "motor_inertia")


@dataclass(frozen=True)
class FeedforwardError:
    """The bound w̄(t) of the equivalent disturbance along a reference (module docstring).

    Attributes
    ----------
    relative : float
        ε, the relative parameter error.
    times : (T,) array
        The time grid [s].
    link, motor : (T, n) arrays
        w̄_l(t), w̄_m(t) [N·m] per joint.
    """

    relative: float
    times: FloatArray
    link: FloatArray
    motor: FloatArray

    @property
    def peak(self) -> FloatArray:
        """(2n,) the channel scales [max_t w̄_l; max_t w̄_m] [N·m]."""
        return np.concatenate([self.link.max(axis=0), self.motor.max(axis=0)])

    def specification(self, gamma: float, gamma_star: float) -> dict[str, Any]:
        """What a design of attenuation γ (γ* the best) guarantees for this error.

        ``{"uncertainty", "link_disturbance", "motor_disturbance", "gamma", "gamma_star",
        "reachable", "reachable_at_gamma_star"}``: the channel sizes [N·m] and whether
        γ ≤ 1 (the tolerated tracking error is met for a disturbance at its bound; see
        the theory page), at the design's γ and at γ*.
        """
        n = self.link.shape[1]
        return {"uncertainty": self.relative, "link_disturbance": self.peak[:n].tolist(),
                "motor_disturbance": self.peak[n:].tolist(), "gamma": gamma,
                "gamma_star": gamma_star, "reachable": bool(gamma <= 1.0),
                "reachable_at_gamma_star": bool(gamma_star <= 1.0)}


def equivalent_disturbance(plant: FlexibleJointRobot, robot: FlexibleJointRobot,
                           X: FloatArray, U: FloatArray, accel: FloatArray,
                           motor_accel: FloatArray) -> FloatArray:
    """The torques w = [w_l; w_m] (T, 2n) [N·m] keeping ``plant`` on ``robot``'s feedforward.

    ``X`` (T, 4n) and ``U`` (T, n) are x* and u* of ``robot``; ``accel`` (T, n) is q̈_d and
    ``motor_accel`` (T, n) θ̈*.  The damping is the plant's (the relative error does not
    apply to it).
    """
    n = robot.n_joints
    model = plant.model
    data = model.createData()
    K, J = plant.stiffness, plant.motor_inertia
    Dl, Dm = plant.link_damping, plant.motor_damping
    out = np.empty((X.shape[0], 2 * n))
    for i in range(X.shape[0]):
        q, v, th, thd = X[i, :n], X[i, n:2 * n], X[i, 2 * n:3 * n], X[i, 3 * n:]
        tau = pin.rnea(model, data, q, v, accel[i])
        out[i, :n] = tau + Dl * v + K * (q - th)
        out[i, n:] = J * motor_accel[i] + Dm * thd + K * (th - q) - U[i]
    return out


def feedforward_error(robot: FlexibleJointRobot, reference: Reference, times: FloatArray,
                      relative: float,
                      parameters: tuple[str, ...] = UNCERTAIN_PARAMETERS) -> FeedforwardError:
    """w̄(t) of the module docstring on ``times`` for the relative error ε = ``relative``.

    Parameters
    ----------
    robot : FlexibleJointRobot
        The design model.
    reference : Reference
        q_d(t).
    times : (T,) array
        Times [s].
    relative : float
        ε in (0, 1).
    parameters : tuple of str
        Which parameters are uncertain (keys of :meth:`FlexibleJointRobot.scaled`).

    Raises
    ------
    ParameterError
        ``relative`` outside (0, 1).
    """
    eps = float(relative)
    if not 0.0 < eps < 1.0:
        raise ParameterError(f"`uncertainty` must be a relative parameter error in (0, 1) "
                             f"(0.1 = ±10 %), or None for unit torque channels; got {relative}")
    from fjr_pin.robot.feedforward import InverseDynamics
    from fjr_pin.robot.reference import as_reference

    n = robot.n_joints
    tt = np.asarray(times, dtype=float).reshape(-1)
    X, U = InverseDynamics(robot).feedforward(reference, tt)
    R = as_reference(reference, n).derivatives(tt)  # (5, T, n): q, q̇, q̈, q⃛, q⁽⁴⁾
    accel = np.asarray(R[2])
    # θ̈* from θ̇* = q̇_d + K⁻¹τ̇: differentiate the motor rate of the exact feedforward by
    # the flatness relation θ* = q_d + K⁻¹τ, i.e. θ̈* = (u* − D_mθ̇* − τ)/J
    tau = robot.stiffness * (X[:, 2 * n:3 * n] - X[:, :n])
    motor_accel = (U - robot.motor_damping * X[:, 3 * n:] - tau) / robot.motor_inertia
    total = np.zeros((tt.shape[0], 2 * n))
    for key in parameters:
        for j in range(n):
            f_up, f_dn = np.ones(n), np.ones(n)
            f_up[j], f_dn[j] = 1.0 + eps, 1.0 - eps
            w_up = equivalent_disturbance(robot.scaled({key: f_up}), robot, X, U, accel,
                                          motor_accel)
            w_dn = equivalent_disturbance(robot.scaled({key: f_dn}), robot, X, U, accel,
                                          motor_accel)
            total += np.abs(0.5 * (w_up - w_dn))
    return FeedforwardError(eps, tt, total[:, :n], total[:, n:])


def channel_error(robot: FlexibleJointRobot, reference: Reference, times: FloatArray,
                  uncertainty: float | str | None, penalty: str) -> FeedforwardError | None:
    """The :class:`FeedforwardError` that sizes a design's channels, or None (unit channels).

    ``uncertainty="auto"`` is :data:`UNCERTAINTY` with the automatic penalty
    (``penalty == "auto"``) and None otherwise; None is None; a reference that needs no
    torque (every bound 0) gives None too.
    """
    if isinstance(uncertainty, str):
        if uncertainty != "auto":
            raise ParameterError(
                f"`uncertainty` must be a relative parameter error in (0, 1), None or "
                f"'auto', got {uncertainty!r}")
        if penalty != "auto":
            return None
        uncertainty = UNCERTAINTY
    if uncertainty is None:
        return None
    from fjr_pin._validation import as_real

    fe = feedforward_error(robot, reference, times, as_real(uncertainty, "uncertainty"))
    return fe if np.max(fe.peak) > 0.0 else None
