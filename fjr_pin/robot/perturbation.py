"""Parameter errors of a "true plant": scale factors on link masses, inertias, geometry, K and J.

:func:`scale_model` applies per-link factors to a Pinocchio model; :func:`random_factors`
draws the uniform ±relative factors of :meth:`~fjr_pin.robot.model.FlexibleJointRobot.perturbed`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, as_count, as_real_array, did_you_mean, per_joint
from fjr_pin.exceptions import ParameterError

__all__ = ["PERTURBABLE", "check_factors", "random_factors", "scale_model"]

#: Parameters that :meth:`FlexibleJointRobot.scaled` / :meth:`~FlexibleJointRobot.perturbed` scale.
PERTURBABLE = ("mass", "inertia", "com", "length", "stiffness", "motor_inertia")


def _check_keys(keys: Sequence[str], where: str) -> None:
    for key in keys:
        if key not in PERTURBABLE:
            raise ParameterError(
                f"unknown parameter '{key}' in `{where}`.{did_you_mean(key, PERTURBABLE)} "
                f"Valid: {', '.join(PERTURBABLE)}."
            )


def check_factors(
    factors: Mapping[str, ArrayLike], joint_names: Sequence[str]
) -> dict[str, FloatArray]:
    """Every key of :data:`PERTURBABLE` as an (n,) array of factors > 0 (missing keys: 1)."""
    _check_keys(list(factors), "factors")
    n = len(joint_names)
    return {
        key: per_joint(factors.get(key, 1.0), f"factors['{key}']", n, joint_names=joint_names)
        for key in PERTURBABLE
    }


def random_factors(
    relative: float, seed: int | np.random.Generator | None, parameters: Sequence[str], n: int
) -> dict[str, FloatArray]:
    """Independent factors U[1 − relative, 1 + relative] per joint for each of ``parameters``."""
    rel = float(as_real_array(relative, "relative"))
    if not np.isfinite(rel) or rel < 0 or rel >= 1:
        raise ParameterError(
            f"`relative` must be in [0, 1) (a fraction, 0.1 = ±10 %), but is {relative}."
        )
    params = [parameters] if isinstance(parameters, str) else list(parameters)
    _check_keys(params, "parameters")
    if not (seed is None or isinstance(seed, np.random.Generator)):
        seed = as_count(seed, "seed", 0, hint=" (it seeds numpy's default_rng)")
    rng = np.random.default_rng(seed)
    return {key: rng.uniform(1.0 - rel, 1.0 + rel, size=n) for key in params}


def scale_model(model: pin.Model, f: Mapping[str, FloatArray]) -> pin.Model:
    """A copy of ``model`` with link i (moved by joint i) scaled by the factors ``f[key][i]``.

    - ``"mass"``: link mass m_i;
    - ``"inertia"``: rotational inertia about the link's centre of mass;
    - ``"com"``: position of the link's centre of mass in its joint frame;
    - ``"length"``: link length, i.e. the placement of the joints carried by link i *and* its
      centre of mass (so for a point mass at the link end the whole geometry scales, as the
      paper's ±10 % on L).

    ``"stiffness"`` and ``"motor_inertia"`` are not model quantities and are ignored here.
    """
    out = pin.Model(model)
    inertias = [out.inertias[j] for j in range(out.njoints)]
    placements = [out.jointPlacements[j] for j in range(out.njoints)]
    for j in range(1, out.njoints):
        i = j - 1
        Y = inertias[j]
        lever = np.array(Y.lever) * f["com"][i] * f["length"][i]
        inertia = np.array(Y.inertia) * f["inertia"][i]
        out.inertias[j] = pin.Inertia(float(Y.mass) * f["mass"][i], lever, inertia)
        parent = out.parents[j]
        if parent > 0:
            P = placements[j]
            out.jointPlacements[j] = pin.SE3(
                np.array(P.rotation), np.array(P.translation) * f["length"][parent - 1]
            )
    return out
