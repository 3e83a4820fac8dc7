"""Output-feedback results have no NaN row in the estimates.

The end state of a run is recorded but not measured; its x̂ is the observer's
prediction from the last sample, so ``result.estimation_error`` is finite everywhere and
an RMS over it is a number.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp


@pytest.mark.slow
@pytest.mark.parametrize("observer", ["ekf", "hinf"])
def test_estimates_are_finite_to_the_end(yang_fu: fp.FlexibleJointRobot, observer: str) -> None:
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    sensors = fp.Sensors(measure=("q", "theta"), noise_std=1e-4, seed=0)
    ctrl = fp.ObserverBased(fp.HinfTrackingController(yang_fu, ref, degree=1), sensors,
                            observer=observer)
    result = fp.simulate(yang_fu.perturbed(relative=0.1, seed=0), ctrl, 0.3, sensors=sensors)
    assert result.success
    assert result.x_hat is not None and result.estimation_error is not None
    assert np.isfinite(result.x_hat).all()
    assert np.isfinite(result.estimation_error).all()
    rms = float(np.sqrt(np.mean(result.estimation_error[:, :2] ** 2)))
    assert np.isfinite(rms)
    # the end row is a prediction, not a measurement: y stays NaN there ...
    assert result.y is not None and np.isnan(result.y[-1]).all()
    # ... and the predicted estimate is as close to the true end state as the last ones
    err = np.abs(result.estimation_error[:, :2])
    assert err[-1].max() <= 5 * err[-20:-1].max() + 1e-6


@pytest.mark.slow
def test_before_the_first_sample_there_is_no_estimate(yang_fu: fp.FlexibleJointRobot) -> None:
    sensors = fp.Sensors(measure=("q", "theta"), noise_std=1e-4, seed=0)
    ctrl = fp.ObserverBased(fp.HinfTrackingController(yang_fu, fp.Sinusoid(0.1, 1.0),
                                                      degree=1), sensors)
    assert np.isnan(ctrl.estimate_at(0.0)).all()
