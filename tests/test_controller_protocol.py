"""The loops' side of the controller protocol: every loop honours what a controller is.

An :class:`~fjr_pin.control.ObserverBased` controller runs in ``simulate_batch`` and
``monte_carlo`` as it runs in ``simulate`` (its sensors feed it); a user subclass that
overrides ``sampled`` is called by every loop, not bypassed by its parent's batched law.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.control import MotorPD
from fjr_pin.sim.laws import overrides_sampled
from fjr_pin.sim.sensors import Sensors

T_FINAL = 0.2
BIAS = 0.3  # [N·m]


class Biased(fp.HinfTrackingController):
    """The H∞ law plus a constant motor torque, counting its calls."""

    calls = 0

    def sampled(self, t, x, period):  # type: ignore[no-untyped-def]
        Biased.calls += 1
        return super().sampled(t, x, period) + BIAS


@pytest.fixture(scope="module")
def linear(spong, ref):  # type: ignore[no-untyped-def]
    return fp.HinfTrackingController(spong, ref, degree=1)


@pytest.fixture(scope="module")
def biased(spong, ref):  # type: ignore[no-untyped-def]
    return Biased(spong, ref, degree=1)


@pytest.fixture(scope="module")
def observer(linear):  # type: ignore[no-untyped-def]
    return fp.ObserverBased(linear, Sensors(measure=["q", "theta"], noise_std=1e-4, seed=0),
                            "auto")


def test_observer_based_runs_in_simulate_batch(spong, observer) -> None:  # type: ignore[no-untyped-def]
    """One shared ObserverBased drives two loops (own copies, its own sensors): each result
    is the single simulate()'s, with the estimates recorded."""
    single = fp.simulate(spong, observer, T_FINAL)
    out = fp.simulate_batch([spong, spong.perturbed(0.05, 1)], observer, T_FINAL)
    assert [r.status for r in out] == ["completed", "completed"]
    np.testing.assert_allclose(out[0].x, single.x, rtol=1e-12, atol=1e-14)
    assert out[0].x_hat is not None and np.isfinite(out[0].x_hat[:-1]).all()
    other = fp.simulate(spong.perturbed(0.05, 1), observer, T_FINAL)
    np.testing.assert_allclose(out[1].x, other.x, rtol=1e-12, atol=1e-14)


@pytest.mark.slow
def test_observer_based_runs_in_monte_carlo(spong, observer) -> None:  # type: ignore[no-untyped-def]
    """monte_carlo of an ObserverBased controller: every sample completes (it used to fail
    every one), with the e_l2 of a single simulate() on the sample's plant."""
    res = fp.monte_carlo(spong, observer, t_final=T_FINAL, n_samples=3, relative=0.05, seed=0)
    assert res.success_rate == 1.0, res.message
    assert len(res.seeds) == 3
    for i, seed in enumerate(res.seeds):
        e = fp.simulate(spong.perturbed(0.05, seed=int(seed)), observer, T_FINAL).metrics["e_l2"]
        assert res.table["e_l2"][i] == pytest.approx(e, rel=1e-9)


def test_a_subclass_overriding_sampled_is_recognised(biased, linear) -> None:  # type: ignore[no-untyped-def]
    assert overrides_sampled(biased) and not overrides_sampled(linear)


def test_simulate_honours_an_overridden_sampled(spong, biased, linear) -> None:  # type: ignore[no-untyped-def]
    """A bias of b on the motor torque is a motor-side disturbance w_m = b: the subclass's
    run equals the parent's under that disturbance, and sampled ran once per interval."""
    Biased.calls = 0
    got = fp.simulate(spong, biased, T_FINAL)
    assert Biased.calls == round(T_FINAL / 1e-3)
    ref = fp.simulate(spong, linear, T_FINAL, disturbance=lambda t: np.array([0.0, BIAS]))
    np.testing.assert_allclose(got.x, ref.x, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(got.x - fp.simulate(spong, linear, T_FINAL).x)) > 1e-4


@pytest.mark.slow
def test_simulate_batch_honours_an_overridden_sampled(spong, biased) -> None:  # type: ignore[no-untyped-def]
    """The lockstep batch calls the subclass's sampled for each of its loops, and each loop
    is the single run."""
    single = fp.simulate(spong, biased, T_FINAL)
    Biased.calls = 0
    out = fp.simulate_batch([spong, spong], biased, T_FINAL, engine="lockstep")
    assert Biased.calls == 2 * round(T_FINAL / 1e-3)
    for r in out:
        np.testing.assert_allclose(r.x, single.x, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_monte_carlo_honours_an_overridden_sampled(spong, biased) -> None:  # type: ignore[no-untyped-def]
    """Every sample of a campaign runs the subclass's sampled."""
    res = fp.monte_carlo(spong, biased, t_final=T_FINAL, n_samples=2, relative=0.0, seed=0)
    assert res.success_rate == 1.0
    single = fp.simulate(spong, biased, T_FINAL).metrics["e_l2"]
    np.testing.assert_allclose(res.table["e_l2"], single, rtol=1e-9)


def test_the_design_cache_is_bounded() -> None:
    """The design cache keeps its `size` most recently used entries, dropping the oldest."""
    from fjr_pin.control.hinf_design import DESIGN_CACHE_SIZE, BoundedCache

    assert 1 <= DESIGN_CACHE_SIZE <= 10_000
    c: BoundedCache[int] = BoundedCache(3)
    for i in range(5):
        c[str(i)] = i
    assert len(c) == 3 and c.get("0") is None and c.get("1") is None
    assert c.get("2") == 2  # now the most recent: "3" is dropped next
    c["5"] = 5
    assert c.get("3") is None and [c.get(k) for k in ("2", "4", "5")] == [2, 4, 5]


def test_desired_is_read_only_so_the_reference_cannot_be_shifted(spong, ref) -> None:  # type: ignore[no-untyped-def]
    """``x0 = ctrl.desired(0)[0]; x0[:n] += e`` used to shift the controller's memoised
    reference itself; the memo's arrays are read-only, so the pattern raises and x*(0)
    stays q_d(0) of the reference (also for times filled in by a run's precomputation)."""
    ctrl = MotorPD(spong, ref)
    x0 = ctrl.desired(0.0)[0]
    with pytest.raises(ValueError, match="read-only"):
        x0[:1] += 0.1
    with pytest.raises(ValueError, match="read-only"):
        ctrl.desired(0.0)[1][0] = 5.0
    q_d0 = ref.derivatives(0.0)[0]
    assert ctrl.desired(0.0)[0][0] == q_d0[0]
    times = np.arange(100) * 1e-3
    ctrl.prepare(times, 1e-3)  # the grid's x*, u* from the feedforward table
    x_k, u_k = ctrl.desired(float(times[37]))
    assert not x_k.flags.writeable and not u_k.flags.writeable
    assert not ctrl.hold_feedforward(float(times[37]), 1e-3).flags.writeable
    assert x_k[0] == pytest.approx(float(ref.derivatives(times[37])[0][0]), abs=1e-12)
    shifted = ctrl.desired(0.0)[0] + np.array([0.1, 0.0, 0.0, 0.0])  # the supported way
    assert shifted[0] == pytest.approx(q_d0[0] + 0.1) and ctrl.desired(0.0)[0][0] == q_d0[0]


#: the engine's members that used to be public on every controller
ENGINE_HOOKS = {"batch_safe", "vector_feedback", "loop_positions", "group_key", "group_law"}


def test_controllers_expose_the_law_not_engine_hooks() -> None:
    """The public members of the controllers are their control law: the grouping and
    stacking knowledge is the engine's (fjr_pin.sim.laws), and ObserverBased defines none
    of the engine's private protocol itself (it composes, it does not forward)."""
    from fjr_pin.control import (
        CompositeHinf,
        CompositePID,
        Controller,
        LinearHinf,
        SPComposite,
        TrackingController,
    )

    for cls in (Controller, TrackingController, fp.HinfTrackingController, LinearHinf,
                MotorPD, CompositePID, CompositeHinf, SPComposite, fp.ObserverBased):
        public = {m for m in dir(cls) if not m.startswith("_")}
        assert not public & ENGINE_HOOKS, cls.__name__
    private = ("_shares_loops", "_positional", "_group_key", "_group_law", "sampled_law")
    assert not [m for m in private if m in vars(fp.ObserverBased)]
    forwarded = ("desired", "hold_feedforward", "precompute_feedforward", "reference_rows")
    assert not [m for m in forwarded if m in vars(fp.ObserverBased)]


def test_observer_based_shares_the_inner_feedforward(spong, observer, linear) -> None:  # type: ignore[no-untyped-def]
    """ObserverBased is a tracking controller of the inner one's robot and reference: its
    x*, u* and held feedforward are the inner controller's memo entries themselves."""
    times = np.arange(80) * 1e-3
    observer.prepare(times, 1e-3)
    for t in (0.0, 0.037, 0.079):
        assert observer.desired(t)[0] is linear.desired(t)[0]
        assert observer.hold_feedforward(t, 1e-3) is linear.hold_feedforward(t, 1e-3)
    xs, us = observer.reference_rows(times, 1e-3, True)
    want = linear.reference_rows(times, 1e-3, True)
    np.testing.assert_array_equal(xs, want[0])
    np.testing.assert_array_equal(us, want[1])


class StatelessPD(fp.control.TrackingController):
    """A user's motor-side PD with its own batched law, counting its law's calls."""

    rows_seen: list[int] = []

    def feedback(self, t, x, x_star):  # type: ignore[no-untyped-def]
        n = self.n_joints
        return 100.0 * (x_star[2 * n:3 * n] - x[..., 2 * n:3 * n]) \
            + 20.0 * (x_star[3 * n:] - x[..., 3 * n:])

    def sampled_law(self, times, periods):  # type: ignore[no-untyped-def]
        self.prepare(times, float(periods[0]))
        xs, ff = self.sample_arrays(times, periods)

        def law(k, X):  # type: ignore[no-untyped-def]
            StatelessPD.rows_seen.append(X.shape[0])
            return ff[k] + self.feedback(float(times[k]), X, xs[k])

        return law


def test_a_user_controller_with_its_own_law_runs_in_a_batch(spong, ref) -> None:  # type: ignore[no-untyped-def]
    """A user's class shares nothing with the engine: one instance driving two loops of a
    batch gets a copy per loop, each law called with its own loop's row, and each loop is
    its single simulate() run, equal to MotorPD's (the same law, written by the package)."""
    from fjr_pin.sim.laws import shares_loops

    ctrl = StatelessPD(spong, ref)
    assert not shares_loops(ctrl)
    plants = [spong, spong.perturbed(0.1, seed=4)]
    StatelessPD.rows_seen = []
    out = fp.simulate_batch(plants, ctrl, T_FINAL)
    assert set(StatelessPD.rows_seen) == {1}
    for p, b in zip(plants, out, strict=True):
        single = fp.simulate(p, ctrl, T_FINAL)
        package = fp.simulate(p, MotorPD(spong, ref), T_FINAL)
        np.testing.assert_allclose(b.x, single.x, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(single.x, package.x, rtol=1e-12, atol=1e-14)
