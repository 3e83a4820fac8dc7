"""fp.weights / fp.input_weights: penalty weights from tolerated deviations."""

from __future__ import annotations

import numpy as np
import pytest

from fjr_pin.control import input_weights, weights
from fjr_pin.exceptions import DimensionError, ParameterError


def test_a_deviation_at_its_tolerance_costs_one():
    """xᵀQx = 1 when x is one state at its tolerance (and 0 for an inf tolerance);
    uᵀRu = 1 for one input at its tolerated torque."""
    tol = {"q": [0.01, 0.02], "qdot": 0.1, "theta": 0.05, "thetadot": [np.inf, 0.5]}
    Q = weights(2, **tol)
    full = np.concatenate([np.broadcast_to(np.asarray(tol[k], dtype=float), (2,))
                           for k in ("q", "qdot", "theta", "thetadot")])
    for i, d in enumerate(full):
        x = np.zeros(8)
        x[i] = 1.0 if np.isinf(d) else d
        assert x @ np.diag(Q) @ x == pytest.approx(0.0 if np.isinf(d) else 1.0)
    R = input_weights(2, u=[10.0, 5.0])
    for j, d in enumerate([10.0, 5.0]):
        u = np.zeros(2)
        u[j] = d
        assert u @ np.diag(R) @ u == pytest.approx(1.0)


def test_motor_tolerances_default_to_the_link_ones(spong):
    np.testing.assert_array_equal(weights(spong, q=0.1, qdot=1.0),
                                  weights(spong, q=0.1, qdot=1.0, theta=0.1, thetadot=1.0))


def test_same_design_as_the_squared_weights(spong):
    """The controller built from tolerances equals the one built from Q = 1/tol²."""
    import fjr_pin as fp

    ref = fp.Sinusoid(0.5, 2.0)
    a = fp.HinfTrackingController(spong, ref, degree=1,
                                  state_weight=weights(spong, q=0.1, qdot=1.0))
    b = fp.HinfTrackingController(spong, ref, degree=1, state_weight=[100.0, 1.0, 100.0, 1.0])
    x = np.array([0.05, -0.1, 0.02, 0.3])
    np.testing.assert_allclose(a.designs[0].feedback(x), b.designs[0].feedback(x), rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"q": 0.0, "qdot": 1.0}, ParameterError, "`q` must be > 0"),
        ({"q": -1.0, "qdot": 1.0}, ParameterError, "`q` must be > 0"),
        ({"q": 0.1, "qdot": float("nan")}, ParameterError, "`qdot` must be finite"),
        ({"q": [0.1, 0.2, 0.3], "qdot": 1.0}, DimensionError, "`q` must be a scalar"),
    ],
)
def test_bad_tolerances_name_the_state(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        weights(2, **kwargs)


def test_bad_robot_argument():
    with pytest.raises(ParameterError, match="number of joints"):
        weights(0, q=0.1, qdot=1.0)
    with pytest.raises(ParameterError, match="FlexibleJointRobot"):
        input_weights("ur5", u=1.0)  # type: ignore[arg-type]
