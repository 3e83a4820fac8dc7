r"""Penalty weights in the user's units: "how much deviation do I tolerate?".

The H∞ penalty is z = [h(x); R^{1/2}u] with h(x) = Q^{1/2}x (:class:`fjr_pin.HinfProblem`,
``state_weight`` = Q, ``input_weight`` = R).  A weight of 100 on q therefore means
Q = 10⁴, which is easy to get wrong by a square.  These helpers take *tolerances*
instead and return the Q and R to pass:

.. math::  Q = \operatorname{diag}(1/\Delta x_i^2), \qquad R = \operatorname{diag}(1/\Delta u_j^2),

so that z_i = x_i / Δx_i: a state deviation equal to its tolerance Δx_i costs as much
as a torque deviation equal to its tolerance Δu_j (each contributes ½ to ½|z|²).  A
tolerance of ``inf`` gives weight 0 (that state is not penalised).

>>> import fjr_pin as fp
>>> Q = fp.weights(2, q=0.01, qdot=0.1)   # 0.01 rad on q and θ, 0.1 rad/s on q̇ and θ̇
>>> R = fp.input_weights(2, u=10.0)       # 10 N·m of feedback torque
>>> Q.tolist()[:2], R.tolist()
([10000.0, 10000.0], [0.01, 0.01])

Both return plain arrays, the per-state / per-input weight vectors that
``state_weight=`` and ``input_weight=`` of :class:`fjr_pin.HinfProblem` and
:class:`fjr_pin.HinfTrackingController` accept.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, per_joint
from fjr_pin.exceptions import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot


__all__ = ["input_weights", "weights"]


def _n_joints(robot: FlexibleJointRobot | int) -> tuple[int, list[str] | None]:
    if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)):
        n = getattr(robot, "n_joints", None)
        if not isinstance(n, int):
            raise ParameterError(
                f"`robot` must be a FlexibleJointRobot or a number of joints, got {robot!r}"
            )
        return n, list(getattr(robot, "joint_names", [])) or None
    if int(robot) < 1:
        raise ParameterError(f"the number of joints must be >= 1, got {robot}")
    return int(robot), None


def _inverse_square(tol: ArrayLike, name: str, n: int, names: list[str] | None,
                    unit: str) -> FloatArray:
    arr = per_joint(tol, name, n, joint_names=names, positive=True, unit=unit,
                    allow_inf=True)
    return np.asarray(1.0 / arr**2, dtype=float)


def weights(
    robot: FlexibleJointRobot | int,
    *,
    q: ArrayLike,
    qdot: ArrayLike,
    theta: ArrayLike | None = None,
    thetadot: ArrayLike | None = None,
) -> FloatArray:
    """Per-state weights Q (4n,) for ``state_weight=`` from tolerated deviations.

    Parameters
    ----------
    robot : FlexibleJointRobot or int
        The robot (for n and joint names in messages) or n.
    q, qdot : float or (n,) array
        Tolerated link position error Δq [rad] and rate error Δq̇ [rad/s], > 0 (``inf``:
        not penalised).
    theta, thetadot : float or (n,) array, optional
        Tolerated motor position Δθ [rad] and rate Δθ̇ [rad/s] deviations; default the
        link values ``q`` and ``qdot``.

    Returns
    -------
    (4n,) ndarray
        Q_ii = 1/Δx_i², in the state order x = [q, q̇, θ, θ̇].
    """
    n, names = _n_joints(robot)
    blocks = [
        _inverse_square(q, "q", n, names, "rad"),
        _inverse_square(qdot, "qdot", n, names, "rad/s"),
        _inverse_square(q if theta is None else theta, "theta", n, names, "rad"),
        _inverse_square(qdot if thetadot is None else thetadot, "thetadot", n, names,
                        "rad/s"),
    ]
    return np.concatenate(blocks)


def input_weights(robot: FlexibleJointRobot | int, *, u: ArrayLike) -> FloatArray:
    """Per-input weights R (n,) for ``input_weight=`` from a tolerated feedback torque.

    ``u`` [N·m] (float or (n,), > 0): R_jj = 1/Δu_j².  With :func:`weights`, a torque
    deviation of Δu_j costs as much as a state deviation equal to its tolerance.
    """
    n, names = _n_joints(robot)
    arr = per_joint(u, "u", n, joint_names=names, positive=True, unit="N·m")
    return np.asarray(1.0 / arr**2, dtype=float)
