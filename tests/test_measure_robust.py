"""Lab data that must never be silently wrong: noisy curves, slack, odd exports, bad tables, bad summaries."""
import math

import numpy as np
import pytest

from conftest import close
from taichi_fibre import lab as M

GAUGE = 25e-3
TEX = 139.0


def sample(sid="s1", gauge=GAUGE):
    return M.Sample(sid, "g", mass_kg=TEX * 1e-6 * 0.045, length_m=0.045, gauge_length_m=gauge)


def noisy_linear(f_max=30.0, e_rise=0.8e-3, lead=0.3e-3, noise=0.01, n=3000, seed=0):
    """A flat zero-load lead-in of ``lead`` (slack), a linear rise to ``f_max`` over ``e_rise``, a brittle
    drop; Gaussian load noise of SD ``noise`` * f_max on every point. Analytic work to the maximum:
    f_max * e_rise / 2 (the lead-in carries no load)."""
    rng = np.random.default_rng(seed)
    e = np.linspace(0.0, lead + e_rise, n)
    f = np.where(e <= lead, 0.0, f_max * (e - lead) / e_rise)
    e = np.append(e, [e[-1] * 1.001, e[-1] * 1.002])
    f = np.append(f, [0.3 * f_max, 0.0])
    f = f + rng.normal(0.0, noise * f_max, len(f))
    return e, f


@pytest.mark.parametrize("seed", range(5))
def test_work_of_rupture_survives_slack_and_noise(seed):
    """Area up to the maximum load: a flat zero-load start and 1 % load noise on each of 3000 points
    leave the analytic 0.5 * 30 N * 0.8 mm = 12 mJ within 4 % (the noisy maximum comes a little early:
    -3 % at worst over 40 seeds); the old first-zero-slope rule gave about 0."""
    e, f = noisy_linear(seed=seed)
    r = M.properties(sample(), M.Curve(e, f))
    assert close(r.work_of_rupture_mJ, 0.5 * 30.0 * 0.8, rtol=0.04)
    assert close(r.max_load_N, 30.0, rtol=0.05)
    area = math.pi * M.diameter_from_fineness(TEX) ** 2 / 4
    assert close(r.modulus_GPa, 30.0 / area / (0.8e-3 / GAUGE) * 1e-9, rtol=0.03)


def test_work_of_rupture_noise_free_with_slack_is_exact():
    e, f = noisy_linear(noise=0.0)
    r = M.properties(sample(), M.Curve(e, f))
    assert close(r.work_of_rupture_mJ, 12.0, rtol=1e-3)


def test_slack_does_not_make_a_linear_curve_polynomial():
    """The rise is judged from the onset of load, not from the slack before it."""
    e, f = noisy_linear(lead=0.6e-3, noise=0.005)
    assert M.classify(e, f) == "linear-brittle"
    e = np.linspace(0, 1e-3, 400)
    ep = np.append(np.concatenate([np.linspace(0, 0.5e-3, 100), 0.5e-3 + e]), 1.5001e-3)
    fp = np.append(np.concatenate([np.zeros(100), 30 * (e / 1e-3) ** 2]), 0.0)
    assert M.classify(ep, fp) == "polynomial-brittle"
