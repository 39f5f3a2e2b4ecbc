"""The parallel bond, contact and integrator on tiny hand-built specimens."""
import math

import numpy as np
import pytest
import taichi as ti

from conftest import close, scenario
from taichi_fibre.engine import laws
from taichi_fibre.engine.state import Batch, Control
from taichi_fibre.specimen import build_chain, critical_timestep, perpendicular


def free_batch(scn, max_steps, stop_on_break=False, damping=0.0, safety=0.8):
    spec = build_chain(scn)
    dt = safety * critical_timestep(spec)
    ctrl = Control(dt=dt, damping=damping, stop_on_break=stop_on_break, max_steps=max_steps, record_every=10**9,
                   tdir=perpendicular(spec.axis))
    return spec, ctrl


def make(spec, ctrl):
    return Batch([spec], [ctrl], record_capacity=4)


def test_one_bond_force_is_kn_A_dL():
    scn = scenario(fibre={"length": "0.5 mm"})  # two balls
    spec, ctrl = free_batch(scn, max_steps=0)
    assert spec.n_balls == 2
    dl = 1e-6
    spec.pos[1] += dl * spec.axis
    b = make(spec, ctrl)
    b.advance(1)
    k = scn.bond.modulus / scn.fibre.diameter * math.pi * (scn.fibre.diameter / 2) ** 2
    assert close(b.bonds(0).normal_force[0], k * dl, rtol=1e-9)
    np.testing.assert_allclose(b.force[1], -k * dl * spec.axis, rtol=1e-9)
    np.testing.assert_allclose(b.force[0], k * dl * spec.axis, rtol=1e-9)


def random_motion(seed, n_steps=300, friction=1.0, safety=0.8):
    """A free chain (no supports, no damping) with random velocities and spins."""
    scn = scenario(fibre={"length": "3 mm"}, ball={"friction": friction})
    spec, ctrl = free_batch(scn, max_steps=n_steps, safety=safety)
    rng = np.random.default_rng(seed)
    spec.vel0[:] = rng.normal(scale=0.05, size=spec.vel0.shape)
    b = make(spec, ctrl)
    b.spin[:] = rng.normal(scale=200.0, size=b.spin.shape)
    return b


def test_internal_forces_and_moments_sum_to_zero():
    b = random_motion(1)
    b.advance(10**6)
    f_sum = b.force.sum(axis=0)
    m_sum = (b.moment + np.cross(b.pos, b.force)).sum(axis=0)
    f_scale = np.abs(b.force).max()
    assert np.abs(f_sum).max() <= 1e-10 * f_scale
    assert np.abs(m_sum).max() <= 1e-10 * f_scale * 3e-3


def test_undamped_motion_conserves_energy():
    # friction 0: Coulomb slip would dissipate; a short step: the leapfrog
    # kinetic energy at half steps is then close to the true one
    b = random_motion(2, n_steps=40000, friction=0.0, safety=0.1)
    e0 = b.energies().sum()
    b.advance(10**6)
    e1 = b.energies()[0]
    assert e1[1] > 0.05 * e0  # energy really went into the bonds
    assert close(e1.sum(), e0, rtol=0.01)


def test_free_chain_momentum_is_conserved():
    b = random_motion(3)
    mass = b.balls(0).mass[:, None]
    p0 = (mass * b.vel).sum(axis=0)
    b.advance(10**6)
    p1 = (mass * b.vel).sum(axis=0)
    np.testing.assert_allclose(p1, p0, atol=1e-12 * np.abs(b.vel).max() * mass.sum())


def test_unbonded_balls_that_meet_bounce_elastically():
    """Balls 0 and 2 of a three-ball chain, bonds broken, meet head-on at v/2 each.

    Ball 1 is out of the way, so the pair (0, 2) is the only contact that can
    touch; it is checked only when the balls may have closed the last gap seen,
    so a late check would let them pass through each other. Equal masses on a
    linear frictionless spring swap velocities.
    """
    scn = scenario(fibre={"length": "0.7 mm"}, ball={"friction": 0.0})
    spec, ctrl = free_batch(scn, max_steps=10**6)
    assert spec.n_balls == 3
    spec.bonds = spec.bonds[:0]  # no bonds: three free balls
    spec.bond_prop = {k: v[:0] for k, v in spec.bond_prop.items()}
    d = scn.fibre.diameter
    spec.pos[:] = [[0.0, 0.0, 0.0], [0.0, 5.0 * d, 0.0], [1.5 * d, 0.0, 0.0]]
    v = 0.5
    spec.vel0[:] = [[v / 2, 0.0, 0.0], [0.0, 0.0, 0.0], [-v / 2, 0.0, 0.0]]
    b = make(spec, ctrl)
    b.advance(int(1.5 * d / (v * ctrl.dt)))  # they meet after 0.5 d / v; the bounce is much shorter
    assert b.pos[2, 0] - b.pos[0, 0] > d  # apart again, on their own sides
    np.testing.assert_allclose(b.vel[0], [-v / 2, 0, 0], atol=1e-3 * v)
    np.testing.assert_allclose(b.vel[2], [v / 2, 0, 0], atol=1e-3 * v)


def two_balls(velocity, strength="358 MPa", shear="358 MPa", steps=100000):
    scn = scenario(fibre={"length": "0.5 mm"}, bond={"tensile_strength": strength, "shear_strength": shear})
    spec, ctrl = free_batch(scn, max_steps=steps, stop_on_break=True)
    spec.clamp(slice(None))
    spec.velocity[1] = velocity
    return scn, make(spec, ctrl)


def test_bond_breaks_in_shear_when_sheared():
    scn, b = two_balls(np.array([0.0, 0.5, 0.0]))
    x0 = b.pos.copy()
    b.run()
    assert b.reading(0).status == "done"
    assert b.reading(0).failure_mode == "shear"
    # pure shear with spins held: tau = ks_bar * delta reaches tau_c
    delta = b.pos[1, 1] - x0[1, 1]
    ks_bar = scn.bond.modulus / scn.fibre.diameter
    assert close(ks_bar * delta, scn.bond.shear_strength, rtol=0.01)


def test_nothing_breaks_in_compression():
    scn, b = two_balls(np.array([-0.5, 0.0, 0.0]), strength="1 MPa", steps=3000)
    x0 = b.pos.copy()
    b.run()
    squeeze = x0[1, 0] - b.pos[1, 0]
    assert squeeze > 0.05 * scn.fibre.diameter
    assert b.reading(0).broken_bonds == 0
    assert b.bonds(0).normal_force[0] < 0  # the bond is in compression
    assert b.reading(0).status == "max_steps"


def transverse_stiffness(spec, d):
    """The chain's stiffness in one plane, (deflection, rotation) per ball, assembled by hand: a
    shear spring at the contact point (lever d / 2 on each ball) and a bending spring per bond."""
    n = spec.n_balls
    bp = {k: v[0] for k, v in spec.bond_prop.items()}
    k = np.zeros((2 * n, 2 * n))
    for a in range(n - 1):
        g = np.zeros(2 * n)
        g[[2 * a, 2 * a + 1, 2 * a + 2, 2 * a + 3]] = [-1, -d / 2, 1, -d / 2]
        h = np.zeros(2 * n)
        h[[2 * a + 1, 2 * a + 3]] = [-1, 1]
        k += bp["ks_area"] * np.outer(g, g) + bp["kn_inertia"] * np.outer(h, h)
    return k, np.tile([spec.mass[0], spec.inertia[0]], n)


def axial_stiffness(spec):
    n = spec.n_balls
    k = np.zeros((n, n))
    for a in range(n - 1):
        g = np.zeros(n)
        g[[a, a + 1]] = [-1, 1]
        k += spec.bond_prop["kn_area"][0] * np.outer(g, g)
    return k, spec.mass


@pytest.mark.parametrize("ratio", [1.0, 2.5])
def test_critical_step_is_below_the_damped_stability_limit_and_close_to_it(ratio):
    """dt_crit <= 2 / (omega_max sqrt(1 + alpha)) for the coupled bending-shear modes and the axial
    ones, and at least 0.9 of it.

    omega_max from the eigenvalues of the chain's stiffness assembled by hand (shear spring at the
    contact point plus bending spring; axial springs); local damping can raise the effective
    stiffness by (1 + alpha). (The step of PFC's rule, min sqrt(m / k_sum), was 0.63-0.70 of it.)
    """
    scn = scenario(fibre={"length": "5 mm"}, bond={"stiffness_ratio": ratio})
    spec = build_chain(scn)
    omega = max(math.sqrt(np.linalg.eigvalsh(k / np.sqrt(np.outer(m, m))).max())
                for k, m in (transverse_stiffness(spec, scn.fibre.diameter), axial_stiffness(spec)))
    limit = 2.0 / (omega * math.sqrt(1.0 + scn.solver.damping))
    dt = critical_timestep(spec, scn.solver.damping, contacts=False)
    assert 0.9 * limit <= dt <= limit
    assert scn.solver.timestep_safety * dt < limit
    # counting the contacts (1.25e7 Pa balls, far softer than the bonds) changes little; the default
    # damping is the worst
    assert 0.99 * dt <= critical_timestep(spec, scn.solver.damping, contacts=True) <= dt
    assert critical_timestep(spec, contacts=False) == pytest.approx(dt * math.sqrt(1.7 / 2.0), rel=1e-12)


@ti.kernel
def _rigid_rotation(fs0: ti.math.vec3, mb0: ti.math.vec3, omega: ti.math.vec3, steps: ti.i32,
                    dt: ti.f64, out: ti.types.ndarray(dtype=ti.math.vec3, ndim=1)):
    """Two bonded balls in exact rigid rotation; the stored bond history must rotate with them."""
    for _ in range(1):
        xa0 = ti.math.vec3(0.0, 0.0, 0.0)
        xb0 = ti.math.vec3(1e-3, 0.0, 0.0)
        n_old = ti.math.vec3(1.0, 0.0, 0.0)
        fs = ti.math.vec3(fs0[0], fs0[1], fs0[2])
        mb = ti.math.vec3(mb0[0], mb0[1], mb0[2])
        for s in range(steps):
            t = (s + 1) * dt
            ang = omega.norm() * t
            ax = omega.normalized()
            xb = xb0 * ti.cos(ang) + ax.cross(xb0) * ti.sin(ang) + ax * ax.dot(xb0) * (1 - ti.cos(ang))
            xa = xa0
            n, dist, xc = laws.contact_point(xa, xb, 0.5e-3, 0.5e-3)
            du = laws.relative_velocity(xc, xa, omega.cross(xa), omega, xb, omega.cross(xb), omega) * dt
            twist = omega.dot(n) * dt
            fs, mb = laws.carry_into_plane(fs, mb, n_old, n, twist)
            fn_new, fs_new, mt_new, mb_new = laws.parallel_bond_forces(
                n, dist, du, ti.math.vec3(0.0), fs, mb, 0.0, 1.0, 1.0, 1.0, 1.0, 1e-3)
            fs = fs_new
            mb = mb_new
            n_old = n
        out[0] = fs
        out[1] = mb


@pytest.mark.parametrize("omega", [[0.0, 0.0, 1.0], [0.3, -0.5, 0.8], [1.0, 0.0, 0.0]])
def test_rigidly_rotated_bond_keeps_its_forces(omega, jit_runtime):
    omega = np.array(omega) / np.linalg.norm(omega) * 100.0  # rad/s
    steps, dt = 20000, math.pi / 2 / 100.0 / 20000  # a quarter turn
    fs0, mb0 = np.array([0.0, 2.0, 1.0]), np.array([0.0, -1.0, 3.0])
    out = np.zeros((2, 3))
    _rigid_rotation(ti.math.vec3(*fs0), ti.math.vec3(*mb0), ti.math.vec3(*omega), steps, dt, out)
    ax = omega / np.linalg.norm(omega)
    ang = math.pi / 2
    rot = lambda v: v * math.cos(ang) + np.cross(ax, v) * math.sin(ang) + ax * ax.dot(v) * (1 - math.cos(ang))  # noqa: E731
    np.testing.assert_allclose(out[0], rot(fs0), atol=1e-6 * np.linalg.norm(fs0))
    np.testing.assert_allclose(out[1], rot(mb0), atol=1e-6 * np.linalg.norm(mb0))
