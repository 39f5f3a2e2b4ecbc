"""Yarns of 37 and 61 strands (a core and three or four full rings) and the 100 000-ball yarn."""
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import scenario
from taichi_fibre import specimen, yarn

D = 1e-4  # 0.1 mm strands
ROOT = Path(__file__).resolve().parents[1]


def big_yarn(twist, k, length="2 mm"):
    return scenario(name="yarn", fibre={"length": length, "diameter": "0.1 mm", "strands": k, "twist": twist},
                    interface="none", bond={"modulus": "1.05e10 Pa", "tensile_strength": "700 MPa",
                                            "shear_strength": "700 MPa"})


@pytest.mark.parametrize("k, rings", [(37, (6, 12, 18)), (61, (6, 12, 18, 24))])
def test_untwisted_rings_lie_one_diameter_apart(k, rings):
    """Untwisted, ring m of 6 m strands lies at m D: its neighbours are 2 m D sin(pi / 6 m) >= D apart
    (3.0 D needs only 2.88 D for 18 strands, 4 D 3.83 D for 24), so the floor r_{m-1} + D decides."""
    lay = yarn.layout(k, D, 0.0)
    assert lay.core and lay.counts == rings
    assert np.allclose(lay.ring_radii, D * np.arange(1, len(rings) + 1), rtol=1e-12)
    for r, n in zip(lay.ring_radii, rings):
        assert 2.0 * r * math.sin(math.pi / n) >= D * (1 - 1e-12)


@pytest.mark.parametrize("k", [37, 61])
@pytest.mark.parametrize("angle", [2.0, 5.0, 10.0, 20.0])
def test_twisted_rings_are_the_tightest_that_do_not_overlap(k, angle):
    """Each ring at the smallest radius clear of the ring inside (r_m >= r_{m-1} + D) and of itself
    (neighbouring helices' centre lines at least D apart): one of the two is tight."""
    t = yarn.twist_for_angle(k, D, math.radians(angle))
    lay = yarn.layout(k, D, t)
    inner = 0.0
    for r, n in zip(lay.ring_radii, lay.counts):
        own = yarn.helix_distance(r, n, t)
        assert r >= inner + D * (1 - 1e-12) and own >= D * (1 - 1e-9)
        assert math.isclose(r, inner + D, rel_tol=1e-9) or math.isclose(own, D, rel_tol=1e-9)
        inner = r
    assert math.isclose(math.atan(2 * math.pi * lay.ring_radii[-1] * t), math.radians(angle), rel_tol=1e-9)
    # the phases: ring m's 6 m strands evenly spaced
    start = 1
    for n in lay.counts:
        assert np.allclose(np.diff(lay.phase[start:start + n]), 2 * math.pi / n)
        start += n


@pytest.mark.parametrize("k", [37, 61])
@pytest.mark.parametrize("twist", ["0 deg", "10 deg"])
def test_big_yarns_balls_do_not_overlap(k, twist):
    spec = specimen.build_chain(big_yarn(twist, k))
    assert spec.strands == k and len(spec.strand_sizes) == k
    assert yarn.closest_approach(spec) >= D * (1 - 1e-9)
    radial = np.hypot(spec.pos[:, 1], spec.pos[:, 2])
    assert radial.max() == pytest.approx(yarn.layout(k, D, spec_twist(twist, k)).ring_radii[-1], rel=1e-12)


def spec_twist(twist, k):
    return big_yarn(twist, k).fibre.twist


def test_strand_counts_beyond_the_rings_are_refused():
    for k in (20, 36, 38, 60):
        with pytest.raises(ValueError, match="7, 19, 37 or 61"):
            yarn.rings(k)


def test_the_100000_ball_yarn_builds_and_the_engine_accepts_it():
    """benchmarks/yarn_61.yaml: 61 strands of 24.4 um, 40 mm, 10 deg, about 100 000 balls; the
    engine advances it (friction only, the broad phase over the whole yarn) with finite forces."""
    from taichi_fibre.runner import build_batch, prepare_all
    from taichi_fibre.scenario import load_scenario

    scn = load_scenario(ROOT / "benchmarks" / "yarn_61.yaml")
    n_plain = specimen.ball_count(scn.fibre.length, scn.fibre.diameter) * 61
    assert yarn.ball_total(scn) > 100_000 > n_plain * 0.99
    p = prepare_all([scn])[0]
    assert p.plan.n_balls == yarn.ball_total(scn) == p.specimen.n_balls
    b = build_batch([p])
    b.advance(20)
    balls = b.balls(0)
    assert np.isfinite(balls.force).all() and np.isfinite(balls.pos).all()
    assert b.reading(0).status != "diverged" and int(b.steps[0]) == 20
