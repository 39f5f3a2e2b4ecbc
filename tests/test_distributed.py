"""Scale-out: a population on a local Dask cluster of two worker processes equals the in-process run."""
import pytest

from conftest import SCENARIOS
from taichi_fibre.population import run_population
from taichi_fibre.scenario import load_scenario

distributed = pytest.importorskip("distributed")


def test_population_on_a_local_dask_cluster_equals_in_process():
    scn = load_scenario(SCENARIOS / "population_unretted.yaml", ["fibre.length=6 mm"])
    local = run_population(scn, 12, seed=5, fit_weibull=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = run_population(scn, 12, seed=5, batch_size=4, fit_weibull=False, scheduler=cluster.scheduler_address)
    keys = ("max_force_N", "elongation_mm", "failed_bond", "steps", "curve_type")
    assert [tuple(r[k] for k in keys) for r in remote.results] == [tuple(r[k] for k in keys) for r in local.results]


def test_unreachable_scheduler_is_a_clear_error():
    from taichi_fibre.errors import FibreError

    scn = load_scenario(SCENARIOS / "population_unretted.yaml", ["fibre.length=6 mm"])
    with pytest.raises(FibreError, match="cannot reach"):
        run_population(scn, 2, seed=1, scheduler="tcp://127.0.0.1:9", fit_weibull=False)


def test_sweep_and_calibration_on_a_local_dask_cluster():
    from taichi_fibre import calibration as C
    from taichi_fibre.sweep import run_sweep

    base = load_scenario(SCENARIOS / "unretted.yaml", ["fibre.length=6 mm"])
    vary = [("fibre.length", ["4 mm", "6 mm", "8 mm"])]
    local = run_sweep(base, vary)
    grid = [9e9, 1.02e10, 1.1e10]
    cal_local = C.grid(base, "bond.modulus", grid, 0.2e-3, 358e6)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = run_sweep(base, vary, scheduler=cluster.scheduler_address)
        cal_remote = C.grid(base, "bond.modulus", grid, 0.2e-3, 358e6, scheduler=cluster.scheduler_address)
    assert [r.elongation_mm for r in remote.results] == [r.elongation_mm for r in local.results]
    assert [r.simulated_elongation_m for r in cal_remote.rows] == [r.simulated_elongation_m for r in cal_local.rows]
