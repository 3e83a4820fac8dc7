"""SimulationOptions: one checked, printable, recorded set of options for every loop."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.exceptions import ArgumentError, ConfigError, ParameterError
from fjr_pin.sim.options import FIELDS

T_FINAL = 0.1


@pytest.fixture(scope="module")
def linear(spong, ref):  # type: ignore[no-untyped-def]
    return fp.HinfTrackingController(spong, ref, degree=1)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("control_period", -1e-3, r"`control_period` must be a finite number > 0 \[s\] \(or None\)"),
    ("rtol", 0.0, r"`rtol` must be a finite number > 0"),
    ("atol", -1.0, r"`atol` must hold finite numbers >= 0"),
    ("torque_limit", [1.0, -2.0], r"`torque_limit` must hold numbers > 0 \[N·m\]"),
    ("record_every", 0, r"`record_every` must be an integer >= 1"),
    ("max_steps", 2.5, r"`max_steps` must be an integer >= 1"),
    ("method", 4, r"`method` must be a method name"),
    ("max_wall_time", float("nan"), r"`max_wall_time` must be a finite number > 0"),
])
def test_bad_fields_are_refused_when_made(field, value, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ParameterError, match=match):
        fp.SimulationOptions(**{field: value})


def test_options_are_frozen_printable_and_recorded() -> None:
    """Frozen; str lists every field; to_dict is JSON and rebuilds equal options."""
    o = fp.SimulationOptions(control_period=5e-3, torque_limit=[2.0, np.inf], rtol=1e-6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.rtol = 1.0  # type: ignore[misc]
    text = str(o)
    assert [line.split()[0] for line in text.splitlines()] == list(FIELDS)
    assert "0.005" in text and "(2.0, inf)" in text
    d = json.loads(json.dumps(o.to_dict()))
    assert d["torque_limit"] == [2.0, "inf"] and d["control_period"] == 5e-3
    assert fp.SimulationOptions(**{**d, "torque_limit": [2.0, float("inf")]}) == o
    assert o.replace(rtol=1e-7).rtol == 1e-7 and o.rtol == 1e-6
    with pytest.raises(ArgumentError, match=r"no field\(s\) \['rtl'\]"):
        o.replace(rtl=1.0)


def test_old_keywords_still_work_with_a_deprecation_warning(spong, linear) -> None:  # type: ignore[no-untyped-def]
    """simulate(rtol=...) equals simulate(options=SimulationOptions(rtol=...)), and warns."""
    new = fp.simulate(spong, linear, T_FINAL, options=fp.SimulationOptions(rtol=1e-6,
                                                                           torque_limit=40.0))
    with pytest.warns(DeprecationWarning,
                      match=r"simulate\(rtol=1e-06, torque_limit=40.0\) is deprecated; pass "
                            r"options=fp.SimulationOptions\(rtol=1e-06, torque_limit=40.0\)"):
        old = fp.simulate(spong, linear, T_FINAL, rtol=1e-6, torque_limit=40.0)
    np.testing.assert_array_equal(old.x, new.x)
    assert new.options is not None and new.options["rtol"] == 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new call warns about nothing
        fp.simulate(spong, linear, T_FINAL, options=fp.SimulationOptions())
    with pytest.raises(ArgumentError, match=r"unexpected keyword argument\(s\) \['rtoll'\]"):
        fp.simulate(spong, linear, T_FINAL, rtoll=1e-6)


def test_every_loop_takes_the_options(spong, linear) -> None:  # type: ignore[no-untyped-def]
    """simulate_batch, monte_carlo and region_of_attraction run with `options=`: a torque
    limit of 0.5 N·m caps every loop's input."""
    opts = fp.SimulationOptions(torque_limit=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        batch = fp.simulate_batch([spong, spong], linear, T_FINAL, options=opts)
        mc = fp.monte_carlo(spong, linear, t_final=T_FINAL, n_samples=2, relative=0.05,
                            options=opts)
        roa = fp.region_of_attraction(spong, linear, n_directions=2, s_max=0.2, t_final=0.2,
                                      certify=False, options=opts)
    single = fp.simulate(spong, linear, T_FINAL, options=opts)
    for r in batch:
        assert np.max(np.abs(r.u)) <= 0.5 + 1e-12
        np.testing.assert_allclose(r.x, single.x, rtol=1e-9, atol=1e-12)
    assert np.all(mc.table["u_linf"] <= 0.5 + 1e-12)
    assert len(roa.radii) == 2


@pytest.mark.slow
def test_a_period_mismatch_is_refused(spong, linear) -> None:  # type: ignore[no-untyped-def]
    """A design checked at 1 ms, run at 10 ms: refused naming both periods (also inside an
    ObserverBased, in a batch and in a campaign)."""
    match = (r"designed and checked for control_period = 0.001 s, but the run's "
             r"control_period is 0.01 s")
    opts = fp.SimulationOptions(control_period=1e-2)
    with pytest.raises(ParameterError, match=match):
        fp.simulate(spong, linear, T_FINAL, options=opts)
    with pytest.raises(ParameterError, match=match):
        fp.simulate_batch([spong, spong], linear, T_FINAL, options=opts)
    obs = fp.ObserverBased(linear, fp.Sensors(measure=["q", "theta"]), "auto")
    with pytest.raises(ParameterError, match=match):
        fp.simulate(spong, obs, T_FINAL, options=opts)
    res = fp.monte_carlo(spong, linear, t_final=T_FINAL, n_samples=1, relative=0.0,
                         options=opts)
    assert res.status == ("error",) and "control_period = 0.001 s" in res.message[0]
    # continuous control and the design's own period are accepted
    assert fp.simulate(spong, linear, T_FINAL,
                       options=fp.SimulationOptions(control_period=None)).success


def test_a_batch_honours_the_method(spong, linear) -> None:  # type: ignore[no-untyped-def]
    """simulate_batch(method="DOP853") runs DOP853 (as simulate does), not DOPRI5."""
    dop853 = fp.SimulationOptions(method="DOP853", rtol=1e-6)
    batch = fp.simulate_batch([spong, spong], linear, T_FINAL, options=dop853)
    single = fp.simulate(spong, linear, T_FINAL, options=dop853)
    dopri = fp.simulate(spong, linear, T_FINAL, options=dop853.replace(method="DOPRI5"))
    for r in batch:
        np.testing.assert_array_equal(r.x, single.x)
        assert np.max(np.abs(r.x - dopri.x)) > 0.0  # the other pair gives another rounding


@pytest.mark.slow
def test_the_toml_simulation_table_maps_onto_the_options(tmp_path: Path) -> None:
    """[simulation] rtol/method/record_every reach the run, and run.json records them."""
    from fjr_pin.cli.experiment import Experiment, run_experiment

    raw = {"robot": {"name": "spong_1dof"},
           "controller": {"type": "linear"},
           "reference": {"type": "sin", "amplitude": 0.2, "omega": 2.0},
           "simulation": {"t_final": 0.2, "rtol": 1e-6, "method": "RK4", "record_every": 2},
           "output": {"animation": False, "plots": False}}
    run = run_experiment(Experiment.from_dict(raw), tmp_path / "out")
    rec = json.loads((tmp_path / "out" / "run.json").read_text())
    assert rec["simulation_options"]["rtol"] == 1e-6
    assert rec["simulation_options"]["method"] == "RK4"
    assert run.result.t.shape[0] == 101  # every second of 200 samples, and the end
    with pytest.raises(ConfigError, match=r"\[simulation\].*`rtol` must be a finite number"):
        bad = {**raw, "simulation": {"t_final": 0.2, "rtol": -1.0}}
        run_experiment(Experiment.from_dict(bad), write=False)
