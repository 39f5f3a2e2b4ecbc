"""The Taichi kernels against an independent NumPy implementation of the same step."""
import sys
from pathlib import Path

import numpy as np

from conftest import scenario
from taichi_fibre.engine import layout as L
from taichi_fibre.runner import build_batch, prepare_all

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.numpy_model import NumpyChains  # noqa: E402


def perturbed_batch(damping):
    scns = [scenario(fibre={"length": "3 mm"}, solver={"damping": damping}),
            scenario(fibre={"length": "3 mm", "direction": [1, 2, 3]}, solver={"damping": damping})]
    batch = build_batch(prepare_all(scns))
    rng = np.random.default_rng(7)
    batch.vel += rng.normal(scale=0.3, size=batch.vel.shape)  # lateral motion: shear, bending, contacts
    batch.spin += rng.normal(scale=300.0, size=batch.spin.shape)
    batch.fi[:, L.FI_MAX_STEPS] = 10**9
    return batch


def test_numpy_model_matches_the_kernels_in_a_bent_stretched_chain():
    """Undamped, so no sign(v) switch can amplify rounding differences over many steps."""
    batch = perturbed_batch(damping=0.0)
    ref = NumpyChains(batch)
    x0 = batch.pos.copy()
    steps = 400
    for _ in range(steps):
        ref.step()
    batch.advance(steps)
    pos = batch.pos.reshape(ref.pos.shape)
    scale = np.abs(ref.pos - x0.reshape(ref.pos.shape)).max()
    np.testing.assert_allclose(pos, ref.pos, rtol=0, atol=1e-9 * scale + 1e-15)
    np.testing.assert_allclose(batch.bond_vec.reshape(ref.bvec.shape), ref.bvec,
                               rtol=0, atol=1e-7 * np.abs(ref.bvec).max())
    assert np.abs(ref.bvec[:, :, L.BV_SHEAR]).max() > 0  # shear really developed


def test_numpy_model_matches_the_kernels_with_local_damping_over_few_steps():
    batch = perturbed_batch(damping=0.7)
    ref = NumpyChains(batch)
    for _ in range(3):
        ref.step()
    batch.advance(3)
    np.testing.assert_allclose(batch.vel.reshape(ref.vel.shape), ref.vel, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batch.spin.reshape(ref.spin.shape), ref.spin, rtol=1e-9, atol=1e-9)
