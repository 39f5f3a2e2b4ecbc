"""Twisted yarns (fibre.twist): the helix geometry, the clamped-helix theory, and the simulation against it."""
import math

import numpy as np
import pytest

from conftest import close, scenario
from taichi_fibre import specimen, yarn

D = 1e-4  # 0.1 mm strands


def yarn_scenario(twist, k=7, length="5 mm", interface="none", packing="clear", **sections):
    """A short yarn of 0.1 mm strands. Contacts are made negligible (E_c = 1e-3 Pa: kn 1e-13 of
    the bonds' kn_bar A): the strands are held only at the grips."""
    base = dict(name="yarn", fibre={"length": length, "diameter": "0.1 mm", "strands": k, "twist": twist,
                                    "packing": packing},
                interface=interface, ball={"modulus": "1e-3 Pa", "friction": 0.0},
                bond={"modulus": "1.05e10 Pa", "tensile_strength": "700 MPa", "shear_strength": "700 MPa"},
                test={"kind": "tensile", "stop": "target_stress", "target_stress": "1 MPa"})
    base.update(sections)
    return scenario(**base)


# ---- geometry ----------------------------------------------------------------
@pytest.mark.parametrize("k", [2, 3, 6, 7, 19])
@pytest.mark.parametrize("twist", ["0 turns/m", "150 turns/m", "12 deg", "35 deg"])
def test_helices_neither_overlap_nor_leave_the_grips(k, twist):
    scn = yarn_scenario(twist, k=k, length="3 mm")
    spec = specimen.build_chain(scn)
    lay = yarn.layout(k, D, scn.fibre.twist)
    assert spec.strands == k and len(spec.strand_sizes) == k and sum(spec.strand_sizes) == spec.n_balls
    # nothing overlaps: balls of different strands, or of one strand but not neighbours along it, are >= D apart
    assert yarn.closest_approach(spec) >= D * (1 - 1e-9)
    # every strand's bonds are chords of at least D (touching or a hair apart) and at most D (1 + D / l)
    axial = spec.bond_prop["length0"][: sum(n - 1 for n in spec.strand_sizes)]
    assert axial.min() >= D * (1 - 1e-12) and axial.max() <= D * (1 + 1.01 * D / 3e-3)
    # the grips: the first k balls at x = 0, the last k at the gauge, one per strand
    gauge = (specimen.ball_count(3e-3, D) - 1) * D
    assert np.allclose(spec.pos[:k, 0], 0.0, atol=1e-15) and np.allclose(spec.pos[-k:, 0], gauge, rtol=1e-12)
    radial = np.hypot(spec.pos[:, 1], spec.pos[:, 2])
    assert np.allclose(np.sort(radial[:k]), np.sort(lay.radius), rtol=1e-12, atol=1e-15)
    if twist.endswith("deg"):
        assert close(math.degrees(lay.outer_angle), float(twist.split()[0]), 1e-9)


def test_every_ball_lies_on_its_strands_helix():
    """A ball at axial x of a strand at radius r lies at the angle phase + 2 pi T x (turns per metre T)."""
    scn = yarn_scenario("400 turns/m", k=19, length="3 mm")
    lay, paths = yarn.strand_paths(scn)
    for path, r, phase in zip(paths, lay.radius, lay.phase):
        assert np.allclose(np.hypot(path[:, 1], path[:, 2]), r, rtol=1e-12, atol=1e-15)
        if r > 0:
            angle = np.arctan2(path[:, 2], path[:, 1])
            expected = phase + 2 * math.pi * 400 * path[:, 0]
            assert np.allclose(np.angle(np.exp(1j * (angle - expected))), 0.0, atol=1e-9)


def test_ring_radius_just_clears_its_neighbours():
    """The ring sits where its neighbouring helices are exactly D apart (or on the ring inside),
    and a hair inside that radius they would overlap."""
    for k, twist in ((7, 300.0), (6, 500.0), (19, 200.0), (3, 900.0)):
        lay = yarn.layout(k, D, twist)
        for r, n in zip(lay.ring_radii, lay.counts):
            gap = yarn.helix_distance(r, n, twist)
            assert gap >= D * (1 - 1e-9)
            if gap > D * (1 + 1e-9):  # held out by the ring inside
                continue
            assert yarn.helix_distance(r * (1 - 1e-6), n, twist) < D


@pytest.mark.parametrize("n", [2, 3, 4, 6, 12])
@pytest.mark.parametrize("tan_angle", [0.1, 0.6, 2.0])
def test_helix_distance_is_the_brute_force_least(n, tan_angle):
    """The least distance between two neighbouring helices of a ring, against every pair of
    densely sampled points of one turn of one and three turns of the other."""
    r = 1.3 * D
    twist = tan_angle / (2 * math.pi * r)
    pitch = 1.0 / twist
    z1 = np.linspace(0.0, pitch, 1500)
    z2 = np.linspace(-pitch, 2 * pitch, 4500)

    def helix(z, phase):
        theta = phase + 2 * math.pi * twist * z
        return np.column_stack([r * np.cos(theta), r * np.sin(theta), z])

    a, b = helix(z1, 0.0), helix(z2, 2 * math.pi / n)
    brute = min(np.linalg.norm(a[i:i + 250, None] - b[None], axis=2).min() for i in range(0, len(a), 250))
    found = yarn.helix_distance(r, n, twist)
    assert found <= brute * (1 + 1e-12) and close(found, brute, 1e-5)


def test_helix_angle_is_the_outer_rings():
    t = yarn.twist_for_angle(7, D, math.radians(20))
    r = yarn.layout(7, D, t).ring_radii[-1]
    assert close(math.atan(2 * math.pi * r * t), math.radians(20), 1e-12)
    assert r > D  # a ring of 6 about a core of its own diameter lifts off the core once twisted


def test_interface_bonds_join_balls_across_strands():
    bonded = specimen.build_chain(yarn_scenario("10 deg", interface={"modulus": "2 GPa", "tensile_strength": "40 MPa",
                                                                      "shear_strength": "40 MPa"}))
    free = specimen.build_chain(yarn_scenario("10 deg"))
    n_axial = sum(n - 1 for n in free.strand_sizes)
    assert len(free.bonds) == n_axial and len(bonded.bonds) > n_axial + 6 * 40
    across = bonded.bonds[n_axial:]
    rest = bonded.bond_prop["length0"][n_axial:]
    assert rest.max() <= yarn.INTERFACE_REACH * D * (1 + 1e-12)
    assert np.allclose(bonded.bond_prop["kn_area"][n_axial:] * rest, 2e9 * math.pi * (0.5 * D / 2) ** 2, rtol=1e-12)
    assert len(across) == len({tuple(sorted(p)) for p in across.tolist()})  # each pair once


def test_weakest_links_of_unequal_strands():
    """A 20 deg yarn's ring strands have more balls than its core: each strand's weakest bond is its own."""
    scn = yarn_scenario("20 deg", bond={"modulus": "1.05e10 Pa", "tensile_strength": "700 MPa",
                                        "shear_strength": "700 MPa", "weibull_modulus": 3.0})
    spec = specimen.build_chain(scn)
    assert len(set(spec.strand_sizes)) == 2
    strengths = spec.axial_strengths()
    counts = [n - 1 for n in spec.strand_sizes]
    chunks = np.split(spec.bond_prop["tensile_strength"][: sum(counts)], np.cumsum(counts)[:-1])
    assert np.array_equal(specimen.weakest_links(scn, spec, spec.n_balls // 7), [c.min() for c in chunks])
    assert np.isinf(strengths[0, counts[0]:]).all()


# ---- theory ------------------------------------------------------------------
def test_theory_straight_strands_are_the_parallel_sum():
    th = yarn.theory(yarn_scenario("0 deg"))
    rod = yarn.rod_stiffness(yarn_scenario("0 deg"))
    assert close(th["stiffness_N_per_m"], 7 * rod.axial / th["gauge_m"], 1e-14)
    assert close(th["modulus_Pa"], 1.05e10, 1e-12)  # l = 50 D: the gauge is the length


def test_theory_long_helix_meets_the_uniform_helix():
    """Far from its clamps a long helix deforms into a helix (the closed form of docs/theory/yarns.md):
    the clamped rod's stiffness tends to it as the ends' share falls."""
    rod = yarn.rod_stiffness(yarn_scenario("0 deg"))
    rod = yarn.RodStiffness(rod.axial, rod.shear * 1e6, rod.bending, rod.torsion)  # Kirchhoff: no shear strain
    for degrees in (10, 20, 40):
        a = math.radians(degrees)
        ratios = [yarn.strand_stiffness(rod, D, a, length) / yarn.uniform_helix_stiffness(rod, D, a, length)
                  for length in (0.01, 0.04, 0.16)]
        assert ratios[0] > ratios[1] > ratios[2] > 1.0  # the clamps stiffen it, less in a longer yarn
        assert ratios[2] - 1 < 0.25 * (ratios[0] - 1) < 0.5


def test_theory_helical_spring_limit():
    """A close-coiled spring (helix angle near 90 deg): the closed form tends to the classical
    spring rate G J / (2 pi r^3 N), N turns, and the clamped rod of many turns meets the closed
    form within 2 %."""
    rod = yarn.rod_stiffness(yarn_scenario("0 deg"))
    r = 1e-3
    a = math.radians(89.9)
    gauge = 0.05
    turns = gauge / math.cos(a) * math.sin(a) / (2 * math.pi * r)
    assert close(yarn.uniform_helix_stiffness(rod, r, a, gauge), rod.torsion / (2 * math.pi * r**3 * turns), 1e-3)
    a = math.radians(80)
    assert close(yarn.strand_stiffness(rod, r, a, gauge), yarn.uniform_helix_stiffness(rod, r, a, gauge), 0.02)


def test_static_field_meets_the_clamps():
    """The clamped helix's displacement field: zero at the fixed end, the unit pull at the other,
    no rotation at either; its axial force is the strand's stiffness."""
    rod = yarn.rod_stiffness(yarn_scenario("0 deg"))
    a, gauge = math.radians(12), 5e-3
    s = np.linspace(0.0, gauge / math.cos(a), 7)
    u, theta = yarn.static_field(rod, 1.1 * D, a, gauge, s)
    assert np.allclose(u[0], 0.0) and np.allclose(theta[0], 0.0)
    assert np.allclose(u[-1], [0.0, 0.0, 1.0], atol=1e-5) and np.allclose(theta[-1], 0.0, atol=1e-5 / D)
    phase = s[3] * math.sin(a) / (1.1 * D)
    radial = u[3, 0] * math.cos(phase) + u[3, 1] * math.sin(phase)
    assert close(u[3, 2], 0.5, 1e-4) and radial < -1.0  # halfway: half the pull, drawn in towards the axis


def test_pull_starts_on_the_static_field():
    from taichi_fibre.loading import prepare

    spec, _, _ = prepare(yarn_scenario("10 deg"))
    k = spec.strands
    assert np.allclose(spec.vel0[:k], 0.0) and np.allclose(spec.vel0[-k:], spec.velocity[-k:])
    radial = np.einsum("ij,ij->i", spec.vel0[:, 1:], spec.pos[:, 1:])
    x = spec.pos[:, 0] / spec.pos[-1, 0]
    ring = np.hypot(spec.pos[:, 1], spec.pos[:, 2]) > 0.5 * D
    middle = ring & (x > 1 / 3) & (x < 2 / 3)
    assert (radial[middle] < 0.0).all()  # the ring's middle draws in towards the axis
    core = ~ring
    assert np.allclose(spec.vel0[core, 0], spec.velocity[-1, 0] * x[core], rtol=1e-9, atol=1e-15)  # the core: affine


# ---- the simulation against the theory -----------------------------------------
def run_yarns(twists, **solver):
    from taichi_fibre.runner import run_batch

    scns = [yarn_scenario(t, name=f"yarn-{i}", **({"solver": solver} if solver else {})) for i, t in enumerate(twists)]
    return scns, run_batch(scns)


def test_simulated_yarn_meets_the_clamped_helix_theory():
    """Strands held only at the grips (no interface bonds, contacts negligible): the initial
    modulus of the 7-strand yarn is the theory's within 5 % at 5 and 20 deg, and the parallel
    sum exactly when untwisted (the strands stay straight and never touch)."""
    scns, results = run_yarns(["0 deg", "5 deg", "20 deg"])
    for scn, r in zip(scns, results):
        assert r.status == "done" and r.extra["quasi_static"]
        expected = yarn.theory(scn)["modulus_Pa"]
        assert close(r.modulus_GPa * 1e9, expected, 1e-6 if scn.fibre.twist == 0 else 0.05), (scn.fibre.twist, r.modulus_GPa)


@pytest.mark.slow
def test_simulated_yarn_meets_the_theory_up_to_20_deg():
    """2 to 20 deg within 5 % of the theory, and within 1 % of the same at half the pull speed-up
    (the pacing is converged)."""
    twists = ["2 deg", "5 deg", "10 deg", "15 deg", "20 deg"]
    scns, results = run_yarns(twists)
    _, slower = run_yarns(twists, quasi_static_ratio=30.0)
    for scn, r, s in zip(scns, results, slower):
        assert r.status == "done" and s.status == "done"
        assert close(r.modulus_GPa * 1e9, yarn.theory(scn)["modulus_Pa"], 0.05), (scn.fibre.twist, r.modulus_GPa)
        assert close(r.modulus_GPa, s.modulus_GPa, 0.01), (scn.fibre.twist, r.modulus_GPa, s.modulus_GPa)


# ---- the friction-only yarn: continuous-filament theory ------------------------------
@pytest.mark.parametrize("poisson", [0.0, 0.3, 0.5])
@pytest.mark.parametrize("degrees", [5, 20, 40])
def test_hearle_closed_form_is_the_integral_over_the_section(poisson, degrees):
    """E_yarn / E_fibre = (1 / pi R^2) int cos^2 theta (cos^2 theta - nu sin^2 theta) 2 pi r dr,
    tan theta = (r / R) tan alpha, against quadrature; cos^2 alpha without lateral contraction."""
    from scipy.integrate import quad

    a = math.radians(degrees)

    def integrand(x):
        th = math.atan(x * math.tan(a))
        return math.cos(th) ** 2 * (math.cos(th) ** 2 - poisson * math.sin(th) ** 2) * 2 * x

    assert close(yarn.hearle_modulus_ratio(a, poisson), quad(integrand, 0.0, 1.0, epsabs=1e-14)[0], 1e-10)
    if poisson == 0.0:
        assert close(yarn.hearle_modulus_ratio(a), math.cos(a) ** 2, 1e-12)


def test_filament_ratios_of_a_cored_ring():
    """A 1+6 yarn: the core strained as the yarn, the ring e cos^2 theta: (1 + 6 cos^3 theta) / 7
    over k A, and (1 + 6 cos^3 theta) / (1 + 6 / cos theta) over the yarn's cross-section, both below
    the continuum's cos^2 alpha (the 1+6 yarn has all its ring at the surface angle)."""
    lay = yarn.layout(7, D, yarn.twist_for_angle(7, D, math.radians(20), True), True)
    c = math.cos(math.radians(20))
    r = yarn.filament_ratios(lay)
    assert close(r["code"], (1 + 6 * c**3) / 7, 1e-12) and close(r["hearle"], (1 + 6 * c**3) / (1 + 6 / c), 1e-12)
    assert r["hearle"] < r["code"] < yarn.hearle_modulus_ratio(math.radians(20)) < 1


@pytest.mark.parametrize("k", [3, 6, 7, 19])
@pytest.mark.parametrize("degrees", [0, 12, 25, 30])
def test_compact_rings_lie_on_the_ring_inside_and_no_balls_overlap(k, degrees):
    """packing: compact: each ring at r_(m-1) + D (no core: the untwisted touching radius);
    the helices would cut into each other once twisted, the balls, at one axial station in every
    strand of a ring, do not (up to 30 deg), and the outer ring lies at the asked angle."""
    scn = yarn_scenario(f"{degrees} deg", k=k, length="3 mm", packing="compact")
    lay = yarn.layout(k, D, scn.fibre.twist, True)
    core, counts = yarn.rings(k)
    first = D if core else D / (2 * math.sin(math.pi / counts[0]))
    assert np.allclose(lay.ring_radii, first + D * np.arange(len(counts)), rtol=1e-12)
    spec = specimen.build_chain(scn)
    assert yarn.closest_approach(spec) >= D * (1 - 1e-9)
    assert close(math.degrees(lay.outer_angle), degrees, 1e-9) if degrees else lay.outer_angle == 0.0
    if degrees >= 12 and core:  # laid clear, the same twist would lift the ring off the core
        assert yarn.helix_distance(lay.ring_radii[0], counts[0], scn.fibre.twist) < D * (1 - 1e-3)
        assert yarn.layout(k, D, scn.fibre.twist).ring_radii[0] > D * (1 + 1e-3)


def test_compact_packing_refused_where_balls_overlap():
    with pytest.raises(Exception, match="balls of neighbouring strands would overlap"):
        yarn_scenario("35 deg", packing="compact")


def friction_yarn(twist, name, stop, packing="compact", **ball):
    """The friction-only yarn of scenarios/sweep_twist_friction*.yaml: interface: none, mu = 1, the ball
    modulus the bond's (a strand as stiff across as along: the theory's radii kept)."""
    return yarn_scenario(twist, name=name, packing=packing, ball={"modulus": "1.05e10 Pa", "friction": 1.0, **ball},
                         test={"kind": "tensile", **stop})


@pytest.mark.slow
def test_friction_only_yarn_follows_continuous_filament_theory():
    """Hearle, Grosberg & Backer (1969), strand by strand (``yarn.filament_ratios``): the core
    strained as the yarn, a ring strand at helix angle theta strained e cos^2 theta (radii
    kept, no lateral contraction), so E_yarn = E_fibre sum cos^3 theta_j / k with the yarn stress
    force / (k pi D^2 / 4). Compact packing, contacts as stiff as the bonds, pulled to 50 MPa
    (about 0.5 %): within 5 % at 10 and 20 deg (measured 1.001 and 1.020), exact untwisted.
    Laid clear (packing: clear) the 20 deg ring floats 5 um off the core and slackens by drawing
    in onto it (strand strain falls by dr / r sin^2 theta, 0.6 % for 5 um, more than the pull
    gives it): far below the theory (measured 0.325)."""
    from taichi_fibre.runner import run_batch

    stop = {"stop": "target_stress", "target_stress": "50 MPa"}
    scns = [friction_yarn(t, f"fric-{i}", stop) for i, t in enumerate(["0 deg", "10 deg", "20 deg"])]
    scns.append(friction_yarn("20 deg", "fric-clear", stop, packing="clear"))
    results = run_batch(scns)
    assert all(r.status == "done" and r.extra["quasi_static"] for r in results)
    assert close(results[0].modulus_GPa * 1e9, 1.05e10, 1e-6)
    for scn, r in zip(scns[1:3], results[1:3]):
        expected = yarn.continuous_filament(scn)["modulus_Pa"]
        assert close(r.modulus_GPa * 1e9, expected, 0.05), (scn.fibre.twist, r.modulus_GPa, expected)
        assert r.modulus_GPa < 0.98 * results[0].modulus_GPa  # twist is seen: 0.962 of it at 10 deg in theory
    clear = yarn.continuous_filament(scns[3])["modulus_Pa"]
    assert results[3].modulus_GPa * 1e9 < 0.5 * clear


@pytest.mark.slow
def test_friction_only_yarn_strength_falls_with_twist():
    """Continuous-filament theory: linear strands of one breaking strain, the core (straight,
    strained as the yarn) breaks first, so the strength falls as the modulus, (1/k) sum cos^3
    theta_j of the untwisted yarn's lambda^2 sigma_t. The theory is an upper bound: nothing in
    the yarn is strained more than its core on average, and any local stress breaks it sooner.
    Measured, the first bond to break is a ring strand's at a grip, before the core reaches its
    breaking strain: the grips hold each strand's end square while the helix straightens
    (its angle falls by about sin theta cos theta e) everywhere else, so the ring bends where it
    leaves the grip (the classic jaw break of a yarn test), which the theory, without ends,
    leaves out. Hence the lower tolerance: 10 % below the theory (measured 0.954 at 10 deg and
    0.950 at 20 deg; 0.91 to 0.98 from 5 to 25 deg in the sweep of docs/theory/yarns.md)."""
    from taichi_fibre.runner import run_batch

    stop = {"stop": "load_drop", "load_drop": 0.5}
    scns = [friction_yarn(t, f"fric-{i}", stop) for i, t in enumerate(["0 deg", "10 deg", "20 deg"])]
    results = run_batch(scns)
    assert all(r.status == "done" for r in results)
    assert close(results[0].max_stress_MPa, 700.0, 1e-3)  # untwisted: the straight strands' bond strength
    strengths = [r.max_stress_MPa for r in results]
    assert strengths[0] > strengths[1] > strengths[2]
    for scn, r in zip(scns[1:], results[1:]):
        expected = yarn.continuous_filament(scn)["strength_Pa"] * 1e-6
        assert 0.90 * expected <= r.max_stress_MPa <= 1.01 * expected, (scn.fibre.twist, r.max_stress_MPa, expected)
        sizes = specimen.build_chain(scn).strand_sizes
        ends = np.cumsum([0] + [n - 1 for n in sizes])  # strand j's axial bonds: ends[j] .. ends[j + 1] - 1
        at_grips = {b for j in range(1, len(sizes)) for b in (ends[j], ends[j + 1] - 1)}  # the ring's end bonds
        assert r.failed_bond in at_grips, (scn.fibre.twist, r.failed_bond)


def test_twist_sweep_draws_the_theories():
    """A twist sweep of a yarn without interface bonds draws continuous-filament theory (modulus and
    strength) and the clamped helices (modulus), from the untwisted values up to the last twist,
    and the outer helix angle on a top axis that keeps the bottom's scale beyond the points."""
    from taichi_fibre import plots

    scn = friction_yarn("0 deg", "sweep", {"stop": "target_stress", "target_stress": "50 MPa"})
    last = yarn.twist_for_angle(7, D, math.radians(20), True)
    modulus = yarn.sweep_theory(scn, "modulus_GPa", [0.0, last])
    strength = yarn.sweep_theory(scn, "max_stress_MPa", [0.0, last])
    assert len(modulus) == 2 and len(strength) == 1 and yarn.sweep_theory(scn, "strain_percent", [0.0, last]) == []
    at_last = yarn.continuous_filament(scn.with_overrides({"fibre.twist": last}))
    (_, t, cf), (_, _, grips) = modulus
    assert close(t[-1], last, 1e-12) and close(cf[0], 10.5, 1e-9) and close(cf[-1], at_last["modulus_Pa"] * 1e-9, 1e-9)
    assert close(grips[0], 10.5, 1e-9) and grips[-1] < 0.3 * cf[-1]  # held only at the grips: far softer
    assert close(strength[0][2][0], 700.0, 1e-9) and close(strength[0][2][-1], 700.0 * at_last["ratio"], 1e-9)
    bonded = yarn_scenario("0 deg", interface={"modulus": "2 GPa", "tensile_strength": "40 MPa", "shear_strength": "40 MPa"})
    assert yarn.sweep_theory(bonded, "modulus_GPa", [0.0, last]) == []
    label, t, angle = yarn.angle_scale(scn, [0.0, last])
    assert "helix angle" in label and close(angle[-1], 20.0, 1e-9) and angle[0] == 0.0
    assert np.allclose(plots._along([-50.0, 0.0, 2 * last], t, angle), [-50.0 * angle[1] / t[1], 0.0,
                       20.0 + last * (angle[-1] - angle[-2]) / (t[-1] - t[-2])])
    fig = plots.sweep_figure("fibre.twist", [0.0, last], [10.5, 9.1], "modulus_GPa", "t", theory=modulus,
                             top=(label, t, angle))
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert all(c[0] in labels for c in modulus)
