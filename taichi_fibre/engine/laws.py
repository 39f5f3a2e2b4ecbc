"""Physical laws as small Taichi functions, written once, used by every test.

Notation of Potyondy & Cundall (2004), "A bonded-particle model for rock",
IJRMMS 41:1329-1364 (PFC3D 4.0 parallel bond), and the PFC 4.0 linear
contact model and local damping. See ``shared/design/physics.md``.
"""
import taichi as ti

vec3 = ti.math.vec3


@ti.func
def cos_sin(angle: ti.f64):
    """cos and sin; a Taylor series for the tiny per-step angles (exact to
    rounding below 1e-2 rad), the library functions otherwise."""
    c = 0.0
    s = 0.0
    if ti.abs(angle) < 1e-2:
        a2 = angle * angle
        c = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0 - a2 / 720.0))
        s = angle * (1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 / 5040.0)))
    else:
        c = ti.cos(angle)
        s = ti.sin(angle)
    return c, s


@ti.func
def carry_into_plane(u: vec3, v: vec3, n_old: vec3, n_new: vec3, spin_angle: ti.f64):
    """Rotate two vectors stored in the old bond plane into the new one.

    First the smallest rotation taking ``n_old`` to ``n_new`` (Rodrigues with
    k = n_old x n_new, c = n_old . n_new: w -> c w + k x w + (k . w) k / (1 + c)),
    then the rotation by ``spin_angle`` about ``n_new`` (the pair's mean spin
    about the bond axis times dt). A rigid rotation of the bonded pair thus
    carries the stored shear force and bending moment with it.
    """
    k = n_old.cross(n_new)
    c = n_old.dot(n_new)
    inv = 1.0 / (1.0 + c)
    cs, sn = cos_sin(spin_angle)
    return _in_plane(u, k, c, inv, n_new, cs, sn), _in_plane(v, k, c, inv, n_new, cs, sn)


@ti.func
def _in_plane(w: vec3, k: vec3, c: ti.f64, inv: ti.f64, n: vec3, cs: ti.f64, sn: ti.f64) -> vec3:
    w1 = c * w + k.cross(w) + (k.dot(w) * inv) * k
    w1 = w1 - w1.dot(n) * n  # keep it exactly in the plane
    return w1 * cs + n.cross(w1) * sn


@ti.func
def carry_one_into_plane(u: vec3, n_old: vec3, n_new: vec3, spin_angle: ti.f64) -> vec3:
    """``carry_into_plane`` for a single vector (contact shear force)."""
    c = n_old.dot(n_new)
    cs, sn = cos_sin(spin_angle)
    return _in_plane(u, n_old.cross(n_new), c, 1.0 / (1.0 + c), n_new, cs, sn)


@ti.func
def contact_point(xa: vec3, xb: vec3, ra: ti.f64, rb: ti.f64):
    """Unit normal from A to B, centre distance and the contact point [m]."""
    d = xb - xa
    dist = d.norm()
    n = d * (1.0 / dist)
    xc = xa + n * (ra + 0.5 * (dist - ra - rb))
    return n, dist, xc


@ti.func
def relative_velocity(xc: vec3, xa: vec3, va: vec3, wa: vec3, xb: vec3, vb: vec3, wb: vec3) -> vec3:
    """Velocity of B relative to A at the contact point [m/s] (P&C 2004 Eq. 5)."""
    return (vb + wb.cross(xc - xb)) - (va + wa.cross(xc - xa))


@ti.func
def parallel_bond_forces(n: vec3, dist: ti.f64, dU: vec3, dTheta: vec3,
                         fs: vec3, mb: vec3, mt: ti.f64,
                         kna: ti.f64, ksa: ti.f64, ksj: ti.f64, kni: ti.f64, length0: ti.f64):
    """One increment of the PFC parallel bond (P&C 2004 Eqs. 12-13).

    ``fs`` and ``mb`` must already be carried into the current bond plane.
    Normal force is the drift-free total form kn_bar A (|d| - L0), tension
    positive; shear force, twisting and bending moment are incremental:
      Fs += -ks_bar A dUs,  Mt += -ks_bar J dTn,  Mb += -kn_bar I dTs.
    Returns (Fn, Fs, Mt, Mb), the bond's action on ball B.
    """
    fn = kna * (dist - length0)
    dUs = dU - dU.dot(n) * n
    dTn = dTheta.dot(n)
    dTs = dTheta - dTn * n
    return fn, fs - ksa * dUs, mt - ksj * dTn, mb - kni * dTs


@ti.func
def bond_failure(fn: ti.f64, fs: vec3, mt: ti.f64, mb: vec3, inv_area: ti.f64, r_over_i: ti.f64,
                 r_over_j: ti.f64, sigma_c: ti.f64, tau_c: ti.f64) -> ti.i32:
    """P&C 2004 Eq. 15: maximum tensile and shear stress at the bond periphery.

      sigma_max = Fn/A + |Mb| R/I   (tension positive)
      tau_max   = |Fs|/A + |Mt| R/J
    Returns 0 (intact), 1 (tension) or 2 (shear); the criterion exceeded by
    the larger ratio wins when both are.
    """
    # sigma_max >= sigma_c  <=>  |Mb| R/I >= sigma_c - Fn/A, tested on squares (no sqrt) when it can be
    need_s = sigma_c - fn * inv_area
    need_t = tau_c - ti.abs(mt) * r_over_j
    broke_s = need_s <= 0.0 or mb.norm_sqr() * r_over_i * r_over_i >= need_s * need_s
    broke_t = need_t <= 0.0 or fs.norm_sqr() * inv_area * inv_area >= need_t * need_t
    mode = 0
    if broke_s or broke_t:
        sigma = fn * inv_area + mb.norm() * r_over_i
        tau = fs.norm() * inv_area + ti.abs(mt) * r_over_j
        mode = 1
        if tau * sigma_c > sigma * tau_c:
            mode = 2
    return mode


@ti.func
def linear_contact_forces(n: vec3, overlap: ti.f64, dU: vec3, fs: vec3,
                          kn: ti.f64, ks: ti.f64, mu: ti.f64):
    """PFC 4.0 linear contact: compression only, Coulomb-limited shear.

    Normal force kn * overlap pushes B away from A; ``fs`` (already carried
    into the current plane) grows by -ks dUs and is capped at mu Fn.
    Returns (normal force magnitude, shear force on B).
    """
    fn = kn * overlap
    dUs = dU - dU.dot(n) * n
    fs_new = fs - ks * dUs
    limit = mu * fn
    mag = fs_new.norm()
    if mag > limit:
        fs_new = fs_new * (limit / mag)
    return fn, fs_new


@ti.func
def local_damping(force: vec3, velocity: vec3, alpha: ti.f64) -> vec3:
    """PFC local non-viscous damping, per component: F - alpha |F| sign(v)."""
    return force - alpha * ti.abs(force) * ti.math.sign(velocity)
