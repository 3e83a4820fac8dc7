"""Output feedback: sensors (noise, quantisation, observability) and observers in the loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

import fjr_pin as fp
from fjr_pin.control import ExtendedKalmanFilter, HinfFilter, MotorPD, ObserverBased
from fjr_pin.exceptions import DimensionError, ObservabilityError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.sensors import SIGNALS, Sensors, pbh_unobservable

# ------------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"measure": ("q", "tehta")}, ParameterError, "Did you mean 'theta'"),
        ({"measure": ("qdt",)}, ParameterError, "Did you mean 'qdot'"),
        ({"measure": ("q", "q")}, ParameterError, "names 'q' twice"),
        ({"measure": ()}, ParameterError, "is empty"),
        ({"measure": 3}, ParameterError, "sequence of signal names"),
        ({"noise_std": -1e-4}, ParameterError, "'q' has -0.0001"),
        ({"noise_std": [1e-4, float("nan")]}, ParameterError, "'theta' has nan"),
        ({"noise_std": [1e-4, 1e-4, 1e-4]}, DimensionError, "one entry per measured signal"),
        ({"noise_std": "loud"}, ParameterError, "noise_std"),
        ({"resolution": 0}, ParameterError, "resolution"),
        ({"resolution": -4096}, ParameterError, "resolution"),
        ({"resolution": float("inf")}, ParameterError, "resolution"),
        ({"seed": -1}, ParameterError, "seed"),
        ({"seed": 1.5}, ParameterError, "seed"),
    ],
)
def test_bad_sensors_are_refused(kwargs: dict[str, object], exc: type, match: str) -> None:
    """Every rule breach names the parameter, the value and the fix."""
    with pytest.raises(exc, match=match):
        Sensors(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "measure",
    [("qdot",), ("thetadot",), ("qdot", "thetadot"), ("thetadot", "qdot")],
)
def test_unobservable_sets_are_refused(measure: tuple[str, ...]) -> None:
    """Velocities alone never show the rigid rotation q = θ = const (PBH, mode λ = 0)."""
    with pytest.raises(ObservabilityError, match="add 'q' or 'theta'") as info:
        Sensors(measure)
    assert abs(info.value.eigenvalue) < 1e-6
    assert set(info.value.states) == {"q", "θ"}


@pytest.mark.parametrize(
    "measure",
    [("q",), ("theta",), ("q", "theta"), ("theta", "thetadot"), ("q", "qdot"), SIGNALS, "q,theta"],
)
def test_observable_sets_are_accepted(measure: tuple[str, ...] | str) -> None:
    s = Sensors(measure)
    assert s.output_matrix(3).shape == (3 * len(s.measure), 12)


def _kalman_rank(A: np.ndarray, C: np.ndarray) -> int:
    n = A.shape[0]
    blocks, M = [], C
    for _ in range(n):
        blocks.append(M)
        M = M @ A
    O = np.vstack(blocks)
    return int(np.linalg.matrix_rank(O, tol=1e-8 * np.linalg.norm(O)))


def test_pbh_agrees_with_the_observability_matrix() -> None:
    """The PBH test finds an unobservable mode exactly when Kalman's rank test fails."""
    rng = np.random.default_rng(3)
    for trial in range(20):
        n, m = 5, 2
        A = rng.standard_normal((n, n))
        C = rng.standard_normal((m, n))
        if trial % 2:  # hide a mode: C kills one eigenvector
            w, V = np.linalg.eig(A)
            real = np.flatnonzero(np.abs(w.imag) < 1e-12)
            if real.size == 0:
                continue
            v = np.real(V[:, real[0]])
            C = C - np.outer(C @ v, v) / (v @ v)
        found = pbh_unobservable(A, C)
        assert bool(found) == (_kalman_rank(A, C) < n)
        for lam, v in found:
            assert np.linalg.norm(C @ v) < 1e-6
            assert np.linalg.norm(A @ v - lam.real * v) < 1e-6 * np.linalg.norm(A)


def test_robot_linearisation_without_gravity_needs_positions(yang_fu: FlexibleJointRobot) -> None:
    """On the real arm without gravity, velocities leave the rigid rotations q = θ = c
    unobservable (A v = 0 and C v = 0 for v = [c, 0, c, 0]); each encoder set is observable."""
    flat = yang_fu.with_parameters(gravity=np.zeros(3))
    x0, u0 = flat.equilibrium([0.3, -0.7])
    A = flat.linearize(x0, u0).A
    C = np.zeros((4, 8))
    C[:2, 2:4] = np.eye(2)
    C[2:, 6:] = np.eye(2)
    modes = pbh_unobservable(A, C)
    assert len(modes) == 1
    lam, v = modes[0]
    assert abs(lam) < 1e-6
    np.testing.assert_allclose(v[:2], v[4:6], atol=1e-6)  # a Jordan block: √eps
    np.testing.assert_allclose(v[[2, 3, 6, 7]], 0.0, atol=1e-6)
    for meas in (("q",), ("theta",), ("q", "theta")):
        Sensors(meas).check_observable(flat, x0, u0)


# ------------------------------------------------------------------------ measurements


def test_noise_statistics_match_noise_std() -> None:
    """Sample mean and std of y − Cx agree with 0 and σ within 5 standard errors."""
    n, N = 2, 20000
    sig = (1e-4, 3e-3)
    s = Sensors(("theta", "qdot"), noise_std=sig, seed=11)
    measure = s.sampler(n)
    x = np.array([0.3, -0.2, 1.5, 0.7, 0.31, -0.19, -2.0, 4.0])
    Y = np.array([measure(x) for _ in range(N)])
    err = Y - s.output_matrix(n) @ x
    for j, sj in enumerate(np.repeat(sig, n)):
        assert abs(err[:, j].mean()) < 5 * sj / math.sqrt(N)
        assert abs(err[:, j].std(ddof=1) - sj) < 5 * sj / math.sqrt(2 * N)
    # different channels are independent
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 5 / math.sqrt(N)


def test_noise_is_reproducible_per_seed() -> None:
    x = np.zeros(4)
    a = [Sensors(noise_std=1e-3, seed=5).sampler(1)(x) for _ in range(2)]
    b = Sensors(noise_std=1e-3, seed=6).sampler(1)(x)
    np.testing.assert_array_equal(a[0], a[1])
    assert not np.array_equal(a[0], b)


def test_quantisation_lattice_and_half_count_bound() -> None:
    """Positions land on the lattice 2π/c·ℤ within half a count; rates are not quantised;
    the error variance is Δ²/12 (the covariance the observers assume)."""
    c = 2**10
    d = 2 * math.pi / c
    s = Sensors(("q", "theta", "thetadot"), resolution=c, seed=0)
    measure = s.sampler(3)
    rng = np.random.default_rng(1)
    errs = []
    for _ in range(1000):
        x = rng.uniform(-4, 4, 12)
        y = measure(x)
        pos = y[:6]
        counts = pos / d
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
        e = pos - np.concatenate([x[:3], x[6:9]])
        assert np.all(np.abs(e) <= 0.5 * d * (1 + 1e-12))
        np.testing.assert_array_equal(y[6:], x[9:])
        errs.append(e)
    var = np.var(np.array(errs))
    assert abs(var - d * d / 12) < 0.05 * d * d / 12
    np.testing.assert_allclose(np.diag(s.noise_covariance(3))[:6], d * d / 12)


# ------------------------------------------------------------------------ observers


@pytest.fixture(scope="module")
def pd(yang_fu: FlexibleJointRobot) -> MotorPD:
    return MotorPD(yang_fu, fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2]))


@pytest.mark.parametrize(
    ("measure", "observer", "factor"),
    [(("q", "theta"), "ekf", 1e-2), (("q", "theta"), "hinf", 1e-2), (("theta",), "ekf", 1e-2),
     (("q",), "ekf", 1e-2), (("theta",), "hinf", 0.5)],
)
def test_observer_converges_from_a_wrong_estimate(
    yang_fu: FlexibleJointRobot, pd: MotorPD, measure: tuple[str, ...], observer: str,
    factor: float,
) -> None:
    """On the nominal model with noise-free encoders, an initial estimate wrong by 0.05 rad
    in every position and 0.5 rad/s in every rate converges: over t ∈ [0.4, 0.5] s the
    estimation error is below ``factor`` times the initial one — 1 % for the EKF and for
    the H∞ filter with q and θ; the constant-gain H∞ filter on θ alone has a slow mode
    (time constant ≈ 0.4 s from e^{Ah}(I − KC) at the design point), so there 50 %, and
    its error must keep falling (the last 0.1 s below the 0.1 s before)."""
    sensors = Sensors(measure)
    x0 = pd.desired(0.0)[0]
    wrong = x0 + np.repeat([0.05, 0.5, -0.05, -0.5], 2)
    ob = ObserverBased(pd, sensors, observer, initial_estimate=wrong)
    res = fp.simulate(yang_fu, ob, 0.5, x0=x0, sensors=sensors)
    assert res.success
    assert res.estimation_error is not None
    e0 = np.linalg.norm(wrong - x0)
    err = np.linalg.norm(res.estimation_error, axis=1)
    late = err[(res.t >= 0.4) & (res.t < 0.5)]
    before = err[(res.t >= 0.3) & (res.t < 0.4)]
    assert late.max() < factor * e0, (late.max(), e0)
    assert late.mean() < before.mean()


def test_hinf_filter_is_kalman_bucy_at_infinite_gamma(yang_fu: FlexibleJointRobot,
                                                      pd: MotorPD) -> None:
    """γ = ∞: P is the filter Riccati solution of scipy's CARE on the dual; finite γ: P
    solves the dual game Riccati equation and dominates the Kalman P."""
    sensors = Sensors(("q", "theta"), noise_std=1e-4)
    kal = ObserverBased(pd, sensors, HinfFilter(gamma=math.inf))
    hin = ObserverBased(pd, sensors, HinfFilter())
    p = kal.observer.problem
    lin = yang_fu.linearize(p.x_op, p.u_op)
    A, C = np.asarray(lin.A), p.C
    Q = p.process_intensity(np.asarray(lin.B_w))
    Rc = kal.observer.R_design * p.period  # the noise the design used (bandwidth-capped)
    P_ref = sla.solve_continuous_are(A.T, C.T, Q, Rc)
    P = kal.observer.P
    np.testing.assert_allclose(P, P_ref, rtol=1e-5, atol=1e-9 * np.abs(P_ref).max())
    Ph = hin.observer.P
    g = hin.observer.gamma
    res = A @ Ph + Ph @ A.T + Ph @ (np.eye(8) / g**2 - C.T @ np.linalg.solve(Rc, C)) @ Ph + Q
    assert np.abs(res).max() < 1e-6 * np.abs(Q).max()
    assert np.linalg.eigvalsh(Ph - P).min() > -1e-9 * np.abs(P).max()
    assert hin.observer.gamma > hin.observer.gamma_star > 0


def test_ekf_covariance_stays_symmetric_positive(yang_fu: FlexibleJointRobot, pd: MotorPD) -> None:
    ekf = ExtendedKalmanFilter()
    sensors = Sensors(("theta",), noise_std=1e-5, seed=2)
    ob = ObserverBased(pd, sensors, ekf)
    fp.simulate(yang_fu, ob, 0.1, sensors=sensors)
    np.testing.assert_array_equal(ekf.P, ekf.P.T)
    assert np.linalg.eigvalsh(ekf.P).min() > 0


# ------------------------------------------------------------------------ simulation hook


def test_full_measurement_reproduces_state_feedback(spong: FlexibleJointRobot) -> None:
    """Measuring every state without noise hands the controller exactly x: the run is the
    run without sensors, bit for bit, and without sensors nothing is recorded."""
    gain = np.array([-30.0, -5.0, -10.0, -2.0])

    def law(t: float, x: np.ndarray) -> np.ndarray:
        return gain[None, :] @ x + 9.8 * np.sin(x[:1])

    x0 = np.array([0.2, 0.0, 0.25, 0.0])
    plain = fp.simulate(spong, law, 0.3, x0=x0)
    full = Sensors(("q", "qdot", "theta", "thetadot"))
    measured = fp.simulate(spong, law, 0.3, x0=x0, sensors=full)
    np.testing.assert_array_equal(plain.x, measured.x)
    assert plain.y is None and plain.x_hat is None and plain.estimation_error is None
    assert measured.y is not None
    np.testing.assert_array_equal(measured.y[:-1], plain.x[:-1])


def test_result_records_measurements_and_estimates(yang_fu: FlexibleJointRobot,
                                                   pd: MotorPD) -> None:
    sensors = Sensors(("theta",), noise_std=1e-5, seed=4)
    res = fp.simulate(yang_fu, ObserverBased(pd, sensors), 0.05, sensors=sensors)
    assert res.y is not None and res.x_hat is not None and res.estimation_error is not None
    assert res.y.shape == (res.t.size, 2) and res.x_hat.shape == res.x.shape
    np.testing.assert_allclose(res.estimation_error[:-1], res.x_hat[:-1] - res.x[:-1])
    assert np.isnan(res.y[-1]).all()  # no measurement at the end state
    noise = res.y[:-1] - res.x[:-1, 4:6]
    assert 0 < np.abs(noise).max() < 1e-4
    assert not res.y.flags.writeable


def test_sensors_misuse_is_refused(yang_fu: FlexibleJointRobot, pd: MotorPD) -> None:
    sensors = Sensors(("q", "theta"), noise_std=1e-4)
    with pytest.raises(ParameterError, match="wrap it"):
        fp.simulate(yang_fu, pd, 0.01, sensors=sensors)
    ob = ObserverBased(pd, sensors)
    with pytest.raises(ParameterError, match="control_period"):
        fp.simulate(yang_fu, ob, 0.01, options=fp.SimulationOptions(control_period=None))
    with pytest.raises(ParameterError, match="observes"):
        fp.simulate(yang_fu, ob, 0.01, sensors=Sensors(("theta",)))
    with pytest.raises(ParameterError, match="sampled"):
        ob(0.0, np.zeros(4))
    with pytest.raises(ParameterError, match="state-feedback TrackingController"):
        ObserverBased(ob, sensors)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="'auto', 'ekf', 'hinf'"):
        ObserverBased(pd, sensors, "luenberger")  # type: ignore[arg-type]
    # sensors=None with an observer-based controller uses its sensors
    res = fp.simulate(yang_fu, ob, 0.01)
    assert res.y is not None and res.success


# ------------------------------------------------------------------------ CLI and TOML

_REF = "sin:-0.5,-0.4:1:1.0,1.2"


def test_cli_simulate_with_sensors_equals_a_direct_run(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """`simulate --sensors q,theta --noise 1e-4` is `fp.simulate` of ObserverBased with the
    same Sensors (seed = --seed); it writes y, x̂ and the estimation-error plot."""
    from fjr_pin.cli.main import main

    out = tmp_path / "of"
    assert main(["simulate", "yang_fu_2dof", "--controller", "motor-pd", "--reference", _REF,
                 "--t-final", "0.1", "--sensors", "q,theta", "--noise", "1e-4", "--seed", "2",
                 "--out", str(out), "--no-animation", "--quiet"]) == 0
    robot = fp.load_robot("yang_fu_2dof")
    ctrl = MotorPD(robot, fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2]))
    sensors = Sensors(("q", "theta"), noise_std=1e-4, seed=2)
    ref = fp.simulate(robot, ObserverBased(ctrl, sensors), 0.1, sensors=sensors)
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["e_l2"] == pytest.approx(ref.metrics["e_l2"], rel=1e-9)
    with np.load(out / "result.npz") as z:
        np.testing.assert_allclose(z["x_hat"], ref.x_hat, rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(z["y"], ref.y)
    assert (out / "estimation_error.png").stat().st_size > 0
    run = json.loads((out / "run.json").read_text())
    assert run["experiment"]["sensors"]["measure"] == ["q", "theta"]


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--sensors", "qdot"], "unobservable.*add 'q' or 'theta'"),
        (["--sensors", "q,tehta"], "Did you mean 'theta'"),
        (["--noise", "1e-4"], "needs --sensors"),
        (["--sensors", "q", "--noise", "-1"], "`--noise` must be .* >= 0"),
    ],
)
def test_cli_sensor_errors_are_one_line(extra, match, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from fjr_pin.cli.main import main

    argv = ["simulate", "yang_fu_2dof", "--controller", "motor-pd", "--reference", _REF,
            "--t-final", "0.01", "--out", str(tmp_path / "o"), "--quiet", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    import re

    assert re.search(match, err), err


_TOML = """
[robot]
name = "yang_fu_2dof"
[controller]
type = "motor-pd"
[reference]
type = "sin"
amplitude = [-0.5, -0.4]
omega = 1.0
offset = [1.0, 1.2]
[simulation]
t_final = 0.02
[sensors]
measure = ["theta"]
noise_std = 1e-5
observer = "ekf"
"""


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (None, None, None),
        ("noise_std = 1e-5", "nosie_std = 1e-5", "did you mean `noise_std`"),
        ('measure = ["theta"]', "", "has no `measure`"),
        ('observer = "ekf"', 'observer = "kalman"', "observer"),
    ],
)
def test_experiment_sensors_table(old, new, match, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """[sensors] runs the controller through an observer; its keys are checked strictly."""
    from fjr_pin.cli.experiment import load_experiment, run_experiment
    from fjr_pin.exceptions import ConfigError

    text = _TOML if old is None else _TOML.replace(old, new)
    path = tmp_path / "exp.toml"
    path.write_text(text)
    if match is None:
        run = run_experiment(load_experiment(path), write=False, progress=False)
        assert isinstance(run.controller, ObserverBased)
        assert isinstance(run.controller.observer, ExtendedKalmanFilter)
        assert run.result.success and run.result.y is not None
        return
    with pytest.raises(ConfigError, match=match):
        run_experiment(load_experiment(path), write=False, progress=False)


def test_animation_shows_the_estimate_as_a_ghost(yang_fu: FlexibleJointRobot, pd: MotorPD,
                                                 tmp_path) -> None:  # type: ignore[no-untyped-def]
    """An output-feedback run animates a fourth copy at q̂; a full-state run does not."""
    from fjr_pin import viz

    sensors = Sensors(("theta",), noise_std=1e-5, seed=1)
    x0 = pd.desired(0.0)[0]
    wrong = x0 + np.repeat([0.05, 0.0, 0.0, 0.0], 2)
    res = fp.simulate(yang_fu, ObserverBased(pd, sensors, initial_estimate=wrong), 0.05,
                      x0=x0, sensors=sensors)
    layers = {p.lower().split("/")[3] for p in viz.build_animation(yang_fu, res).clips}
    assert "estimate" in layers
    page = viz.save_html(yang_fu, res, tmp_path / "anim.html")  # draws the fourth copy too
    assert page.stat().st_size > 100_000
    full = fp.simulate(yang_fu, pd, 0.05, x0=x0)
    assert "estimate" not in {p.lower().split("/")[3]
                              for p in viz.build_animation(yang_fu, full).clips}


# ------------------------------------------------------------------------ motor encoders only


@pytest.mark.slow
def test_motor_encoders_only_hold_the_loop_on_a_perturbed_plant(
        yang_fu: FlexibleJointRobot) -> None:
    """θ alone (1e-5 rad noise), the default H∞ design of the 2-DOF arm, a ±10 % plant
    (seed 102) and 0.05 rad initial link error: the loop through the EKF completes and its
    ‖e‖₂ is within 2× of full-state feedback on the same plant.  (With the model error
    taken as white noise of 0.1·max |u*| per sample, this loop diverged within 0.1 s.)"""
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    ctrl = fp.HinfTrackingController(yang_fu, ref, progress=False)
    plant = yang_fu.perturbed(0.1, seed=102)
    x0 = np.array(ctrl.desired(0.0)[0])
    x0[:2] += 0.05
    full = fp.simulate(plant, ctrl, 2.0, x0=x0)
    sensors = Sensors(("theta",), noise_std=1e-5, seed=7)
    res = fp.simulate(plant, ObserverBased(ctrl, sensors), 2.0, x0=x0, sensors=sensors)
    assert res.status == "completed", res.status
    assert res.metrics["e_l2"] <= 2.0 * full.metrics["e_l2"], (res.metrics["e_l2"],
                                                                full.metrics["e_l2"])


def test_auto_process_noise_is_the_bias_over_the_spring_time(
        yang_fu: FlexibleJointRobot, pd: MotorPD) -> None:
    """``process_std="auto"``: σ_j² h = b_j²/ω_j (a bias b_j = 0.1·max |u*_j| over the
    spring's time 1/ω_j = √(J_j/k_j)) on both sides when ω_j h < 1, and the plain b_j²
    when the spring is faster than the period; an explicit σ is used as given."""
    sensors = Sensors(("theta",), noise_std=1e-5)
    ob = ObserverBased(pd, sensors)
    ts = np.linspace(0.0, 2.0 * np.pi, 65)
    b = 0.1 * np.max(np.abs([pd.desired(float(t))[1] for t in ts]), axis=0)
    omega = np.sqrt(yang_fu.stiffness / yang_fu.motor_inertia)
    h = 1e-3
    assert np.all(omega * h < 1.0)
    np.testing.assert_allclose(ob.process_variance(h) * h, np.tile(b**2 / omega, 2),
                               rtol=1e-12)
    slow = 2.0 / omega.min()  # ω h ≥ 2 on every joint: no inflation
    np.testing.assert_allclose(ob.process_variance(slow), np.tile(b**2, 2), rtol=1e-12)
    fixed = ObserverBased(pd, sensors, process_std=0.3)
    np.testing.assert_array_equal(fixed.process_variance(h), np.full(4, 0.09))


@pytest.mark.slow
def test_ekf_on_a_linear_plant_reaches_the_steady_kalman_filter(
        spong: FlexibleJointRobot) -> None:
    """Without gravity the 1-DOF arm is linear, so the EKF is the Kalman filter of
    (F = e^{Ah}, Q_d, C, R) and its covariance must settle at the solution of the discrete
    algebraic Riccati equation.  Reference: scipy's DARE with Q_d computed exactly by Van
    Loan's block exponential (the filter uses the trapezoid rule, error O((ρ(A)h)²) ≈ 1e-3
    here), then the measurement update P = P⁻ − P⁻Cᵀ(CP⁻Cᵀ + R)⁻¹CP⁻."""
    flat = spong.with_parameters(gravity=np.zeros(3))
    pd_flat = MotorPD(flat, fp.Constant([0.0]))
    sensors = Sensors(("theta",), noise_std=1e-4)
    ob = ObserverBased(pd_flat, sensors, "ekf", process_std=0.5)
    ekf = ob.observer
    assert isinstance(ekf, ExtendedKalmanFilter)
    p = ekf.problem
    h = p.period
    lin = flat.linearize(np.zeros(4), np.zeros(1))
    A, Bw = np.asarray(lin.A), np.asarray(lin.B_w)
    Qc = Bw @ np.diag(np.full(2, 0.25 * h)) @ Bw.T  # S_c = σ² h on [w_l; w_m]
    van_loan = sla.expm(np.block([[-A, Qc], [np.zeros((4, 4)), A.T]]) * h)
    F = van_loan[4:, 4:].T
    Qd = F @ van_loan[:4, 4:]
    C, R = p.C, p.R
    P_prior = sla.solve_discrete_are(F.T, C.T, Qd, R)
    P_post = P_prior - P_prior @ C.T @ np.linalg.solve(C @ P_prior @ C.T + R, C @ P_prior)
    ekf.reset(np.zeros(4))
    for _ in range(3000):  # 3 s: many times the slowest filter time constant
        ekf.predict(np.zeros(1), h)
        ekf.correct(np.zeros(1))
    np.testing.assert_allclose(ekf.P, P_post, rtol=1e-2, atol=1e-6 * np.abs(P_post).max())
