"""Cantilever and torsion of a bonded chain against beam theory."""
import pytest

from conftest import close, scenario
from taichi_fibre.runner import run_batch


def cantilever(n_balls, length_mm=5.1, **solver):
    d = length_mm / (n_balls - 1)
    return scenario(fibre={"length": f"{length_mm} mm", "diameter": f"{d} mm"},
                    test={"kind": "cantilever", "tip_force": "1e-4 N"}, solver=solver)


def test_cantilever_tip_deflection_against_bending_plus_shear():
    r = run_batch([cantilever(16)])[0]
    assert r.status == "done"
    assert close(r.extra["tip_deflection_mm"], r.extra["theory_tip_deflection_mm"], rtol=0.02)


def test_cantilever_converges_with_ball_count():
    """Same fibre, coarse and fine: the error against beam theory falls (about as 1/n^2)."""
    coarse, fine = run_batch([cantilever(6), cantilever(16)])
    err = [abs(r.extra["tip_deflection_mm"] / r.extra["theory_tip_deflection_mm"] - 1) for r in (coarse, fine)]
    assert err[1] < err[0] / 4
    assert err[1] < 0.02


def test_cantilever_along_another_direction():
    # a tight static criterion, so both runs stop as close to equilibrium as the comparison needs
    ref = run_batch([cantilever(11, static_tolerance=1e-11)])[0]
    tilted = cantilever(11, static_tolerance=1e-11)
    tilted = tilted.with_overrides({"fibre.direction": [1.0, -2.0, 0.5]})
    r = run_batch([tilted])[0]
    assert close(r.extra["tip_deflection_mm"], ref.extra["tip_deflection_mm"], rtol=1e-6)


@pytest.mark.parametrize("ratio", [1.0, 2.5])
def test_torsion_against_TL_over_GJ(ratio):
    scn = scenario(fibre={"length": "5 mm"}, bond={"stiffness_ratio": ratio},
                   test={"kind": "torsion", "end_torque": "1e-7 N m"})
    r = run_batch([scn])[0]
    assert r.status == "done"
    assert close(r.extra["twist_rad"], r.extra["theory_twist_rad"], rtol=1e-4)
