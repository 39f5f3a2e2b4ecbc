"""The Taichi kernels against an independent NumPy implementation of the same step."""
import dataclasses

import numpy as np

from conftest import scenario
from taichi_fibre.engine.numpy_model import NumpyChains
from taichi_fibre.engine.state import Batch
from taichi_fibre.runner import prepare_all


def perturbed_batch(damping):
    # at one speed: the schedule's fast stage would break a bond within the 400 steps compared
    scns = [scenario(fibre={"length": "3 mm"}, solver={"damping": damping, "grip_schedule": False}),
            scenario(fibre={"length": "3 mm", "direction": [1, 2, 3]}, solver={"damping": damping, "grip_schedule": False})]
    prepared = prepare_all(scns)
    # the contacts act in both models: the kernel is not to stop at the first (a step of the bonds only)
    controls = [dataclasses.replace(p.loading.control, max_steps=10**9, uncounted_contacts=False) for p in prepared]
    batch = Batch([p.specimen for p in prepared], controls, record_capacity=64)
    rng = np.random.default_rng(7)
    batch.vel += rng.normal(scale=0.3, size=batch.vel.shape)  # lateral motion: shear, bending, contacts
    batch.spin += rng.normal(scale=300.0, size=batch.spin.shape)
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
    for name in ("shear_force", "bending_moment"):
        got = np.stack([getattr(batch.bonds(f), name) for f in range(batch.n_fibres)])
        want = getattr(ref, name)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-7 * np.abs(want).max())
    assert np.abs(ref.shear_force).max() > 0  # shear really developed


def test_numpy_model_matches_the_kernels_with_local_damping_over_few_steps():
    batch = perturbed_batch(damping=0.7)
    ref = NumpyChains(batch)
    for _ in range(3):
        ref.step()
    batch.advance(3)
    np.testing.assert_allclose(batch.vel.reshape(ref.vel.shape), ref.vel, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batch.spin.reshape(ref.spin.shape), ref.spin, rtol=1e-9, atol=1e-9)


def test_numpy_model_matches_the_kernels_under_ramped_loads():
    """Loads rising at a rate up to the ramp's end and held after it, local damping from a given step on,
    the beams' quasi-static start: the two implementations step alike."""
    scns = [scenario(fibre={"length": "3 mm", "direction": [1, 2, 3]}, test={"kind": "cantilever", "tip_force": "1e-2 N"}),
            scenario(fibre={"length": "3 mm", "direction": [0, 0, 1]}, test={"kind": "torsion", "end_torque": "1e-4 N m"})]
    prepared = prepare_all(scns)
    steps = 400
    controls = [dataclasses.replace(p.loading.control, max_steps=10**9, ramp_steps=150, damping_from=steps - 3)
                for p in prepared]
    batch = Batch([p.specimen for p in prepared], controls, record_capacity=64)
    ref = NumpyChains(batch)
    x0 = batch.pos.copy().reshape(ref.pos.shape)
    for _ in range(steps):
        ref.step()
    batch.advance(steps)
    scale = np.abs(ref.pos - x0).max()
    np.testing.assert_allclose(batch.pos.reshape(ref.pos.shape), ref.pos, rtol=0, atol=1e-9 * scale)
    spin = batch.spin.reshape(ref.spin.shape)
    np.testing.assert_allclose(spin, ref.spin, rtol=0, atol=1e-9 * np.abs(ref.spin).max())
    assert np.abs(ref.spin).max() > 0 and np.abs(batch.vel).max() > 0
