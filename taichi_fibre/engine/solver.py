"""Kernels: advance a batch of fibres many steps per launch.

Parallel over fibres: each fibre is advanced by one thread through all its
steps, balls, bonds and contacts, so a fibre's numbers are bitwise the same
alone or inside a batch and no atomics are needed. Every array is a NumPy
array passed as a Taichi ndarray, so the kernels compile once per process
(and come from Taichi's offline cache after the first run).
"""
import taichi as ti

from . import laws
from .layout import *  # noqa: F403  (column names only)

vec3 = ti.math.vec3
I32_1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
I32_2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
F64_2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
F64_3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
V3_1 = ti.types.ndarray(dtype=vec3, ndim=1)
V3_2 = ti.types.ndarray(dtype=vec3, ndim=2)


@ti.func
def _finite(x: ti.f64) -> ti.i32:
    return ti.i32(ti.abs(x) < 1e300)  # False for NaN and infinities


@ti.func
def _contact(con_table: ti.template(), ct: ti.i32, shear: vec3, n_old: vec3, n: vec3, overlap: ti.f64, dU: vec3,
             twist_angle: ti.f64):
    """The linear contact of type ``ct`` on B: normal force and shear force, the stored shear
    carried from the last normal ``n_old`` into the current plane first."""
    fs = shear
    if fs.norm_sqr() > 0.0:  # a contact just made has no history to carry
        fs = laws.carry_one_into_plane(shear, n_old, n, twist_angle)
    return laws.linear_contact_forces(n, overlap, dU, fs, con_table[ct, CP_KN], con_table[ct, CP_KS],
                                      con_table[ct, CP_MU])


@ti.func
def _bond_forces(f: ti.i32, step: ti.i32, ext: ti.f64, dt: ti.f64, pos: ti.template(), vel: ti.template(),
                 spin: ti.template(), force: ti.template(), moment: ti.template(), ball_table: ti.template(),
                 ball_type: ti.template(), bond_balls: ti.template(), bond_table: ti.template(),
                 bond_type: ti.template(), bond_strength: ti.template(), bond_vec: ti.template(),
                 bond_scal: ti.template(), bond_broken: ti.template(), bond_contact: ti.template(),
                 bond_cshear: ti.template(), con_table: ti.template(), fi: ti.template(), ff: ti.template()):
    """The parallel bonds of fibre ``f``, and the contact of each bonded pair: forces and moments
    on the balls, bond history, and the bonds that reach their strength. Returns how many bonded
    pairs touch."""
    # Along a strand ball B of one bond is ball A of the next: its state
    # is kept from the last bond and its force and moment summed here,
    # written once when the next bond moves on (``held``).
    held = -1
    n_touching = 0  # the bonded pairs touching
    x_h, v_h, w_h, f_h, m_h = vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0)
    r_h = 0.0
    for b in range(fi[f, FI_BOND0], fi[f, FI_BOND0] + fi[f, FI_NBOND]):
        intact = bond_broken[b] == MODE_NONE
        ct = bond_contact[b]
        if intact or ct >= 0:
            ia = bond_balls[b, 0]
            ib = bond_balls[b, 1]
            xa, va, wa, ra = x_h, v_h, w_h, r_h
            if ia != held:
                xa, va, wa = pos[ia], vel[ia], spin[ia]
                ra = ball_table[ball_type[ia], BP_RADIUS]
            xb = pos[ib]
            touching = 0
            if ct >= 0:
                d2 = (xb - xa).norm_sqr()
                if d2 < con_table[ct, CP_REACH2]:
                    touching = 1
                    if d2 < con_table[ct, CP_REACH2] * ff[f, FF_UNCOUNTED]:
                        fi[f, FI_STATUS] = UNCOUNTED  # a contact the time step left out
                elif bond_cshear[b].norm_sqr() > 0.0:
                    bond_cshear[b] = vec3(0.0)  # apart: the next touch starts without history
            if intact or touching == 1:
                vb, wb = vel[ib], spin[ib]
                rb = ball_table[ball_type[ib], BP_RADIUS]
                n, dist, xc = laws.contact_point(xa, xb, ra, rb)
                dU = laws.relative_velocity(xc, xa, va, wa, xb, vb, wb) * dt
                twist_angle = 0.5 * (wa + wb).dot(n) * dt
                n_old = bond_vec[b, BV_NORMAL]
                f_b = vec3(0.0)  # the pair's force and couple on B
                m_b = vec3(0.0)
                if intact:
                    t = bond_type[b]
                    fs, mb = laws.carry_into_plane(bond_vec[b, BV_SHEAR], bond_vec[b, BV_BENDING], n_old, n,
                                                   twist_angle)
                    fn, fs, mt, mb = laws.parallel_bond_forces(
                        n, dist, dU, (wb - wa) * dt, fs, mb, bond_scal[b, BS_TWIST],
                        bond_table[t, BD_KNA], bond_table[t, BD_KSA], bond_table[t, BD_KSJ],
                        bond_table[t, BD_KNI], bond_table[t, BD_LENGTH0])
                    mode = laws.bond_failure(
                        fn, fs, mt, mb, bond_table[t, BD_INV_AREA], bond_table[t, BD_R_OVER_I],
                        bond_table[t, BD_R_OVER_J], bond_strength[b, SG_TENSION], bond_strength[b, SG_SHEAR])
                    if mode != MODE_NONE:
                        # A bond that reaches its strength carries this step's
                        # force and nothing from the next step on.
                        bond_broken[b] = mode
                        if fi[f, FI_N_BROKEN] == 0:
                            fi[f, FI_BROKEN_BOND] = b - fi[f, FI_BOND0]
                            fi[f, FI_BREAK_MODE] = mode
                            fi[f, FI_BREAK_STEP] = step
                            ff[f, FF_EXT_BREAK] = ext
                        fi[f, FI_N_BROKEN] += 1
                        bond_vec[b, BV_SHEAR] = vec3(0.0)
                        bond_vec[b, BV_BENDING] = vec3(0.0)
                        bond_scal[b, BS_NORMAL] = 0.0
                        bond_scal[b, BS_TWIST] = 0.0
                    else:
                        bond_vec[b, BV_SHEAR] = fs
                        bond_vec[b, BV_BENDING] = mb
                        bond_scal[b, BS_NORMAL] = fn
                        bond_scal[b, BS_TWIST] = mt
                    f_b = -fn * n + fs
                    m_b = mt * n + mb
                if touching == 1:  # compression and friction of the balls themselves
                    n_touching += 1
                    fn_c, fs_c = _contact(con_table, ct, bond_cshear[b], n_old, n, ra + rb - dist, dU,
                                          twist_angle)
                    bond_cshear[b] = fs_c
                    f_b += fn_c * n + fs_c
                bond_vec[b, BV_NORMAL] = n
                if ia == held:
                    force[ia] = force[ia] + (f_h - f_b)
                    moment[ia] = moment[ia] + (m_h - m_b - (xc - xa).cross(f_b))
                else:
                    if held >= 0:
                        force[held] = force[held] + f_h
                        moment[held] = moment[held] + m_h
                    force[ia] = force[ia] - f_b
                    moment[ia] = moment[ia] - m_b - (xc - xa).cross(f_b)
                held, x_h, v_h, w_h, r_h = ib, xb, vb, wb, rb
                f_h = f_b
                m_h = m_b + (xc - xb).cross(f_b)
    if held >= 0:
        force[held] = force[held] + f_h
        moment[held] = moment[held] + m_h
    return n_touching


@ti.func
def _cell(x: vec3, h: ti.f64):
    """The grid cell of point ``x`` (cells of side ``h``), its coordinates kept within int32."""
    c = ti.floor(ti.math.clamp(x / h, -1e9, 1e9))
    return ti.i32(c[0]), ti.i32(c[1]), ti.i32(c[2])


@ti.func
def _cell_hash(cx: ti.i32, cy: ti.i32, cz: ti.i32, nhash: ti.i32) -> ti.i32:
    """The bucket of a cell among ``nhash`` (a power of two)."""
    v = (ti.i64(cx) * 73856093) ^ (ti.i64(cy) * 19349663) ^ (ti.i64(cz) * 83492791)
    return ti.i32(v & ti.i64(nhash - 1))


@ti.func
def _bonded(i: ti.i32, j: ti.i32, ball_partner0: ti.template(), partners: ti.template()) -> ti.i32:
    found = 0
    for k in range(ball_partner0[i], ball_partner0[i + 1]):
        if partners[k] == j:
            found = 1
    return found


@ti.func
def _rebuild(f: ti.i32, b0: ti.i32, nb: ti.i32, pos: ti.template(), ball_ctype: ti.template(),
             ball_partner0: ti.template(), partners: ti.template(), con_balls: ti.template(),
             con_table: ti.template(), con_type: ti.template(), con_vec: ti.template(), new_balls: ti.template(),
             new_vec: ti.template(), grid_start: ti.template(), grid_balls: ti.template(),
             ball_hash: ti.template(), fi: ti.template(), ff: ti.template()) -> ti.i32:
    """Fibre ``f``'s list of unbonded pairs closer than ra + rb + skin, from a hashed grid of its
    balls (a counting sort into buckets, then the 27 cells around each ball): a pair's shear
    history goes with it, and the smallest gap of a pair left out bounds when the list must be
    built again. Returns 0, touching nothing, when the list would not fit its room (CON_NEED)."""
    h = ff[f, FF_CELL]
    skin = ff[f, FF_SKIN]
    nhash = fi[f, FI_NHASH]
    g0 = fi[f, FI_HASH0]
    c0 = fi[f, FI_CON0]
    cap = fi[f, FI_CON_CAP]
    ct0 = fi[f, FI_CT0]
    nct = fi[f, FI_NCT]
    for k in range(g0, g0 + nhash + 1):
        grid_start[k] = 0
    for i in range(b0, b0 + nb):
        cx, cy, cz = _cell(pos[i], h)
        hb = _cell_hash(cx, cy, cz, nhash)
        ball_hash[i] = hb
        grid_start[g0 + hb + 1] += 1
    for k in range(nhash):
        grid_start[g0 + k + 1] += grid_start[g0 + k]
    for i in range(b0, b0 + nb):  # bucket by bucket, each in ball order
        at = g0 + ball_hash[i]
        grid_balls[b0 + grid_start[at]] = i
        grid_start[at] += 1
    # now grid_start[g0 + k] is where bucket k ends and bucket k + 1 begins
    count = 0
    gap = ff[f, FF_FAR_GAP]
    old = c0  # the old list is ordered by first ball too: walk it alongside
    old_end = c0 + fi[f, FI_NCON]
    for i in range(b0, b0 + nb):
        xi = pos[i]
        cx, cy, cz = _cell(xi, h)
        while old < old_end:  # (Taichi's ``and`` does not short-circuit: no read past the end)
            if con_balls[old, 0] >= i:
                break
            old += 1
        for d in range(27):
            ex = cx + d % 3 - 1
            ey = cy + (d // 3) % 3 - 1
            ez = cz + d // 9 - 1
            hb = _cell_hash(ex, ey, ez, nhash)
            lo = 0
            if hb > 0:
                lo = grid_start[g0 + hb - 1]
            for k in range(lo, grid_start[g0 + hb]):
                j = grid_balls[b0 + k]
                if j > i:
                    xj = pos[j]
                    jx, jy, jz = _cell(xj, h)
                    if jx == ex and jy == ey and jz == ez and _bonded(i, j, ball_partner0, partners) == 0:
                        row = ct0 + ball_ctype[i] * nct + ball_ctype[j]
                        reach = con_table[row, CP_REACH]
                        dist = (xj - xi).norm()
                        if dist < reach + skin:
                            if count < cap:
                                new_balls[c0 + count, 0] = i
                                new_balls[c0 + count, 1] = j
                                shear = vec3(0.0)
                                normal = (xj - xi) / dist
                                q = old
                                while q < old_end:
                                    if con_balls[q, 0] != i:
                                        break
                                    if con_balls[q, 1] == j:
                                        shear = con_vec[q, CV_SHEAR]
                                        normal = con_vec[q, CV_NORMAL]
                                        break
                                    q += 1
                                new_vec[c0 + count, CV_SHEAR] = shear
                                new_vec[c0 + count, CV_NORMAL] = normal
                            count += 1
                        else:
                            gap = ti.min(gap, dist - reach)
    ok = 1
    if count > cap:
        fi[f, FI_CON_NEED] = count
        ok = 0
    else:
        for c in range(c0, c0 + count):
            ia = new_balls[c, 0]
            ib = new_balls[c, 1]
            con_balls[c, 0] = ia
            con_balls[c, 1] = ib
            con_type[c] = ct0 + ball_ctype[ia] * nct + ball_ctype[ib]
            con_vec[c, CV_SHEAR] = new_vec[c, CV_SHEAR]
            con_vec[c, CV_NORMAL] = new_vec[c, CV_NORMAL]
        fi[f, FI_NCON] = count
        ff[f, FF_CON_GAP] = 0.999 * gap  # the margin covers rounding in the distances
        ff[f, FF_TRAVEL] = 0.0
    return ok


@ti.func
def _contact_forces(f: ti.i32, dt: ti.f64, pos: ti.template(), vel: ti.template(), spin: ti.template(),
                    force: ti.template(), moment: ti.template(), ball_table: ti.template(), ball_type: ti.template(),
                    con_balls: ti.template(), con_table: ti.template(), con_type: ti.template(),
                    con_vec: ti.template(), fi: ti.template(), ff: ti.template(), n_touching: ti.i32):
    """The unbonded pairs of fibre ``f``'s list (compression and friction only); a pair apart
    loses its shear history, so the next touch starts without one. N_CONTACTS: the pairs
    touching, these and the ``n_touching`` bonded ones. A fibre whose step leaves its contacts
    out (FF_UNCOUNTED > 0) gets status UNCOUNTED when one overlaps (here and in the bond loop)."""
    for c in range(fi[f, FI_CON0], fi[f, FI_CON0] + fi[f, FI_NCON]):
        ia = con_balls[c, 0]
        ib = con_balls[c, 1]
        xa = pos[ia]
        xb = pos[ib]
        ct = con_type[c]
        d2 = (xb - xa).norm_sqr()
        if d2 < con_table[ct, CP_REACH2]:  # touching: the law applies
            n_touching += 1
            if d2 < con_table[ct, CP_REACH2] * ff[f, FF_UNCOUNTED]:
                fi[f, FI_STATUS] = UNCOUNTED  # a contact the time step left out
            ra = ball_table[ball_type[ia], BP_RADIUS]
            rb = ball_table[ball_type[ib], BP_RADIUS]
            n, dist, xc = laws.contact_point(xa, xb, ra, rb)
            wa = spin[ia]
            wb = spin[ib]
            dU = laws.relative_velocity(xc, xa, vel[ia], wa, xb, vel[ib], wb) * dt
            twist_angle = 0.5 * (wa + wb).dot(n) * dt
            fn, fs = _contact(con_table, ct, con_vec[c, CV_SHEAR], con_vec[c, CV_NORMAL], n,
                              ra + rb - dist, dU, twist_angle)
            con_vec[c, CV_SHEAR] = fs
            f_b = fn * n + fs
            force[ib] = force[ib] + f_b
            force[ia] = force[ia] - f_b
            moment[ib] = moment[ib] + (xc - xb).cross(f_b)
            moment[ia] = moment[ia] - (xc - xa).cross(f_b)
            con_vec[c, CV_NORMAL] = n
        elif con_vec[c, CV_SHEAR].norm_sqr() > 0.0:
            con_vec[c, CV_SHEAR] = vec3(0.0)
    fi[f, FI_N_CONTACTS] = n_touching


@ti.func
def _grip(f: ti.i32, step: ti.i32, ext: ti.f64, b0: ti.i32, last: ti.i32, axis: vec3, force: ti.template(),
          fi: ti.template(), ff: ti.template()):
    """What the test machine sees at this step: the grip's pull on the last balls (one per
    strand, tension +) and the bonds' pull on the fixed first balls; the work and the peak."""
    f_pull = 0.0
    f_fixed = 0.0
    for j in range(fi[f, FI_NGRIP]):
        f_pull -= force[last - j].dot(axis)
        f_fixed += force[b0 + j].dot(axis)
    if step > 0:
        ff[f, FF_WORK] += 0.5 * (f_pull + ff[f, FF_FORCE]) * (ext - ff[f, FF_EXT])
    ff[f, FF_EXT] = ext
    ff[f, FF_FORCE] = f_pull
    ff[f, FF_FORCE_FIXED] = f_fixed
    if f_pull > ff[f, FF_PEAK_FORCE]:
        ff[f, FF_PEAK_FORCE] = f_pull
        ff[f, FF_EXT_PEAK] = ext
        ff[f, FF_WORK_PEAK] = ff[f, FF_WORK]
        ff[f, FF_FORCE_FIXED_PEAK] = f_fixed
        fi[f, FI_PEAK_STEP] = step
    return f_pull, f_fixed


@ti.func
def _stop_rule(f: ti.i32, step: ti.i32, ext: ti.f64, ext_prev: ti.f64, f_pull: ti.f64, f_prev: ti.f64,
               span: ti.f64, displacement: ti.f64, fi: ti.template(), ff: ti.template()) -> ti.i32:
    """The status after this step's readings: diverged, the free end flown off, the watched quantity
    across its level (DONE or PAUSED), a broken bond (``AFTER_BREAK`` steps ago), the step cap, or
    still running. ``displacement``: how far the last ball is from where it started, in any direction [m]."""
    status = RUNNING
    watch = fi[f, FI_WATCH]
    q, q_prev = ext, ext_prev
    if watch == Q_FORCE:
        q, q_prev = f_pull, f_prev
    level = ff[f, FF_WATCH_LEVEL]
    if fi[f, FI_WATCH_PEAK] == 1:
        level = ff[f, FF_WATCH_LEVEL] * ff[f, FF_PEAK_FORCE]
    crossed = 0
    if watch != Q_NONE and (fi[f, FI_WATCH_PEAK] == 0 or (ff[f, FF_PEAK_FORCE] > 0.0 and fi[f, FI_N_BROKEN] > 0)):
        if fi[f, FI_WATCH_SENSE] > 0 and q >= level:
            crossed = 1
        elif fi[f, FI_WATCH_SENSE] < 0 and q < level:
            crossed = 1
    if _finite(f_pull) == 0 or _finite(ext) == 0:
        status = DIVERGED  # non-finite
    elif displacement > 100.0 * span:
        # the free end flew a hundred fibre lengths, in whatever direction: a fragment a broken bond
        # let go (the test is over: its kind reads the break), or else a runaway
        status = DIVERGED
        if fi[f, FI_N_BROKEN] > 0:
            status = DONE
    elif crossed == 1:
        frac = 1.0
        if step > 0 and (q - q_prev) * fi[f, FI_WATCH_SENSE] > 0.0:
            frac = (level - q_prev) / (q - q_prev)
        ff[f, FF_EXT_CROSS] = ext_prev + frac * (ext - ext_prev)
        status = fi[f, FI_WATCH_THEN]
    elif fi[f, FI_STOP_ON_BREAK] == 1 and fi[f, FI_N_BROKEN] > 0 and \
            step >= fi[f, FI_BREAK_STEP] + fi[f, FI_AFTER_BREAK]:
        status = DONE
    elif step >= fi[f, FI_MAX_STEPS]:
        status = MAX_STEPS
    return status


@ti.func
def _record(f: ti.i32, step: ti.i32, status: ti.i32, first_break: ti.i32, ext: ti.f64, f_pull: ti.f64,
            f_fixed: ti.f64, b0: ti.i32, nb: ti.i32, last: ti.i32, x0_last: vec3, tdir: vec3, pos: ti.template(),
            vel: ti.template(), spin: ti.template(), ball_table: ti.template(), ball_type: ti.template(),
            ball_load: ti.template(), load_bc: ti.template(), fi: ti.template(), ff: ti.template(),
            rec: ti.template()) -> ti.i32:
    """Record every K steps, at the first break (the peak of a brittle fibre) and at the end;
    the energy bound of a pulled fibre and the static rule act on the recorded steps.
    Returns the status, which these may change."""
    if (step % fi[f, FI_REC_EVERY] == 0 or status != RUNNING or first_break == 1) and fi[f, FI_REC_LAST] != step:
        kinetic = 0.0
        kinetic_free = 0.0  # of the degrees of freedom not prescribed
        for i in range(b0, b0 + nb):
            t = ball_type[i]
            kt = 0.5 * ball_table[t, BP_MASS] * vel[i].norm_sqr()
            kr = 0.5 * ball_table[t, BP_INERTIA] * spin[i].norm_sqr()
            kinetic += kt + kr
            bc = 0
            if ball_load[i] >= 0:
                bc = load_bc[ball_load[i]]
            if bc & BC_TRANSLATION == 0:
                kinetic_free += kt
            if bc & BC_ROTATION == 0:
                kinetic_free += kr
        tip = (pos[last] - x0_last).dot(tdir)
        twist = ff[f, FF_TWIST]
        if step == 0:
            ff[f, FF_KE0] = kinetic_free
        # energy balance of a pulled fibre: free kinetic energy <= initial + the grip's work
        runaway = fi[f, FI_ENERGY_CHECK] == 1 and \
            kinetic_free > 100.0 * (ff[f, FF_KE0] + ti.abs(ff[f, FF_WORK])) + 1e-30
        if _finite(kinetic) == 0 or runaway:
            status = DIVERGED
        if fi[f, FI_STATIC] != Q_NONE and status == RUNNING and step >= fi[f, FI_RAMP_END]:
            q = tip
            if fi[f, FI_STATIC] == Q_TWIST:
                q = twist
            if step > 0 and ti.abs(q - ff[f, FF_PREV_MEASURE]) <= ff[f, FF_STATIC_TOL] * ti.abs(q):
                fi[f, FI_STATIC_HITS] += 1
            else:
                fi[f, FI_STATIC_HITS] = 0
            ff[f, FF_PREV_MEASURE] = q
            if fi[f, FI_STATIC_HITS] >= 3:
                status = DONE
        r = fi[f, FI_REC_COUNT]
        if r >= rec.shape[1] - 1 and status == RUNNING:
            r = -1  # full: keep the last slot for the final state
        elif r >= rec.shape[1]:
            r = rec.shape[1] - 1
        if r >= 0:
            rec[f, r, RC_STEP] = step
            rec[f, r, RC_EXT] = ext
            rec[f, r, RC_FORCE] = f_pull
            rec[f, r, RC_FORCE_FIXED] = f_fixed
            rec[f, r, RC_TIP] = tip
            rec[f, r, RC_TWIST] = twist
            rec[f, r, RC_KINETIC] = kinetic
            rec[f, r, RC_CONTACTS] = fi[f, FI_N_CONTACTS]
            fi[f, FI_REC_COUNT] = r + 1
            fi[f, FI_REC_LAST] = step
    return status


@ti.func
def _motion(f: ti.i32, step: ti.i32, dt: ti.f64, alpha: ti.f64, b0: ti.i32, nb: ti.i32, last: ti.i32, axis: vec3,
            pos: ti.template(), vel: ti.template(), spin: ti.template(), force: ti.template(),
            moment: ti.template(), ball_table: ti.template(), ball_type: ti.template(), ball_load: ti.template(),
            load_bc: ti.template(), load_ext: ti.template(), fi: ti.template(), ff: ti.template()):
    """The law of motion: central differences with local damping (from the step ``DAMP_FROM`` on);
    prescribed velocities and spins; external loads, each rising at its rate (where it has one) up
    to the ramp's end."""
    a = alpha
    if step < fi[f, FI_DAMP_FROM]:
        a = 0.0
    ramp = step
    if fi[f, FI_RAMP_END] >= 0 and ramp > fi[f, FI_RAMP_END]:
        ramp = fi[f, FI_RAMP_END]
    t_ramp = ramp * dt  # the time the load rates have acted [s]
    speed2 = 0.0
    for i in range(b0, b0 + nb):
        t = ball_type[i]
        j = ball_load[i]
        bc = 0
        if j >= 0:
            bc = load_bc[j]
        if bc & BC_TRANSLATION:
            vel[i] = load_ext[j, EXT_VEL]
        else:
            f_i = force[i]
            if j >= 0:
                f_i += load_ext[j, EXT_FORCE]
                rate = load_ext[j, EXT_FORCE_RATE]
                if rate.norm_sqr() > 0.0:  # no arithmetic at all for a load without a rate
                    f_i += rate * t_ramp
            vel[i] = vel[i] + laws.local_damping(f_i, vel[i], a) * (dt * ball_table[t, BP_INV_MASS])
        pos[i] = pos[i] + vel[i] * dt
        speed2 = ti.max(speed2, vel[i].norm_sqr())
        if bc & BC_ROTATION:
            spin[i] = load_ext[j, EXT_SPIN]
        else:
            m_i = moment[i]
            if j >= 0:
                m_i += load_ext[j, EXT_MOMENT]
                rate = load_ext[j, EXT_MOMENT_RATE]
                if rate.norm_sqr() > 0.0:
                    m_i += rate * t_ramp
            spin[i] = spin[i] + laws.local_damping(m_i, spin[i], a) * (dt * ball_table[t, BP_INV_INERTIA])
    ff[f, FF_TWIST] += spin[last].dot(axis) * dt
    ff[f, FF_TRAVEL] += ti.sqrt(speed2) * dt


@ti.kernel
def advance(
    pos: V3_1, vel: V3_1, spin: V3_1, force: V3_1, moment: V3_1,
    ball_table: F64_2, ball_type: I32_1, ball_load: I32_1, load_bc: I32_1, load_ext: V3_2,
    bond_balls: I32_2, bond_table: F64_2, bond_type: I32_1, bond_strength: F64_2,
    bond_vec: V3_2, bond_scal: F64_2, bond_broken: I32_1, bond_contact: I32_1, bond_cshear: V3_1,
    ball_ctype: I32_1, ball_partner0: I32_1, partners: I32_1,
    con_balls: I32_2, con_table: F64_2, con_type: I32_1, con_vec: V3_2, new_balls: I32_2, new_vec: V3_2,
    grid_start: I32_1, grid_balls: I32_1, ball_hash: I32_1,
    fi: I32_2, ff: F64_2, rec: F64_3,
    n_steps: ti.i32,
):
    """Advance every running fibre by up to ``n_steps`` steps: forces, readings, stop rule,
    record, motion."""
    # Fibres are handed to threads four at a time: measured on 2 cores, one at a
    # time ran neighbouring fibres side by side and scaled 1.1-1.4x, four at a
    # time 1.9-2x from 8 fibres up (batches below 5 fibres run on one thread).
    ti.loop_config(block_dim=4)
    for f in range(fi.shape[0]):
        b0 = fi[f, FI_BALL0]
        nb = fi[f, FI_NBALL]
        last = b0 + nb - 1
        dt = ff[f, FF_DT]
        alpha = ff[f, FF_DAMPING]
        axis = vec3(ff[f, FF_DIR_X], ff[f, FF_DIR_Y], ff[f, FF_DIR_Z])
        tdir = vec3(ff[f, FF_TDIR_X], ff[f, FF_TDIR_Y], ff[f, FF_TDIR_Z])
        x0_last = vec3(ff[f, FF_X0_X], ff[f, FF_X0_Y], ff[f, FF_X0_Z])
        span = ff[f, FF_SPAN]  # the fibre's start length, for the divergence bound
        n_f = ti.min(n_steps, fi[f, FI_STOP_AT] - fi[f, FI_STEP])  # a relaunch stops where the first would
        for _ in range(n_f):
            if fi[f, FI_STATUS] != RUNNING:
                break
            # the contact list first: balls may have closed the smallest gap left out of it
            # (two balls approach by at most twice the travel bound)
            if 2.0 * ff[f, FF_TRAVEL] >= ff[f, FF_CON_GAP]:
                if _rebuild(f, b0, nb, pos, ball_ctype, ball_partner0, partners, con_balls, con_table, con_type,
                            con_vec, new_balls, new_vec, grid_start, grid_balls, ball_hash, fi, ff) == 0:
                    break  # no room: the batch grows the list and launches again from this step
            step = fi[f, FI_STEP]
            broken_before = fi[f, FI_N_BROKEN]
            ext = (pos[last] - x0_last).dot(axis)
            for i in range(b0, b0 + nb):
                force[i] = vec3(0.0)
                moment[i] = vec3(0.0)
            n_touching = _bond_forces(f, step, ext, dt, pos, vel, spin, force, moment, ball_table, ball_type, bond_balls,
                         bond_table, bond_type, bond_strength, bond_vec, bond_scal, bond_broken, bond_contact,
                         bond_cshear, con_table, fi, ff)
            _contact_forces(f, dt, pos, vel, spin, force, moment, ball_table, ball_type, con_balls, con_table,
                            con_type, con_vec, fi, ff, n_touching)
            if fi[f, FI_STATUS] == UNCOUNTED:
                break  # its step is too long for the contact now acting: no step is taken with it
            ext_prev = ff[f, FF_EXT]
            f_prev = ff[f, FF_FORCE]
            f_pull, f_fixed = _grip(f, step, ext, b0, last, axis, force, fi, ff)
            displacement = (pos[last] - x0_last).norm()
            status = _stop_rule(f, step, ext, ext_prev, f_pull, f_prev, span, displacement, fi, ff)
            first_break = 0
            if broken_before == 0 and fi[f, FI_N_BROKEN] > 0:
                first_break = 1
            status = _record(f, step, status, first_break, ext, f_pull, f_fixed, b0, nb, last, x0_last, tdir,
                             pos, vel, spin, ball_table, ball_type, ball_load, load_bc, fi, ff, rec)
            if status != RUNNING:
                fi[f, FI_STATUS] = status
                break
            _motion(f, step, dt, alpha, b0, nb, last, axis, pos, vel, spin, force, moment, ball_table, ball_type,
                    ball_load, load_bc, load_ext, fi, ff)
            fi[f, FI_STEP] = step + 1


@ti.func
def _contact_energy(pos: ti.template(), ball_table: ti.template(), ball_type: ti.template(), con_table: ti.template(),
                    ct: ti.i32, ia: ti.i32, ib: ti.i32, shear: vec3) -> ti.f64:
    overlap = ball_table[ball_type[ia], BP_RADIUS] + ball_table[ball_type[ib], BP_RADIUS] - (pos[ib] - pos[ia]).norm()
    e = 0.0
    if overlap > 0.0:
        e = 0.5 * con_table[ct, CP_KN] * overlap**2 + shear.norm_sqr() / (2.0 * con_table[ct, CP_KS])
    return e


@ti.kernel
def energies(
    pos: V3_1, vel: V3_1, spin: V3_1, ball_table: F64_2, ball_type: I32_1,
    bond_balls: I32_2, bond_table: F64_2, bond_type: I32_1, bond_vec: V3_2, bond_scal: F64_2, bond_broken: I32_1,
    bond_contact: I32_1, bond_cshear: V3_1,
    con_balls: I32_2, con_table: F64_2, con_type: I32_1, con_vec: V3_2,
    fi: I32_2, out: F64_2,
):
    """Kinetic and elastic energy per fibre [J] into ``out`` (F, 2).

    Strain energy of a parallel bond: Fn^2/(2 kn A) + |Fs|^2/(2 ks A)
    + Mt^2/(2 ks J) + |Mb|^2/(2 kn I); of a contact: kn U^2 / 2 + |Fs|^2/(2 ks).
    """
    for f in range(fi.shape[0]):
        kinetic = 0.0
        for i in range(fi[f, FI_BALL0], fi[f, FI_BALL0] + fi[f, FI_NBALL]):
            t = ball_type[i]
            kinetic += 0.5 * ball_table[t, BP_MASS] * vel[i].norm_sqr() \
                + 0.5 * ball_table[t, BP_INERTIA] * spin[i].norm_sqr()
        strain = 0.0
        for b in range(fi[f, FI_BOND0], fi[f, FI_BOND0] + fi[f, FI_NBOND]):
            t = bond_type[b]
            if bond_broken[b] == MODE_NONE:
                strain += bond_scal[b, BS_NORMAL] ** 2 / (2.0 * bond_table[t, BD_KNA]) \
                    + bond_vec[b, BV_SHEAR].norm_sqr() / (2.0 * bond_table[t, BD_KSA]) \
                    + bond_scal[b, BS_TWIST] ** 2 / (2.0 * bond_table[t, BD_KSJ]) \
                    + bond_vec[b, BV_BENDING].norm_sqr() / (2.0 * bond_table[t, BD_KNI])
            if bond_contact[b] >= 0:
                strain += _contact_energy(pos, ball_table, ball_type, con_table, bond_contact[b],
                                          bond_balls[b, 0], bond_balls[b, 1], bond_cshear[b])
        for c in range(fi[f, FI_CON0], fi[f, FI_CON0] + fi[f, FI_NCON]):
            strain += _contact_energy(pos, ball_table, ball_type, con_table, con_type[c],
                                      con_balls[c, 0], con_balls[c, 1], con_vec[c, CV_SHEAR])
        out[f, 0] = kinetic
        out[f, 1] = strain


@ti.kernel
def echo_scalars(out: ti.types.ndarray(dtype=ti.f64, ndim=1), a: ti.i32, b: ti.f32):
    """Writes its scalar arguments into ``out``: a check that each backend passes each type as declared."""
    out[0] = ti.f64(a)
    out[1] = ti.f64(b)
