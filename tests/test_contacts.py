"""General contacts: the broad phase against brute force, and the contact law between fibres."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import scenario
from taichi_fibre.engine.state import Batch, Control
from taichi_fibre.specimen import Specimen, bond_properties, contact_properties, critical_timestep

SCN = scenario()
D = SCN.fibre.diameter
R = D / 2.0


def balls(pos, radius=None, bonds=(), modulus=None, friction=None, ratio=None, density=None, bond=SCN.bond):
    """A specimen of free balls at ``pos`` with the unretted materials, ``bonds`` (pairs) parallel-bonded."""
    pos = np.asarray(pos, dtype=float)
    n = len(pos)
    radius = np.full(n, R) if radius is None else np.asarray(radius, dtype=float)
    mass = (density or SCN.fibre.density) * 4.0 / 3.0 * math.pi * radius**3
    bonds = np.asarray(bonds, dtype=np.int32).reshape(-1, 2)
    rows = [bond_properties(bond, radius[a], radius[b], float(np.linalg.norm(pos[b] - pos[a]))) for a, b in bonds]
    bond_prop = {k: np.array([r[k] for r in rows], dtype=float) for k in bond_properties(bond, R, R, D)}
    prop = contact_properties(SCN, radius)
    if modulus is not None:
        prop["kn"] = 4.0 * radius * np.broadcast_to(modulus, n)
        prop["ks"] = prop["kn"] / (1.0 if ratio is None else ratio)
    if friction is not None:
        prop["friction"] = np.broadcast_to(np.asarray(friction, dtype=float), n).copy()
    return Specimen(pos=pos, radius=radius, mass=mass, inertia=0.4 * mass * radius**2, bonds=bonds,
                    bond_prop=bond_prop, contact_prop=prop, axis=np.array([1.0, 0.0, 0.0]))


def control(dt, damping=0.0, **kw):
    return Control(dt=dt, damping=damping, max_steps=2**31 - 1, record_every=10**9, tdir=np.array([0.0, 1.0, 0.0]),
                   energy_check=False, **kw)


def line(n, start, direction):
    """n touching balls from ``start`` along ``direction``, and their bonds."""
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    pos = np.asarray(start, dtype=float) + np.outer(np.arange(n) * D, u)
    return pos, [(i, i + 1) for i in range(n - 1)]


# ---- the broad phase -------------------------------------------------------
def brute_force(pos, radius, bonds):
    """Every unbonded pair (i < j) closer than ri + rj."""
    i, j = np.triu_indices(len(pos), 1)
    touch = np.linalg.norm(pos[j] - pos[i], axis=1) < radius[i] + radius[j]
    bonded = {tuple(sorted(b)) for b in np.asarray(bonds).reshape(-1, 2).tolist()}
    return {(a, b) for a, b in zip(i[touch].tolist(), j[touch].tolist()) if (a, b) not in bonded}


def packing(seed, n, box):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, box * D, size=(n, 3))
    radius = R * rng.uniform(0.5, 1.0, size=n)
    chain = [(k, k + 1) for k in range(0, min(n, 8) - 1)]  # a few bonded pairs, which the list leaves out
    return pos, radius, chain


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 60), box=st.floats(1.0, 6.0))
def test_broad_phase_finds_the_touching_pairs_brute_force_finds(seed, n, box):
    """Two packings in one batch, on top of each other, their balls flying about several boxes:
    before every step checked, the pairs the kernel's list makes touch are exactly the brute
    force's over all pairs of the same specimen (none across specimens, none bonded)."""
    specs = []
    for k in range(2):
        pos, radius, chain = packing(seed + k, n, box)
        s = balls(pos, radius, chain, modulus=1e-9)  # contacts too soft to deflect the flight
        s.vel0[:] = np.random.default_rng(seed + 7 + k).normal(scale=1.0, size=(n, 3))
        specs.append(s)
    dt = 1e-3 * D  # a ball moves about a thousandth of a diameter per step
    batch = Batch(specs, [control(dt)] * 2, record_capacity=4)
    for chunk in (1, 37, 400, 1500, 3000):  # up to several boxes of travel
        batch.advance(chunk - 1)
        pos = batch.pos.copy()
        batch.advance(1)  # the list used in this step was checked against ``pos``
        for f, s in enumerate(specs):
            b0 = f * n
            local = batch.contact_list(f)
            assert ((local >= 0) & (local < n)).all()  # never another specimen's ball
            p = pos[b0:b0 + n]
            d = np.linalg.norm(p[local[:, 1]] - p[local[:, 0]], axis=1)
            listed = {tuple(x) for x in local[d < s.radius[local[:, 0]] + s.radius[local[:, 1]]].tolist()}
            assert listed == brute_force(p, s.radius, s.bonds)


def test_contacts_readout_matches_brute_force_after_random_motion():
    pos, radius, chain = packing(3, 50, 3.0)
    s = balls(pos, radius, chain, modulus=1e-9)
    s.vel0[:] = np.random.default_rng(4).normal(scale=1.0, size=(50, 3))
    batch = Batch([s], [control(1e-3 * D)], record_capacity=4)
    batch.advance(2345)
    got = batch.contacts(0)
    assert {tuple(p) for p in got.pairs[~got.bonded].tolist()} == brute_force(batch.pos, s.radius, s.bonds)


def test_a_list_that_outgrows_its_room_grows_and_the_steps_are_the_same():
    """A dense packing needs more than the first room of the lists: the batch grows them and
    relaunches, and the fibre ends on the same step with the same numbers as one that never ran short."""
    from taichi_fibre.engine import state

    pos, radius, _ = packing(5, 40, 1.2)
    s = balls(pos, radius, (), modulus=1e3)
    dt = 0.2 * critical_timestep(s)
    a = Batch([s], [control(dt)], record_capacity=4)
    a.advance(50)
    saved = state.CONTACTS_PER_BALL
    state.CONTACTS_PER_BALL = 40
    try:
        b = Batch([s], [control(dt)], record_capacity=4)
    finally:
        state.CONTACTS_PER_BALL = saved
    b.advance(50)
    assert len(a.contact_list(0)) > 2 * 40 and a.steps[0] == b.steps[0] == 50
    np.testing.assert_array_equal(a.pos, b.pos)


# ---- the contact law between fibres ------------------------------------------
@pytest.mark.parametrize("angle_deg", [60.0, 90.0, 135.0])
@pytest.mark.parametrize("overlap", [1e-4, 1e-2])
def test_two_crossing_fibres_press_with_kn_times_overlap(angle_deg, overlap):
    """Fibre B crosses fibre A at an angle, their middle balls overlapping by ``overlap`` D; both
    held. The one contact pushes B off A with kn x overlap, kn the two balls' in series (A's
    balls twice as stiff as B's)."""
    a = math.radians(angle_deg)
    pa, ba = line(9, [-4 * D, 0, 0], [1, 0, 0])
    h = D * (1.0 - overlap)
    pb, bb = line(9, -4 * D * np.array([math.cos(a), math.sin(a), 0.0]) + [0, 0, h], [math.cos(a), math.sin(a), 0])
    modulus = np.r_[np.full(9, 2.0 * SCN.ball.modulus), np.full(9, SCN.ball.modulus)]
    s = balls(np.r_[pa, pb], bonds=ba + [(i + 9, j + 9) for i, j in bb], modulus=modulus)
    s.clamp(slice(None))
    batch = Batch([s], [control(1e-9)], record_capacity=4)
    batch.advance(1)
    ka, kb = 4 * R * 2 * SCN.ball.modulus, 4 * R * SCN.ball.modulus
    kn = ka * kb / (ka + kb)
    touching = batch.contacts(0)
    free = ~touching.bonded
    assert touching.pairs[free].tolist() == [[4, 13]]
    np.testing.assert_allclose(touching.normal_force[free], kn * overlap * D, rtol=1e-9)
    np.testing.assert_allclose(batch.force[9:].sum(axis=0), [0, 0, kn * overlap * D], rtol=1e-9,
                               atol=1e-12 * kn * overlap * D)
    assert batch.records(0)["contacts"][-1] == len(touching.pairs)  # bonded pairs a hair closer than D too


def slide(normal_load, pull, mu, steps):
    """A three-ball fibre B across a held row A, its middle ball on A's middle ball, pressed by
    ``normal_load`` and pulled along A by ``pull`` (both on B's middle ball), undamped, its balls
    kept from spinning; B starts at
    rest where ``normal_load`` alone holds it. Returns B's momentum along A per record and the times."""
    pa, ba = line(7, [-3 * D, 0, 0], [1, 0, 0])
    k_pair = 0.5 * 4 * R * SCN.ball.modulus
    h = D - normal_load / k_pair  # at rest under the normal load alone
    pb, bb = line(3, [0, -D, h], [0, 1, 0])
    s = balls(np.r_[pa, pb], bonds=ba + [(i + 7, j + 7) for i, j in bb], friction=mu)
    s.clamp(slice(0, 7))
    s.fix_rotation[7:] = True  # held from rolling (pulled at its centre, B would roll like a log)
    s.force[8] = [pull, 0.0, -normal_load]
    dt = 0.1 * critical_timestep(s)
    batch = Batch([s], [control(dt)], record_capacity=4)
    mass = s.mass[7:]
    p, t = [], []
    for _ in range(steps // 100):
        batch.advance(100)
        p.append(float((mass * batch.vel[7:, 0]).sum()))
        t.append(batch.steps[0] * dt)
    return np.array(p), np.array(t), batch


@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_a_fibre_sliding_on_another_resists_with_mu_n(mu):
    """Pulled harder than mu N, B slides: the momentum balance of B (dP/dt = pull - friction)
    gives a friction force of mu N, and the contact's stored shear force is mu N once sliding."""
    n_load = 1e-4 * 0.5 * 4 * R * SCN.ball.modulus * D  # an overlap of 1e-4 D
    pull = 2.0 * mu * n_load
    p, t, batch = slide(n_load, pull, mu, steps=6000)
    half = len(p) // 2  # well after slip began (at a shear travel of mu N / ks, about mu 1e-4 D)
    friction = pull - np.polyfit(t[half:], p[half:], 1)[0]
    assert abs(friction - mu * n_load) < 0.01 * mu * n_load
    touching = batch.contacts(0)
    free = ~touching.bonded
    shear = np.linalg.norm(touching.shear_force[free], axis=1)
    np.testing.assert_allclose(shear, mu * touching.normal_force[free], rtol=1e-4)  # (the normal force: at the positions now)
    assert batch.vel[8, 0] > 0.0  # it slides along the pull


def test_a_fibre_pulled_below_mu_n_sticks():
    mu = 0.5
    n_load = 1e-4 * 0.5 * 4 * R * SCN.ball.modulus * D
    p, t, batch = slide(n_load, 0.5 * mu * n_load, mu, steps=6000)
    # sticking: B only oscillates on the shear spring, its momentum bounded, no drift
    assert abs(batch.pos[8, 0]) < mu * 1e-4 * D


def test_no_energy_is_created_in_an_undamped_elastic_impact_of_two_fibres():
    """Two free bonded fibres meet crosswise, frictionless and undamped: kinetic plus elastic
    energy (bonds and contacts) at the end is the kinetic energy at the start, within 1 %."""
    pa, ba = line(5, [-2 * D, 0, 0], [1, 0, 0])
    pb, bb = line(5, [0, -2 * D, 1.4 * D], [0, 1, 0])  # crosswise, middle ball over middle ball
    s = balls(np.r_[pa, pb], bonds=ba + [(i + 5, j + 5) for i, j in bb], friction=0.0)
    for name in ("tensile_strength", "shear_strength"):
        s.bond_prop[name][:] = np.inf
    v = 0.05
    s.vel0[5:] = [0.0, 0.0, -v]
    dt = 0.1 * critical_timestep(s)
    batch = Batch([s], [control(dt)], record_capacity=4)
    e0 = batch.energies()[0].sum()
    steps = int(2.0 * 0.8 * D / (v * dt))  # there and back
    batch.advance(steps)
    e1 = batch.energies()[0]
    assert batch.vel[:5, 2].mean() < -0.5 * v  # B's momentum went into A: they met
    assert abs(e1.sum() - e0) < 0.01 * e0


# ---- the crossing kind -----------------------------------------------------------
def crossing(**test):
    return scenario(fibre={"length": "3 mm"}, ball={"friction": test.pop("mu", 0.5)},
                    test={"kind": "crossing", "crossing_angle_deg": 60.0, "normal_load": "2e-5 N", **test})


@pytest.mark.parametrize("angle", [30.0, 90.0])
def test_crossing_fibres_press_with_the_load_and_slide_at_mu_n(angle):
    """Pressed by N, B's contact on A carries N with an overlap N / kn; pulled past mu N, B slides
    along A and the contact's friction is mu N."""
    from taichi_fibre.runner import run_batch

    scn = crossing(crossing_angle_deg=angle)
    [result] = run_batch([scn])
    x = result.extra
    assert result.status == "done", result.status
    assert x["crossing_contacts"] == 1
    assert abs(x["normal_force_N"] - x["theory_normal_force_N"]) < 0.01 * x["theory_normal_force_N"]
    kn = 0.5 * 4.0 * (scn.fibre.diameter / 2.0) * scn.ball.modulus  # two equal balls' 4 R E_c in series
    overlap_mm = 2e-5 / kn * 1e3
    assert abs(x["theory_overlap_mm"] - overlap_mm) < 1e-12 * overlap_mm
    assert abs(x["overlap_mm"] - overlap_mm) < 0.01 * overlap_mm
    # the stored shear over the normal force: mu once it slips (the force balance of sliding is
    # test_a_fibre_sliding_on_another_resists_with_mu_n's)
    assert abs(x["friction_coefficient"] - 0.5) < 0.01 * 0.5
    assert x["friction_force_N"] > 0.0 and result.curve.contacts[-1] >= 1


@pytest.mark.parametrize("test, field, words", [
    ({"crossing_angle_deg": 5.0}, "test", "crossing_angle_deg must be from 10 to 170 degrees"),
    ({"crossing_angle_deg": 200.0}, "test", "crossing_angle_deg must be from 10 to 170 degrees"),
    ({"crossing_angle_deg": None}, "test", "needs test.crossing_angle_deg"),
    ({"normal_load": "-1e-5 N"}, "test", "positive test.normal_load"),
    ({"normal_load": "1 N"}, "test.normal_load", "a linear contact is for overlaps"),
    ({"slide_distance": "1e-3 mm"}, "test.slide_distance", "B would ride down A's middle ball"),
])
def test_crossing_refuses_bad_input_in_one_line(tmp_path, test, field, words):
    from conftest import UNRETTED, refused_in_one_line

    raw = {**UNRETTED, "fibre": {**UNRETTED["fibre"], "length": "3 mm"},
           "test": {"kind": "crossing", "crossing_angle_deg": 60.0, "normal_load": "2e-5 N"}}
    raw["test"].update(test)
    raw["test"] = {k: v for k, v in raw["test"].items() if v is not None}
    refused_in_one_line(tmp_path, raw, field, words)


def test_crossing_fields_belong_to_crossing_tests():
    from taichi_fibre.errors import ScenarioError

    with pytest.raises(ScenarioError, match="crossing_angle_deg belongs to crossing tests"):
        scenario(test={"crossing_angle_deg": 60.0})


# ---- the capstan -----------------------------------------------------------------
def capstan(theta, mu, hold=1e-3, speed=2e-4, slide=1e-6, drum_radii=50, bond_radius=0.3):
    """A fibre of balls wrapped through ``theta`` over a fixed fibre of balls ``drum_radii`` times as
    thick (around the equator of its middle ball, the fibre's bonds stress-free in the wrapped shape,
    of radius ``bond_radius`` R: a flexible fibre, as the capstan law's rope),
    held at one end by a constant tension ``hold`` [N] along its tangent and pulled at the other
    at ``speed`` [m/s] along its tangent until that end has moved ``slide`` [m]. Returns the pull
    [N] per record (the force the pulled ball needs, along its tangent) and the held end's travel."""
    rc = drum_radii * R
    rho = rc + R  # the wrapped fibre's centre line, touching the drum
    n = int(round(theta / (2 * math.asin(D / (2 * rho))))) + 1
    phi = math.pi / 2 + theta / 2 - np.arange(n) * theta / (n - 1)
    rope = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), np.zeros(n)])
    drum = np.array([[0.0, 0.0, -2 * rc], [0.0, 0.0, 0.0], [0.0, 0.0, 2 * rc]])
    radius = np.r_[np.full(3, rc), np.full(n, R)]
    s = balls(np.r_[drum, rope], radius, [(3 + i, 4 + i) for i in range(n - 1)], friction=mu,
              bond=scenario(bond={"radius_multiplier": bond_radius}).bond)
    s.clamp(slice(0, 3))  # the fixed fibre
    t_hold = np.array([-math.sin(phi[0]), math.cos(phi[0]), 0.0])  # away from the wrap at each end
    t_pull = np.array([math.sin(phi[-1]), -math.cos(phi[-1]), 0.0])
    s.force[3] = hold * t_hold
    s.fix_translation[-1] = True
    s.velocity[-1] = speed * t_pull
    s.axis = t_pull  # the grip reading: the pull along the pulled end's tangent
    dt = 0.8 * critical_timestep(s)
    steps = int(slide / speed / dt)
    ctrl = Control(dt=dt, damping=0.7, max_steps=steps, record_every=max(1, steps // 200),
                   tdir=np.array([0.0, 0.0, 1.0]), energy_check=False)
    batch = Batch([s], [ctrl], record_capacity=260)
    x0 = batch.pos[3].copy()
    batch.run()
    held_travel = float(np.linalg.norm(batch.pos[3] - x0))
    return batch.records(0)["force"], held_travel, batch


@pytest.mark.parametrize("theta", [math.pi / 4, math.pi / 2, math.pi])
@pytest.mark.parametrize("mu", [0.2, 0.5])
def test_capstan_a_fibre_pulled_over_a_fixed_fibre_follows_exp_mu_theta(theta, mu):
    """Once the wrapped fibre slides, pull / hold = exp(mu theta) within 5 % (Euler-Eytelwein; the
    discrete wrap over one contact per ball differs from it by under 0.1 % here, the friction
    acting at the drum's radius Rc, not the fibre's centre line Rc + R, by 1 - Rc / (Rc + R) = 2 %
    of the exponent)."""
    hold = 1e-3
    pull, held_travel, batch = capstan(theta, mu, hold=hold)
    sliding = pull[int(0.8 * len(pull)):]
    ratio = float(np.mean(sliding)) / hold
    assert abs(ratio - math.exp(mu * theta)) < 0.05 * math.exp(mu * theta), (ratio, math.exp(mu * theta))
    assert np.ptp(sliding) < 0.02 * np.mean(sliding)  # steady sliding, not a transient
    # the held end slid too, ten times as far as a contact's shear spring stretches before it slips
    # (mu N / ks, N at most the pull times the wrap angle per ball, D / Rc)
    assert held_travel > 10 * mu * pull.max() * (D / (50 * R)) / (4 * R * SCN.ball.modulus)
    touching = batch.contacts(0)
    assert (~touching.bonded).sum() >= len(batch.pos) - 4  # the wrap on the drum (the pulled ball: on its tangent)


def test_a_checkpoint_of_a_batch_whose_lists_grew_restores_into_a_fresh_batch():
    pos, radius, _ = packing(6, 40, 1.2)
    s = balls(pos, radius, (), modulus=1e3)
    dt = 0.2 * critical_timestep(s)
    a = Batch([s], [control(dt)], record_capacity=4)
    a.advance(30)
    saved = {k: v.copy() for k, v in a.state().items()}
    b = Batch([s], [control(dt)], record_capacity=4)
    assert len(b.con_balls) < len(saved["con_balls"])  # a fresh batch has the first room only
    b.restore(saved)
    a.advance(40)
    b.advance(40)
    np.testing.assert_array_equal(a.pos, b.pos)
    assert sorted(map(tuple, a.contact_list(0).tolist())) == sorted(map(tuple, b.contact_list(0).tolist()))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 120), spread=st.floats(0.5, 20.0), reach=st.floats(0.1, 3.0))
def test_the_set_up_neighbour_search_finds_every_close_pair(seed, n, spread, reach):
    """engine.state.pairs_within (the plan's neighbour search, NumPy only) against all pairs."""
    from taichi_fibre.engine.state import pairs_within

    pos = np.random.default_rng(seed).uniform(-spread, spread, size=(n, 3))
    found = {tuple(p) for p in pairs_within(pos, reach).tolist()}
    brute = {(i, j) for i in range(n) for j in range(i + 1, n) if np.sum((pos[j] - pos[i]) ** 2) < reach * reach}
    assert found == brute

