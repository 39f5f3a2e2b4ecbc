"""The time step: a bound on the stiffness that can act, checked against the engine's own stiffness.

The stiffness matrices here are not assembled from the code under test: each column is the
engine's force and moment response (one kernel step) to a small displacement or rotation of
one degree of freedom, so they check the linearisation of ``specimen.stiffness_bound``
against the laws the kernels apply.
"""
import math
import warnings

import numpy as np
import pytest

from conftest import scenario
from taichi_fibre import loading, runner
from taichi_fibre.engine.state import Batch, Control
from taichi_fibre.specimen import build_chain, critical_timestep, perpendicular, step_contacts, stiffness_bound

INTERFACE = {"modulus": "2e9 Pa", "stiffness_ratio": 1.0, "tensile_strength": "40 MPa", "shear_strength": "40 MPa",
             "radius_multiplier": 0.5}


def engine_stiffness(spec, h_rel=1e-8):
    """(6n, 6n) K = -dF/dq of the engine's forces and moments, q each ball's translation and rotation:
    one fibre per degree of freedom, displaced by h (a rotation by h / R), one step's forces."""
    n, r = spec.n_balls, float(spec.radius[0])
    h = h_rel * 2.0 * r
    dt = 1e-9  # the increments are velocity * dt: any dt
    specs, controls = [], []
    for j in range(6 * n + 1):  # the last: unperturbed
        s = build_chain_copy(spec)
        if j < 6 * n:
            i, c = divmod(j, 6)
            if c < 3:
                s.pos[i, c] += h
                s.vel0[i, c] = h / dt
            else:
                s.spin0[i, c - 3] = (h / r) / dt
        specs.append(s)
        controls.append(Control(dt=dt, damping=0.0, max_steps=1, record_every=10, tdir=perpendicular(spec.axis),
                                energy_check=False))
    b = Batch(specs, controls, record_capacity=4)
    b.advance(1)
    f = np.concatenate([b.force.reshape(len(specs), n, 3), b.moment.reshape(len(specs), n, 3)], axis=2)
    f = f.reshape(len(specs), 6 * n)
    step = np.array([h if c < 3 else h / r for c in np.arange(6 * n) % 6])
    k = -(f[:-1] - f[-1]) / step[:, None]  # row j: the response to dof j (K symmetric: its column j)
    return 0.5 * (k + k.T), np.abs(k - k.T).max() / np.abs(k).max()


def build_chain_copy(spec):
    from copy import deepcopy

    return deepcopy(spec)


def omega_max(spec, k):
    m = np.concatenate([np.repeat(spec.mass[:, None], 3, 1), np.repeat(spec.inertia[:, None], 3, 1)], 1).ravel()
    return math.sqrt(np.linalg.eigvalsh(k / np.sqrt(np.outer(m, m))).max())


def stretched(spec, factor=1.0 + 1e-6):
    """The specimen laid out a little longer than its bonds: its bonded neighbours' contacts apart."""
    spec.pos *= factor
    return spec


def crimped():
    return scenario(fibre={"length": "4 mm", "crimp": {"amplitude": "0.1 mm", "wavelength": "2 mm"}})


CASES = {
    "straight strand": lambda: stretched(build_chain(scenario(fibre={"length": "5 mm"}))),
    "strand, bond ks = kn / 2.5": lambda: stretched(build_chain(scenario(fibre={"length": "5 mm"},
                                                                          bond={"stiffness_ratio": 2.5}))),
    "bundle of 3, interface bonds": lambda: stretched(build_chain(scenario(fibre={"length": "2 mm", "strands": 3},
                                                                            interface=INTERFACE))),
    "crimped strand (a cantilever's)": lambda: stretched(build_chain(crimped())),
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_bonds_step_is_below_the_engines_stability_limit_and_close_to_it(name):
    """dt_crit (no damping) <= 2 / omega_max of the engine's stiffness, and >= 0.9 of it
    for uniform strands (0.85 for the others: the bound is Gershgorin's, with weights)."""
    spec = CASES[name]()
    # strands side by side count their contacts; a crimped strand's neighbours touch as a straight one's
    assert step_contacts(spec) == ("bundle" in name)
    k, asym = engine_stiffness(spec)
    assert asym < 1e-4  # the linearised laws are symmetric (a check of the finite differences)
    limit = 2.0 / omega_max(spec, k)
    dt = critical_timestep(spec, damping=0.0, contacts=step_contacts(spec))
    assert dt <= limit
    assert dt >= (0.9 if "strand" in name and "crimp" not in name else 0.85) * limit


def pressed_strands(modulus="1e10 Pa"):
    """Two strands held by their contacts only, laid 1 % closer than a diameter: every facing pair
    is compressed, so the contacts act on both sides of the state (a linear stiffness)."""
    scn = scenario(fibre={"length": "1.5 mm", "strands": 2}, interface="none", ball={"modulus": modulus})
    spec = stretched(build_chain(scn))
    across = spec.pos[1::2] - spec.pos[0::2]
    spec.pos[1::2] -= 0.005 * across
    spec.pos[0::2] += 0.005 * across
    return spec


def test_contacts_that_touch_are_counted_and_bound_the_step():
    """Two strands pressed together: step_contacts counts their contacts, and the step with them is
    below the engine's limit; with the bonds only it would be above it (stiff balls)."""
    spec = pressed_strands()
    assert step_contacts(spec)
    k, _ = engine_stiffness(spec)
    limit = 2.0 / omega_max(spec, k)
    assert critical_timestep(spec, 0.0, contacts=True) <= limit < critical_timestep(spec, 0.0, contacts=False)
    # counted are the pairs within twice their contact distance (diagonals, next but one) and the bonded
    # pairs' contacts, apart here;
    # the bound on the pairs that touch alone is close to the limit
    touching = np.array([[i, i + 1] for i in range(0, spec.n_balls, 2)])
    assert 0.85 * limit <= 2.0 / math.sqrt(stiffness_bound(spec, touching, bonded_contacts=False)) <= limit


def test_local_damping_lowers_the_limit_by_sqrt_1_plus_alpha():
    """A free strand set shaking at random, local damping 0.7: at the critical step (safety 1, which
    holds 1 / sqrt(1 + alpha)) it stays bounded; at 1.2 times the damped limit of its engine
    stiffness (still 0.92 of the undamped one) it diverges: the damped limit is real, and close."""
    spec = stretched(build_chain(scenario(fibre={"length": "5 mm"})))
    k, _ = engine_stiffness(spec)
    undamped = 2.0 / omega_max(spec, k)
    damped = undamped / math.sqrt(1.7)
    crit = critical_timestep(spec, damping=0.7, contacts=False)
    assert crit <= damped
    rng = np.random.default_rng(3)
    runs = {}
    for label, dt in (("critical", crit), ("above", 1.2 * damped)):
        s = build_chain_copy(spec)
        s.vel0[:] = rng.normal(size=s.vel0.shape) * 1e-3
        s.spin0[:] = rng.normal(size=s.spin0.shape) * 1e-3 / float(s.radius[0])
        b = Batch([s], [Control(dt=dt, damping=0.7, max_steps=20_000, record_every=10**6,
                                tdir=perpendicular(s.axis), energy_check=False)], record_capacity=4)
        e0 = b.energies()[0].sum()
        b.run(chunk_steps=20_000)
        runs[label] = (b.reading(0).status, b.energies()[0].sum() / e0)
    assert runs["critical"][0] == "max_steps" and runs["critical"][1] < 1.0  # damped, bounded
    assert 1.2 * damped < undamped
    assert runs["above"][0] == "diverged" or not runs["above"][1] < 1e3


def test_a_stiff_ball_modulus_changes_nothing_in_a_straight_pull():
    """A straight strand's contacts never touch in tension: 1e12 Pa balls give the same step, steps
    and answer as 1.25e7 Pa (the old step counted them: ten times the steps)."""
    soft = scenario(fibre={"length": "5 mm"})
    stiff = scenario(fibre={"length": "5 mm"}, ball={"modulus": "1e12 Pa"})
    plans = [loading.prepare(s)[2] for s in (soft, stiff)]
    assert plans[0].timestep_s == plans[1].timestep_s
    assert plans[0].critical_timestep_from == plans[1].critical_timestep_from == "bonds only"
    a, b = runner.run_batch([soft, stiff])
    assert a.steps == b.steps and a.max_force_N == b.max_force_N and a.elongation_mm == b.elongation_mm
    assert "timestep_rerun" not in a.extra and "timestep_rerun" not in b.extra


def test_the_engine_stops_a_fibre_whose_left_out_contact_touches():
    """Control.uncounted_contacts: two balls pushed together stop with 'uncounted_contact' the step
    their contact overlaps; without it they run on."""
    spec = build_chain(scenario(fibre={"length": "0.5 mm"}))  # two balls, touching
    spec.vel0[1] = -1e-3 * spec.axis
    dt = 0.8 * critical_timestep(spec, contacts=False)
    out = []
    for watch in (True, False):
        s = build_chain_copy(spec)
        b = Batch([s], [Control(dt=dt, damping=0.0, max_steps=50, record_every=10, tdir=perpendicular(s.axis),
                                uncounted_contacts=watch)], record_capacity=16)
        b.run()
        out.append((b.reading(0).status, int(b.steps[0])))
    assert out[0] == ("uncounted_contact", 1)  # step 0 at rest length, step 1 overlapping
    assert out[1] == ("max_steps", 50)


def test_a_left_out_contact_that_touches_reruns_the_test_with_every_contact_counted(monkeypatch):
    """A crossing (B pressed on A: its contact acts from the start) planned as if its contacts could
    not touch: the engine stops it at once and the runner runs it again with every contact
    counted, to the very numbers of the crossing planned right, saying so."""
    scn = scenario(name="crossing", fibre={"length": "1.7 mm"}, ball={"friction": 0.5},
                   test={"kind": "crossing", "crossing_angle_deg": 60, "normal_load": "2e-5 N"})
    right = runner.run(scn)
    assert loading.prepare(scn)[2].critical_timestep_from == "bonds and contacts"
    monkeypatch.setattr(loading.specimen, "step_contacts", lambda spec: False)
    assert loading.prepare(scn)[2].critical_timestep_from == "bonds only"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = runner.run(scn)
    assert again.extra["timestep_rerun"] is True and "timestep_rerun" not in right.extra
    assert any(issubclass(w.category, runner.TimestepRerunWarning) for w in caught)
    assert again.status == right.status == "done"
    assert again.steps == right.steps and again.timestep_s == right.timestep_s
    assert again.extra["friction_coefficient"] == right.extra["friction_coefficient"]


def test_the_step_does_not_depend_on_the_fibres_direction():
    a = build_chain(scenario(fibre={"length": "3 mm", "direction": [1, 0, 0]}))
    b = build_chain(scenario(fibre={"length": "3 mm", "direction": [1, 2, 3]}))
    assert critical_timestep(b, 0.7, False) == pytest.approx(critical_timestep(a, 0.7, False), rel=1e-9)


@pytest.mark.parametrize("make, straight", [
    (lambda: build_chain(scenario()), True),
    (lambda: build_chain(scenario(fibre={"direction": [1, 2, 3]})), True),
    (lambda: build_chain(scenario(fibre={"diameter_profile": ["0.30 mm", "0.38 mm", "0.32 mm"]})), True),
    (lambda: build_chain(crimped()), False),
    (lambda: stretched(build_chain(scenario()), 1.0 - 1e-6), True),
])
def test_a_touching_line_needs_no_neighbour_search(make, straight):
    """``step_contacts``'s short cut (``touching_line``) says what the neighbour search and the overlap
    check say: a straight line of touching balls has no unbonded pair within the broad phase's reach
    and no overlapping bond (so its step counts the bonds only), a compressed one has; a crimped strand
    is no straight line, so it is searched (and found clear: its neighbours touch, no others)."""
    from taichi_fibre.engine.state import SKIN_RADII, UNCOUNTED_OVERLAP, near_pairs
    from taichi_fibre.specimen import touching_line

    spec = make()
    a, b = spec.bonds[:, 0], spec.bonds[:, 1]
    overlapping = (np.linalg.norm(spec.pos[b] - spec.pos[a], axis=1)
                   < (1.0 - UNCOUNTED_OVERLAP) * (spec.radius[a] + spec.radius[b])).any()
    searched = len(near_pairs(spec.pos, spec.radius, spec.bonds, 1.0 + 0.5 * SKIN_RADII)) > 0 or overlapping
    line = touching_line(spec, UNCOUNTED_OVERLAP)
    assert step_contacts(spec) == searched
    assert line == (not searched) if straight else not line and not searched


@pytest.mark.parametrize("chunk, group", [(None, None), (40, None), (None, 100), (60, 150)])
def test_a_batch_of_steps_is_bitwise_each_alone(monkeypatch, chunk, group):
    """``critical_timesteps`` (a batch's set-up: groups of specimens in one pass) gives each specimen
    exactly the step it gets alone, whatever its neighbours, their order, the block size and the group
    size (small ones: groups split, a specimen longer than a block is cut into blocks as it is alone,
    one longer than a group taken alone)."""
    from taichi_fibre import specimen

    if chunk is not None:
        monkeypatch.setattr(specimen, "STIFFNESS_CHUNK", chunk)
    if group is not None:
        monkeypatch.setattr(specimen, "GROUP_PAIRS", group)
    specs = [build_chain(scenario(fibre={"length": f"{length} mm", "diameter": f"{d} mm"}))
             for length, d in ((25, 0.34), (3, 0.2), (8, 0.5))]
    specs += [build_chain(scenario(fibre={"length": "3 mm", "strands": 3}, interface=INTERFACE)),
              build_chain(scenario(fibre={"diameter_profile": ["0.30 mm", "0.38 mm", "0.32 mm"]})),
              build_chain(crimped()), build_chain(scenario(fibre={"length": "2 mm", "direction": [1, 2, 3]})),
              build_chain(scenario(fibre={"length": "2 mm", "diameter": "0.1 mm", "strands": 7, "twist": "20 deg",
                                          "packing": "compact"}, interface=INTERFACE))]
    rng = np.random.default_rng(7)
    for _ in range(3):
        order = rng.permutation(len(specs))
        counted = [bool(c) for c in rng.integers(0, 2, len(order))]
        together = specimen.critical_timesteps([specs[i] for i in order], [0.7] * len(order), counted)
        assert together == [critical_timestep(specs[i], 0.7, c) for i, c in zip(order, counted)]


def test_the_perron_iteration_is_bitwise_on_python_floats_and_numpy(monkeypatch):
    """``_perron_weights`` runs a few specimens' iterations on Python floats and many on NumPy arrays:
    the same weights to the bit (random non-negative S_max, some with a zero row, some nearly block
    diagonal as a strand's, entries from 1e-3 to 1e12), each positive and at most 1 + 1e-12."""
    from taichi_fibre import specimen

    rng = np.random.default_rng(3)
    tops = []
    for trial in range(60):
        top = np.abs(rng.standard_normal((int(rng.integers(1, 5)), 6, 6))) * 10.0 ** rng.uniform(-3, 12, (1, 1, 1))
        if trial % 3 == 0:
            top[:, int(rng.integers(0, 6)), :] = 0.0
        if trial % 5 == 0:
            top[:, :3, 3:] *= 1e-6
        tops.append(top)
    monkeypatch.setattr(specimen, "PERRON_IN_PYTHON", 4)
    in_python = [specimen._perron_weights(t) for t in tops]
    monkeypatch.setattr(specimen, "PERRON_IN_PYTHON", 0)
    for top, w in zip(tops, in_python):
        assert specimen._perron_weights(top).tobytes() == w.tobytes()
        assert (w > 0.0).all() and (w <= 1.0 + 1e-12).all()
