"""Tests of the tracking benchmark suite (fjr_pin.studies.suite): the table's structure and
invariants at the tiny ``--quick`` scale, the robots' documented parameters, and the
Done-means judgement on synthetic tables.  No number of the benchmark itself is tested."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fjr_pin import SimulationOptions
from fjr_pin.studies import suite as S


@pytest.fixture(scope="module")
def rows() -> list[S.SuiteRow]:
    opt = S.SuiteOptions.quick().scaled(robots=("spong_1dof",), references=("slow", "p2p"),
                                        baselines=("motor PD",), t_final=0.4)
    return S.run_suite(opt)


def test_table_structure(rows: list[S.SuiteRow]) -> None:
    """Every (robot, reference) case has the same controllers, once each."""
    cases: dict[tuple[str, str], list[str]] = {}
    for r in rows:
        cases.setdefault((r.robot, r.reference), []).append(r.controller)
    assert set(cases) == {("spong_1dof", "slow"), ("spong_1dof", "p2p")}
    names = [sorted(v) for v in cases.values()]
    assert all(n == names[0] for n in names)
    assert len(set(names[0])) == len(names[0])
    assert S.DEFAULT_CONTROLLER in names[0] and "motor PD" in names[0]
    assert len(rows[0].cells()) == len(S.SuiteRow.HEADER)


def test_table_invariants(rows: list[S.SuiteRow]) -> None:
    """median ≤ worst, 0 ≤ t_sat ≤ T, runs ok ≤ plants, finite values where runs succeed,
    and the tuned baseline reports its gains."""
    for r in rows:
        assert r.n_plants == 2 and 0 <= r.n_success <= r.n_plants
        if r.n_success == r.n_plants:
            assert 0 < r.e_l2_median <= r.e_l2_worst < math.inf
            assert 0 <= r.t_saturated_median <= 0.4 + 1e-9
            assert r.u_linf_max > 0 and r.e_tail_worst >= 0
        if r.controller == "motor PD":
            assert r.tuning is not None
            assert set(r.tuning.gains) == {"kp_ratio", "zeta"}
            assert "kp_ratio =" in r.settings and ("interior" in r.settings
                                                   or "at edge" in r.settings)


def test_saturated_time_counts_held_intervals() -> None:
    """t_sat = Σ h over samples with some |u_j| at the limit (independent count)."""
    class R:
        metrics: dict[str, float] = {}
        t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
        u = np.array([[1.0, 0.0], [2.0, 0.0], [0.0, -3.0], [0.5, 0.5], [2.0, 3.0]])
    assert S.saturated_time(R(), [2.0, 3.0]) == pytest.approx(0.2)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", list(S.SUITE_ROBOTS))
def test_robot_modes_below_nyquist(name: str) -> None:
    """√(k/J) and the twist mode stay well below the 1 kHz hold's π/h ≈ 3142 rad/s, and the
    torque limits are one per joint."""
    spec = S.SUITE_ROBOTS[name]
    robot = spec.build()
    f = S.mode_frequencies(robot, spec.mean_pose)
    assert np.all(f["motor"] < 0.25 * math.pi / 1e-3)
    assert np.all(f["twist"] < 0.25 * math.pi / 1e-3)
    assert len(spec.torque_limit) == robot.n_joints == len(spec.mean_pose)


def _row(robot: str, ref: str, ctrl: str, e: float) -> S.SuiteRow:
    return S.SuiteRow(robot, ref, ctrl, "", 1, 1, e, e, 0.0, 1.0, 1.0, 1.0, 0.0)


D = S.DEFAULT_CONTROLLER


def _table(scores: dict[str, dict[str, float]]) -> list[S.SuiteRow]:
    return [_row(rb, ref, c, e) for rb, cs in scores.items() for c, e in cs.items()
            for ref in ("slow", "fast")]


@pytest.mark.parametrize(
    ("scores", "holds", "wins"),
    [
        # default best on all four robots
        ({f"r{i}": {D: 1.0, "pd": 2.0} for i in range(4)}, True, 4),
        # best on three, within 1.5× on the fourth
        ({**{f"r{i}": {D: 1.0, "pd": 2.0} for i in range(3)}, "r3": {D: 1.4, "pd": 1.0}},
         True, 3),
        # best on three, 1.6× on the fourth
        ({**{f"r{i}": {D: 1.0, "pd": 2.0} for i in range(3)}, "r3": {D: 1.6, "pd": 1.0}},
         False, 3),
        # best on two only
        ({**{f"r{i}": {D: 1.0, "pd": 2.0} for i in range(2)},
          **{f"r{i}": {D: 1.1, "pd": 1.0} for i in range(2, 4)}}, False, 2),
        # a failed default (∞) never wins
        ({**{f"r{i}": {D: 1.0, "pd": 2.0} for i in range(3)}, "r3": {D: math.inf, "pd": 1.0}},
         False, 3),
    ],
)
def test_done_means(scores: dict[str, dict[str, float]], holds: bool, wins: int) -> None:
    verdicts, ok, summary = S.done_means(_table(scores))
    assert ok is holds
    assert sum(v.default_wins for v in verdicts) == wins
    assert ("holds" if holds else "does NOT hold") in summary


def test_done_means_judges_against_the_tuned_baselines() -> None:
    """An own H∞ variant (untuned) that is lower is reported, not counted as a loss; a tuned
    baseline that is lower is."""
    rows = [_row("r", "slow", D, 1.0), _row("r", "slow", "H∞ scheduled (d=3)", 0.9),
            _row("r", "slow", "motor PD", 1.2), _row("r", "slow", "composite H∞", 1.1)]
    (v,), _, _ = S.done_means(rows)
    assert v.default_wins and v.best == D and v.best_variant == "H∞ scheduled (d=3)"
    assert v.ratio == pytest.approx(1.0)
    rows.append(_row("r", "slow", "linear H∞ (tuned weight)", 0.95))
    (v,), _, _ = S.done_means(rows)
    assert not v.default_wins and v.best == "linear H∞ (tuned weight)"
    assert v.ratio == pytest.approx(1.0 / 0.95)


def test_done_means_geometric_mean_over_references() -> None:
    """Score = geometric mean over references: 1 and 4 (→ 2) lose to 2.1 and 1.9 (→ 1.998)."""
    rows = [_row("r", "slow", D, 1.0), _row("r", "fast", D, 4.0),
            _row("r", "slow", "pd", 2.1), _row("r", "fast", "pd", 1.9)]
    (v,), _, _ = S.done_means(rows)
    assert v.scores[D] == pytest.approx(2.0) and v.best == "pd" and not v.default_wins
    assert v.ratio == pytest.approx(2.0 / math.sqrt(2.1 * 1.9))


def test_cli_reproduce_suite_dispatches(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """`fjr-pin reproduce suite --quick` runs the suite study with the reduced options."""
    import fjr_pin.studies as studies
    from fjr_pin.cli import main

    seen = {}

    def fake(out_dir, *, options=None):  # type: ignore[no-untyped-def]
        seen["reduced"] = options.reduced
        path = tmp_path / "report.md"
        path.write_text("# suite\n")
        return path

    monkeypatch.setitem(studies.STUDIES, "suite", fake)
    assert main(["reproduce", "suite", "--out", str(tmp_path), "--quick", "--quiet"]) == 0
    assert seen == {"reduced": True}


def test_write_report(tmp_path, rows, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """report.md carries the robots, the Done-means verdict and one table line per row;
    suite.csv one line per row."""
    monkeypatch.setattr(S, "run_suite", lambda opt, executor=None: rows)
    path, out_rows = S.write_report(tmp_path, S.SuiteOptions.quick())
    text = path.read_text()
    assert "## Robots" in text and "## Done means" in text and "## Table" in text
    assert ("holds**" in text) or ("does NOT hold**" in text)
    table = [ln for ln in text.split("## Table", 1)[1].splitlines() if ln.startswith("| spong")]
    assert len(table) == len(rows) == len(out_rows)
    csv_lines = (tmp_path / "suite.csv").read_text().strip().splitlines()
    assert len(csv_lines) == len(rows) + 1


def _spong_move_peak(duration: float, amplitude: float = 1.0) -> float:
    """max_t |u*(t)| of the 1-DOF move −A → A from the closed form, independent of pinocchio:
    τ = I q̈ + mgL sin q, θ = q + τ/k, u* = J θ̈ + τ (I = 1, mgL = 9.8, k = 100, J = 1)."""
    import sympy as sp

    t = sp.symbols("t", real=True)
    s = t / duration
    p = 126 * s**5 - 420 * s**6 + 540 * s**7 - 315 * s**8 + 70 * s**9
    q = -amplitude + 2 * amplitude * p
    tau = sp.diff(q, t, 2) + 9.8 * sp.sin(q)
    u = sp.diff(q + tau / 100, t, 2) + tau
    f = sp.lambdify(t, u, "numpy")
    return float(np.max(np.abs(f(np.linspace(0.0, duration, 4001)))))


def test_p2p_duration_from_actuator_limits() -> None:
    """The 1-DOF move lasts the shortest 0.05 s multiple whose closed-form feedforward peak is
    ≤ ū/1.5 = 36.67 N·m: it fits at D and not at D − 0.05; D does not depend on the run
    length (references() takes none)."""
    spec = S.SUITE_ROBOTS["spong_1dof"]
    D = S.move_duration(spec)
    lim = spec.torque_limit[0] / S.P2P_MARGIN
    assert _spong_move_peak(D) <= lim * (1 + 1e-3)
    assert _spong_move_peak(D - S.P2P_STEP) > lim
    ref = S.references(spec)["p2p"]
    assert isinstance(ref, S.PointToPoint) and ref.duration == D


@pytest.mark.parametrize("name", list(S.SUITE_ROBOTS))
def test_every_suite_reference_is_feasible(name: str) -> None:
    """Every suite reference's feedforward peak is below the actuator limit (so the auto
    design accepts it at any run length), the move's within 1/1.5 of it."""
    spec = S.SUITE_ROBOTS[name]
    robot = spec.build()
    lim = np.asarray(spec.torque_limit)
    for key, ref in S.references(spec, robot).items():
        length = (ref.duration if isinstance(ref, S.PointToPoint)
                  else 2 * math.pi / float(np.min(ref.omega)))  # type: ignore[attr-defined]
        peak = S.feedforward_peak(robot, ref, length)
        assert np.all(peak < lim), (key, peak, lim)
        if key == "p2p":
            assert np.all(peak <= lim / S.P2P_MARGIN)


def test_evaluate_matches_single_runs_and_isolates_failures() -> None:
    """``evaluate`` = one ``simulate`` per pair from x*(0) + e₀ (batched to integrator
    tolerance); a pair whose run raises becomes ``None`` and scores ∞ without losing the
    others."""
    from fjr_pin.exceptions import ParameterError
    from fjr_pin.sim import simulate

    spec = S.SUITE_ROBOTS["spong_1dof"]
    robot = spec.build()
    ref = S.references(spec, robot)["slow"]
    opt = S.SuiteOptions.quick().scaled(t_final=0.3)
    c = S.default_controller(robot, ref, spec.torque_limit, opt.t_final, degree=1)
    plants = [robot, robot.perturbed(0.1, seed=0)]
    got = S.evaluate([(c, p) for p in plants], opt.t_final, opt, spec.torque_limit)
    for p, r in zip(plants, got, strict=True):
        x0 = np.array(c.desired(0.0)[0])
        x0[0] += opt.initial_error
        one = simulate(p, c, opt.t_final, x0=x0,
                       options=SimulationOptions(control_period=opt.control_period, rtol=opt.rtol,
                                                 torque_limit=np.asarray(spec.torque_limit)))
        assert r is not None and r.success
        np.testing.assert_allclose(r.x, one.x, rtol=0, atol=1e-7)

    class Broken:
        """A controller whose every call raises a library error."""
        n_joints = 1

        def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
            return c.desired(t)

        def __call__(self, *args: object, **kw: object) -> np.ndarray:
            raise ParameterError("broken on purpose")

    mixed = S.evaluate([(c, robot), (Broken(), robot)], opt.t_final, opt,  # type: ignore[list-item]
                       spec.torque_limit)
    assert mixed[0] is not None and mixed[0].success
    assert mixed[1] is None
    assert S.e_l2_or_inf(mixed[1]) == math.inf and S.e_l2_or_inf(None) == math.inf
    assert S.e_l2_or_inf(mixed[0]) == pytest.approx(mixed[0].metrics["e_l2"])
