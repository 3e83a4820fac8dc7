"""The user's own code failing inside simulate: a UserCodeError with the time, the state
and the original exception as __cause__, and the run up to then as its `result`."""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.control.baselines import MotorPD
from fjr_pin.exceptions import FjrPinError, UserCodeError
from fjr_pin.robot.model import FlexibleJointRobot

X0 = np.array([0.1, 0.0, 0.1, 0.0])


class Boom(Exception):
    """The user's own exception type."""


@pytest.mark.slow
@pytest.mark.parametrize("period", [1e-3, None], ids=["sampled", "continuous"])
def test_a_disturbance_that_raises_mid_run_keeps_the_run_so_far(
        spong: FlexibleJointRobot, period: float | None) -> None:
    original = Boom("sensor table exhausted")

    def w(t: float) -> np.ndarray:
        if t >= 0.05:
            raise original
        return np.zeros(2)

    ref = fp.Sinusoid(0.2, 2.0)
    with pytest.raises(UserCodeError) as info:
        fp.simulate(spong, MotorPD(spong, ref), 0.2, disturbance=w,
                    options=fp.SimulationOptions(control_period=period))
    err = info.value
    assert err.__cause__ is original and err.where == "disturbance"
    assert err.t is not None and 0.05 <= err.t < 0.05 + 2e-3
    res = err.result
    assert isinstance(res, fp.SimulationResult)
    assert 0.0 < res.t[-1] <= err.t and np.all(np.isfinite(res.x))
    if period is not None:  # every sample up to the failing interval is kept
        assert res.t[-1] >= 0.05 - 2e-3
    assert err.x is not None and np.array_equal(err.x, res.x[-1])
    assert str(err).startswith(f"the disturbance raised Boom: sensor table exhausted at "
                               f"t = {err.t:.6g} s (state x = [")
    assert str(err).endswith("fix the disturbance (the original exception is this error's "
                             "__cause__; the run up to then is the error's `result`)")
    assert isinstance(err, FjrPinError) and isinstance(err, RuntimeError)


def test_a_disturbance_that_raises_at_once_is_a_user_code_error(
        spong: FlexibleJointRobot) -> None:
    def w(t: float) -> np.ndarray:
        raise KeyError("w_l")

    with pytest.raises(UserCodeError, match=r"^the disturbance raised KeyError: 'w_l' at "
                                            r"t = 0 s; fix the disturbance") as info:
        fp.simulate(spong, MotorPD(spong, fp.Sinusoid(0.2, 2.0)), 0.1, disturbance=w)
    assert isinstance(info.value.__cause__, KeyError) and info.value.result is None


@pytest.mark.parametrize("period", [1e-3, None], ids=["sampled", "continuous"])
def test_a_controller_function_that_raises_at_the_start(spong: FlexibleJointRobot,
                                                        period: float | None) -> None:
    original = ZeroDivisionError("division by zero")

    def law(t: float, x: np.ndarray) -> np.ndarray:
        raise original

    with pytest.raises(UserCodeError) as info:
        fp.simulate(spong, law, 0.1, x0=X0, options=fp.SimulationOptions(control_period=period))
    err = info.value
    assert err.__cause__ is original and err.where == "controller" and err.t == 0.0
    assert err.x is not None and np.array_equal(err.x, X0)
    assert str(err) == ("the controller raised ZeroDivisionError: division by zero at t = 0 s "
                        "(state x = [0.1 0.  0.1 0. ]); fix the controller (the original "
                        "exception is this error's __cause__)")


class _BadReference(fp.Sinusoid):
    """A user's reference that fails beyond t = 0.05 s."""

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        if np.max(t) > 0.05:
            raise ValueError("no data after 0.05 s")
        return super()._derivatives(t)


@pytest.mark.parametrize("period", [1e-3, None], ids=["sampled", "continuous"])
def test_a_reference_that_raises_is_a_user_code_error(spong: FlexibleJointRobot,
                                                      period: float | None) -> None:
    ctrl = MotorPD(spong, _BadReference(0.2, 2.0))
    with pytest.raises(UserCodeError, match=r"^the reference raised ValueError: no data "
                                            r"after 0\.05 s; fix the reference") as info:
        fp.simulate(spong, ctrl, 0.2, options=fp.SimulationOptions(control_period=period))
    assert isinstance(info.value.__cause__, ValueError) and info.value.where == "reference"


def test_library_errors_of_the_controller_are_not_rewrapped(spong: FlexibleJointRobot) -> None:
    def law(t: float, x: np.ndarray) -> np.ndarray:
        raise fp.ParameterError("`gain` must be positive")

    with pytest.raises(fp.ParameterError, match="^`gain` must be positive$"):
        fp.simulate(spong, law, 0.1, x0=X0)


@pytest.mark.parametrize("engine", ["lockstep", "singles"])
def test_simulate_batch_wraps_the_users_code_too(spong: FlexibleJointRobot,
                                                 engine: str) -> None:
    class FailingLaw(MotorPD):
        def sampled_law(self, times: np.ndarray, periods: np.ndarray):  # type: ignore[no-untyped-def]
            def law(k: int, X: np.ndarray) -> np.ndarray:
                raise KeyError("gain table")
            return law

    ctrl = FailingLaw(spong, fp.Sinusoid(0.1, 1.0))
    with pytest.raises(UserCodeError, match=r"^the controller raised KeyError: 'gain table' "
                                            r"at t = 0 s \(state x = \[") as info:
        fp.simulate_batch([spong, spong], ctrl, 0.05, engine=engine)
    assert isinstance(info.value.__cause__, KeyError)

    def w(t: float) -> np.ndarray:
        if t > 0.02:
            raise Boom("wind data ends")
        return np.zeros(2)

    with pytest.raises(UserCodeError, match=r"^the disturbance raised Boom: wind data ends "
                                            r"at t = 0\.02\d* s") as info:
        fp.simulate_batch([spong, spong], MotorPD(spong, fp.Sinusoid(0.1, 1.0)), 0.05,
                          disturbance=w, engine=engine)
    assert isinstance(info.value.__cause__, Boom) and 0.02 < (info.value.t or 0) < 0.022
