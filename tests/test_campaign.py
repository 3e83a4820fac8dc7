"""Tests of fjr_pin.campaign: Monte-Carlo campaigns, executors, resuming, statistics."""

from __future__ import annotations

import functools
import importlib.resources
import json
import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import fjr_pin.sim.campaign as campaign
from fjr_pin.control import HinfTrackingController
from fjr_pin.exceptions import ParameterError
from fjr_pin.robot.model import PERTURBABLE
from fjr_pin.sim.campaign import (
    CampaignResult,
    load_campaign,
    map_samples,
    monte_carlo,
    sample_seeds,
)
from fjr_pin.sim.options import SimulationOptions
from fjr_pin.sim.simulate import simulate

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
T_FINAL = 0.2
REL = 0.1
METRICS = ("e_l2", "e_linf", "du_l2", "du_linf", "u_linf", "e_linf_tail")


@pytest.fixture(scope="module")
def serial(spong, spong_hinf) -> CampaignResult:
    return monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=6, relative=REL, seed=7)


def _same(a: CampaignResult, b: CampaignResult) -> None:
    """The same tables, sample by sample: plants, seeds and outcomes bit-identical, metrics
    to rounding (the samples run in lockstep batches whose size depends on the executor,
    and a stacked matrix product may round differently from a smaller one)."""
    assert a.metric_names == b.metric_names and a.parameter_names == b.parameter_names
    for k in (*a.parameter_names, "success", "seed"):
        np.testing.assert_array_equal(a.table[k], b.table[k], err_msg=k)
    for k in a.metric_names:
        np.testing.assert_allclose(a.table[k], b.table[k], rtol=1e-12, atol=1e-14, err_msg=k)
    assert a.status == b.status


# ------------------------------------------------------------------ seeds and table


def test_sample_seeds_are_spawned_and_prefix_stable():
    """Seed i depends only on (seed, i): a longer campaign extends a shorter one."""
    s5, s9 = sample_seeds(3, 5), sample_seeds(3, 9)
    assert s9[:5] == s5
    assert len(set(s9)) == 9
    assert sample_seeds(4, 5) != s5
    ss = np.random.SeedSequence(3).spawn(5)[2]
    assert s5[2] == int(ss.generate_state(1, dtype=np.uint64)[0])


def test_table_has_metrics_and_drawn_parameters(serial, spong):
    """Each metric is an (N,) array; each perturbed parameter an (N, n) factor array."""
    assert serial.n_samples == 6
    for k in METRICS:
        assert serial.table[k].shape == (6,)
    assert set(serial.parameter_names) == set(PERTURBABLE)  # untouched ones at factor 1
    np.testing.assert_array_equal(serial.table["length"], 1.0)
    for k in serial.parameter_names:
        f = serial.table[k]
        assert f.shape == (6, spong.n_joints)
        assert np.all(np.abs(f - 1.0) <= REL)
    assert np.all(serial.success)
    assert serial.table["seed"].dtype == np.uint64


def test_sample_is_reproducible_from_its_seed(serial, spong, spong_hinf):
    """Plant i is robot.perturbed(relative, seed=seeds[i]) and its metrics are those of a
    direct simulation (to rounding: the campaign steps its samples as one lockstep batch)."""
    i = 4
    plant = spong.perturbed(REL, seed=serial.seeds[i])
    for k, v in plant.perturbation.items():
        np.testing.assert_array_equal(serial.table[k][i], v)
    res = simulate(plant, spong_hinf, T_FINAL)
    for k in METRICS:
        assert serial.table[k][i] == pytest.approx(res.metrics[k], rel=1e-9, abs=1e-12)


def test_summary_statistics_match_numpy(serial):
    s = serial.summary()
    v = serial.table["e_linf"]
    assert s["e_linf"]["mean"] == pytest.approx(np.mean(v), rel=1e-14)
    assert s["e_linf"]["std"] == pytest.approx(np.std(v), rel=1e-14)
    assert s["e_linf"]["min"] == np.min(v) and s["e_linf"]["max"] == np.max(v)
    assert s["e_linf"]["p95"] == pytest.approx(np.percentile(v, 95), rel=1e-14)
    assert s["e_linf"]["count"] == 6
    text = serial.format_summary()
    assert "e_linf" in text and "success: 6/6" in text


def test_plot_and_csv_are_written(serial, tmp_path):
    fig = serial.plot(["e_linf", "du_linf"], path=tmp_path / "mc.png")
    assert (tmp_path / "mc.png").stat().st_size > 1000
    assert len([a for a in fig.axes if a.get_visible()]) == 2
    p = serial.to_csv(tmp_path / "mc.csv")
    lines = p.read_text().splitlines()
    assert len(lines) == 8 and lines[0].startswith("index,seed,success,status,")
    assert lines[-1].startswith("# written by fjr_pin, sha256 ")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["mc.csv", "mc.png"]
    with pytest.raises(ParameterError, match="unknown metric 'e_lnf'"):
        serial.plot(["e_lnf"])


# ------------------------------------------------------------------ executors


def test_thread_pool_gives_identical_samples(serial, spong, spong_hinf):
    """Threads share nothing: each sample runs its own copy of the controller."""
    with ThreadPoolExecutor(2) as ex:
        par = monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=6, relative=REL, seed=7,
                          executor=ex)
    _same(serial, par)


def test_process_pool_with_factory_gives_identical_samples(serial, spong, ref):
    """A picklable factory (a partial of the controller class) on two processes."""
    factory = functools.partial(HinfTrackingController, degree=3, progress=False)
    with ProcessPoolExecutor(2) as ex:
        par = monte_carlo(spong, factory, reference=ref, t_final=T_FINAL, n_samples=6,
                          relative=REL, seed=7, executor=ex)
    _same(serial, par)


def test_dask_local_cluster_gives_identical_samples(serial, spong, spong_hinf):
    """dask.distributed LocalCluster(2 processes, 1 thread each) via Client.get_executor()."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        par = monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=6, relative=REL, seed=7,
                          executor=client.get_executor())
    _same(serial, par)


def test_lambda_factory_on_a_process_pool_is_refused_clearly(spong, ref):
    with ProcessPoolExecutor(1) as ex, pytest.raises(ParameterError, match="pickled.*partial"):
        monte_carlo(spong, lambda r, q: HinfTrackingController(r, q), reference=ref,
                    design="plant", t_final=T_FINAL, n_samples=2, executor=ex)


def test_map_samples_keeps_job_order_and_reports_each_result():
    seen = []
    with ThreadPoolExecutor(3) as ex:
        out = map_samples(math.sqrt, [9.0, 4.0, 1.0, 16.0], ex,
                          on_result=lambda i, r: seen.append((i, r)))
    assert out == [3.0, 2.0, 1.0, 4.0]
    assert sorted(seen) == [(0, 3.0), (1, 2.0), (2, 1.0), (3, 4.0)]
    assert map_samples(math.sqrt, [4.0]) == [2.0]
    with pytest.raises(ParameterError, match="`executor` must be a concurrent.futures"):
        map_samples(math.sqrt, [4.0], executor="threads")  # type: ignore[arg-type]


def test_region_of_attraction_runs_on_a_process_pool(spong, spong_hinf):
    """roa's executor path gives the same radii as the serial one."""
    from fjr_pin.sim.roa import region_of_attraction

    kw = dict(n_directions=2, s_max=0.5, rtol=0.3, t_final=0.3, converge_tol=0.5,
              certify=False, seed=1)
    a = region_of_attraction(spong, spong_hinf, **kw)
    with ProcessPoolExecutor(2) as ex:
        b = region_of_attraction(spong, spong_hinf, executor=ex, **kw)
    np.testing.assert_array_equal(a.radii, b.radii)


# ------------------------------------------------------------------ per-plant designs


def _factory_that_fails_for_stiff_plants(robot, reference):
    if robot.stiffness[0] > 100.0:
        raise ParameterError("no design for this plant (test)")
    return HinfTrackingController(robot, reference, degree=1, progress=False)


def test_plant_designs_record_library_errors_as_samples(spong, ref):
    """design='plant' builds a controller per plant; a library error is a sample result."""
    res = monte_carlo(spong, _factory_that_fails_for_stiff_plants, reference=ref,
                      design="plant", t_final=T_FINAL, n_samples=6, seed=2)
    stiff = res.table["stiffness"][:, 0] > 1.0
    assert stiff.any() and (~stiff).any()
    assert all(res.status[i] == "error" for i in np.flatnonzero(stiff))
    assert all("no design for this plant" in res.message[i] for i in np.flatnonzero(stiff))
    assert np.all(np.isnan(res.table["e_linf"][stiff]))
    assert np.all(res.success[~stiff])
    assert res.summary()["e_linf"]["count"] == int(np.sum(~stiff))


def test_diverging_samples_are_results(spong, spong_hinf):
    """A run that diverges is success=False with its status, not an exception."""
    res = monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=3,
                      options=SimulationOptions(divergence_threshold=1e-3))
    assert not np.any(res.success)
    assert set(res.status) == {"diverged"}
    assert math.isnan(res.summary()["e_linf"]["mean"])


# ------------------------------------------------------------------ resume


def test_samples_are_written_and_a_campaign_resumes(spong, spong_hinf, serial, tmp_path,
                                                    monkeypatch):
    """An interrupted campaign keeps its finished samples (no temporary files left) and
    resume=True runs only the missing ones; the result equals an uninterrupted run."""
    out = tmp_path / "mc"
    real = campaign._run_chunk
    calls: list[int] = []

    def interrupted(jobs):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.extend(j.index for j in jobs)
        return real(jobs)

    # batches of one sample: the interrupt comes after three finished batches
    monkeypatch.setattr(campaign, "_run_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=6, relative=REL, seed=7,
                    out_dir=out, batch_size=1)
    assert sorted(p.name for p in out.iterdir()) == [f"sample_{i:05d}.json" for i in range(3)]
    d = json.loads((out / "sample_00001.json").read_text())
    assert d["format_version"] == campaign.CAMPAIGN_FORMAT_VERSION and d["index"] == 1

    calls.clear()
    monkeypatch.setattr(campaign, "_run_chunk", lambda jobs: (
        calls.extend(j.index for j in jobs), real(jobs))[1])
    res = monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=6, relative=REL, seed=7,
                      out_dir=out, resume=True)
    assert calls == [3, 4, 5] and res.n_resumed == 3
    _same(serial, res)
    _same(serial, load_campaign(out))


def test_batch_size_does_not_change_the_samples(serial, spong, spong_hinf):
    """Lockstep batches of 1, 4 or all samples: the same campaign, to rounding."""
    for size in (1, 4):
        _same(serial, monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=6, relative=REL,
                                  seed=7, batch_size=size))


def test_resume_refuses_samples_of_another_campaign(spong, spong_hinf, tmp_path):
    out = tmp_path / "mc"
    monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=1, seed=1, out_dir=out)
    with pytest.raises(ParameterError, match="different campaign"):
        monte_carlo(spong, spong_hinf, t_final=T_FINAL, n_samples=2, seed=2, out_dir=out,
                    resume=True)


# ------------------------------------------------------------------ arguments


BAD_ARGUMENTS = [
    (dict(n_samples=0), ParameterError, r"`n_samples` must be an integer >= 1"),
    (dict(t_final=-1.0), ParameterError, r"`t_final` must be a finite time \[s\] > 0"),
    (dict(relative=1.5), ParameterError, r"`relative` must be in \[0, 1\)"),
    (dict(seed=-1), ParameterError, r"`seed` must be a non-negative integer"),
    (dict(resume=True), ParameterError, r"`resume=True` needs `out_dir=`"),
    (dict(design="oracle"), ParameterError, r"`design` must be 'nominal' or 'plant'"),
    (dict(design="plant"), ParameterError, r"needs a factory"),
    (dict(x0=np.zeros(4)), ParameterError, r"`x0` cannot be set"),
    (dict(parameters=("mas",)), ParameterError, r"Did you mean 'mass'"),
    (dict(control_periodd=1e-3), TypeError, r"control_periodd"),
]


@pytest.mark.parametrize(("kwargs", "exception", "match"), BAD_ARGUMENTS)
def test_bad_arguments(spong, spong_hinf, kwargs, exception, match, tmp_path, monkeypatch):
    """Each bad argument is refused up front (or, for an unknown simulate option, by
    simulate's own TypeError) and no file is written."""
    monkeypatch.chdir(tmp_path)
    args = dict(t_final=T_FINAL, n_samples=2) | kwargs
    with pytest.raises(exception, match=match):
        monte_carlo(spong, spong_hinf, **args)
    assert list(tmp_path.iterdir()) == []


def test_bisection_lookahead_gives_the_plain_bisection_in_half_the_rounds(monkeypatch):
    """bisect_radii with lookahead tries, with each midpoint m, the two midpoints the next
    halving could need; with a synthetic convergence test (a ray converges iff
    s ≤ its true radius, one of them everywhere, one nowhere) the radii are exactly the
    plain bisection's, every plain trial is among the lookahead's, in half the rounds."""
    import fjr_pin.sim.roa as roa

    true = np.array([0.37, 1.91, 2.5, 0.0, 1.0, 0.0625])

    def fake(plants, controllers, x0s, t_final, converge_tol, options):  # noqa: ANN001
        calls.append(len(plants))
        s = x0s[:, 0]
        return [bool(si <= true[int(j)]) for si, j in zip(s, x0s[:, 1], strict=True)]

    monkeypatch.setattr(roa, "converges_batch", fake)
    J = true.size
    starts = np.column_stack([np.zeros(J), np.arange(J)])
    steps = np.column_stack([np.ones(J), np.zeros(J)])
    out = {}
    for look in (False, True):
        calls: list[int] = []
        tried: list[tuple[int, float, bool]] = []
        radii, runs = roa.bisect_radii([None] * J, [None] * J, starts, steps, s_max=2.0,
                                       rtol=0.02, t_final=1.0, converge_tol=1e-2, options={},
                                       record=tried, lookahead=look)
        out[look] = (radii, runs, len(calls), {(j, s) for j, s, _ in tried})
    (r0, n0, c0, t0), (r1, n1, c1, t1) = out[False], out[True]
    np.testing.assert_array_equal(r0, r1)
    assert r0[2] == 2.0 and r0[3] == 0.0 and abs(r0[0] - 0.37) <= 0.04
    assert t0 <= t1 and np.all(n1 >= n0)
    assert c1 - 1 == math.ceil((c0 - 1) / 2)
