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


@ti.kernel
def advance(
    pos: V3_1, vel: V3_1, spin: V3_1, rot: V3_1, force: V3_1, moment: V3_1,
    ball_prop: F64_2, ball_bc: I32_1, ball_ext: V3_2,
    bond_balls: I32_2, bond_prop: F64_2, bond_vec: V3_2, bond_scal: F64_2, bond_broken: I32_1,
    con_balls: I32_2, con_prop: F64_2, con_vec: V3_2,
    fi: I32_2, ff: F64_2, rec: F64_3,
    n_steps: ti.i32,
):
    """Advance every running fibre by up to ``n_steps`` steps."""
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
        span = (x0_last - pos[b0]).norm()  # the fibre's length, for the divergence bound
        for _ in range(n_steps):
            if fi[f, FI_STATUS] != RUNNING:
                break
            step = fi[f, FI_STEP]
            broken_before = fi[f, FI_N_BROKEN]
            ext = (pos[last] - x0_last).dot(axis)
            for i in range(b0, b0 + nb):
                force[i] = vec3(0.0)
                moment[i] = vec3(0.0)

            # ---- parallel bonds: force-displacement law ------------------
            # Along a strand ball B of one bond is ball A of the next: its state
            # is kept from the last bond and its force and moment summed here,
            # written once when the next bond moves on (``held``).
            held = -1
            x_h, v_h, w_h, f_h, m_h = vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0)
            for b in range(fi[f, FI_BOND0], fi[f, FI_BOND0] + fi[f, FI_NBOND]):
                if bond_broken[b] == MODE_NONE:
                    ia = bond_balls[b, 0]
                    ib = bond_balls[b, 1]
                    xa, va, wa = x_h, v_h, w_h
                    if ia != held:
                        xa, va, wa = pos[ia], vel[ia], spin[ia]
                    xb, vb, wb = pos[ib], vel[ib], spin[ib]
                    n, dist, xc = laws.contact_point(xa, xb, ball_prop[ia, BP_RADIUS], ball_prop[ib, BP_RADIUS])
                    dU = laws.relative_velocity(xc, xa, va, wa, xb, vb, wb) * dt
                    twist_angle = 0.5 * (wa + wb).dot(n) * dt
                    n_old = bond_vec[b, BV_NORMAL]
                    fs, mb = laws.carry_into_plane(bond_vec[b, BV_SHEAR], bond_vec[b, BV_BENDING], n_old, n,
                                                   twist_angle)
                    fn, fs, mt, mb = laws.parallel_bond_forces(
                        n, dist, dU, (wb - wa) * dt, fs, mb, bond_scal[b, BS_TWIST],
                        bond_prop[b, BD_KNA], bond_prop[b, BD_KSA], bond_prop[b, BD_KSJ],
                        bond_prop[b, BD_KNI], bond_prop[b, BD_LENGTH0])
                    mode = laws.bond_failure(
                        fn, fs, mt, mb, bond_prop[b, BD_INV_AREA], bond_prop[b, BD_R_OVER_I],
                        bond_prop[b, BD_R_OVER_J], bond_prop[b, BD_SIGMA_C], bond_prop[b, BD_TAU_C])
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
                    bond_vec[b, BV_NORMAL] = n
                    f_b = -fn * n + fs
                    m_b = mt * n + mb
                    if ia == held:
                        force[ia] = force[ia] + (f_h - f_b)
                        moment[ia] = moment[ia] + (m_h - m_b - (xc - xa).cross(f_b))
                    else:
                        if held >= 0:
                            force[held] = force[held] + f_h
                            moment[held] = moment[held] + m_h
                        force[ia] = force[ia] - f_b
                        moment[ia] = moment[ia] - m_b - (xc - xa).cross(f_b)
                    held, x_h, v_h, w_h = ib, xb, vb, wb
                    f_h = f_b
                    m_h = m_b + (xc - xb).cross(f_b)
            if held >= 0:
                force[held] = force[held] + f_h
                moment[held] = moment[held] + m_h

            # ---- ball-ball contacts (compression and friction only) -------
            for c in range(fi[f, FI_CON0], fi[f, FI_CON0] + fi[f, FI_NCON]):
                ia = con_balls[c, 0]
                ib = con_balls[c, 1]
                xa = pos[ia]
                xb = pos[ib]
                if (xb - xa).norm_sqr() < con_prop[c, CP_REACH2]:  # touching: the law applies
                    ra = ball_prop[ia, BP_RADIUS]
                    rb = ball_prop[ib, BP_RADIUS]
                    n, dist, xc = laws.contact_point(xa, xb, ra, rb)
                    overlap = ra + rb - dist
                    wa = spin[ia]
                    wb = spin[ib]
                    dU = laws.relative_velocity(xc, xa, vel[ia], wa, xb, vel[ib], wb) * dt
                    twist_angle = 0.5 * (wa + wb).dot(n) * dt
                    fs = con_vec[c, CV_SHEAR]
                    if fs.norm_sqr() > 0.0:  # a contact just made has no history to carry
                        fs = laws.carry_one_into_plane(fs, con_vec[c, CV_NORMAL], n, twist_angle)
                    fn, fs = laws.linear_contact_forces(
                        n, overlap, dU, fs, con_prop[c, CP_KN], con_prop[c, CP_KS], con_prop[c, CP_MU])
                    con_vec[c, CV_SHEAR] = fs
                    f_b = fn * n + fs
                    force[ib] = force[ib] + f_b
                    force[ia] = force[ia] - f_b
                    moment[ib] = moment[ib] + (xc - xb).cross(f_b)
                    moment[ia] = moment[ia] - (xc - xa).cross(f_b)
                    con_vec[c, CV_NORMAL] = n
                else:
                    con_vec[c, CV_SHEAR] = vec3(0.0)

            # ---- what the test machine sees at time t ---------------------
            f_pull = 0.0  # the grip's pull on the last balls (one per strand), tension +
            f_fixed = 0.0  # the bonds' pull on the fixed first balls
            for j in range(fi[f, FI_NGRIP]):
                f_pull -= force[last - j].dot(axis)
                f_fixed += force[b0 + j].dot(axis)
            ext_prev = ff[f, FF_EXT]
            f_prev = ff[f, FF_FORCE]
            if step > 0:
                ff[f, FF_WORK] += 0.5 * (f_pull + f_prev) * (ext - ext_prev)
            ff[f, FF_EXT] = ext
            ff[f, FF_FORCE] = f_pull
            ff[f, FF_FORCE_FIXED] = f_fixed
            if f_pull > ff[f, FF_PEAK_FORCE]:
                ff[f, FF_PEAK_FORCE] = f_pull
                ff[f, FF_EXT_PEAK] = ext
                ff[f, FF_WORK_PEAK] = ff[f, FF_WORK]
                ff[f, FF_FORCE_FIXED_PEAK] = f_fixed
                fi[f, FI_PEAK_STEP] = step

            stop = fi[f, FI_STOP]
            status = RUNNING
            if _finite(f_pull) == 0 or _finite(ext) == 0 or ti.abs(ext) > 100.0 * span:
                status = DIVERGED  # non-finite, or the free end flew a hundred fibre lengths
            elif stop == STOP_TARGET_STRESS and f_pull >= ff[f, FF_TARGET_STRESS] * ff[f, FF_AREA]:
                target = ff[f, FF_TARGET_STRESS] * ff[f, FF_AREA]
                frac = 1.0
                if step > 0 and f_pull > f_prev:
                    frac = (target - f_prev) / (f_pull - f_prev)
                ff[f, FF_EXT_TARGET] = ext_prev + frac * (ext - ext_prev)
                status = DONE
            elif stop == STOP_TARGET_STRESS and fi[f, FI_N_BROKEN] > 0:
                status = DONE
            elif stop == STOP_FIRST_BREAK and fi[f, FI_N_BROKEN] > 0:
                status = DONE
            elif stop == STOP_LOAD_DROP and ff[f, FF_PEAK_FORCE] > 0.0 and \
                    f_pull < (1.0 - ff[f, FF_LOAD_DROP]) * ff[f, FF_PEAK_FORCE]:
                status = DONE
            elif step >= fi[f, FI_MAX_STEPS]:
                status = MAX_STEPS

            # ---- record every K steps, at the first break (the peak of a brittle fibre) and at the end
            first_break = broken_before == 0 and fi[f, FI_N_BROKEN] > 0
            if step % fi[f, FI_REC_EVERY] == 0 or status != RUNNING or first_break:
                kinetic = 0.0
                kinetic_free = 0.0  # of the degrees of freedom not prescribed
                for i in range(b0, b0 + nb):
                    kt = 0.5 * ball_prop[i, BP_MASS] * vel[i].norm_sqr()
                    kr = 0.5 * ball_prop[i, BP_INERTIA] * spin[i].norm_sqr()
                    kinetic += kt + kr
                    if ball_bc[i] & BC_TRANSLATION == 0:
                        kinetic_free += kt
                    if ball_bc[i] & BC_ROTATION == 0:
                        kinetic_free += kr
                tip = (pos[last] - x0_last).dot(tdir)
                twist = rot[last].dot(axis)
                if step == 0:
                    ff[f, FF_KE0] = kinetic_free
                # energy balance of a pulled fibre: free kinetic energy <= initial + the grip's work
                runaway = stop != STOP_STATIC and \
                    kinetic_free > 100.0 * (ff[f, FF_KE0] + ti.abs(ff[f, FF_WORK])) + 1e-30
                if _finite(kinetic) == 0 or runaway:
                    status = DIVERGED
                if stop == STOP_STATIC and status == RUNNING:
                    q = tip
                    if fi[f, FI_MEASURE] == MEASURE_TWIST:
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
                    rec[f, r, RC_TIME] = ff[f, FF_TIME]
                    rec[f, r, RC_EXT] = ext
                    rec[f, r, RC_FORCE] = f_pull
                    rec[f, r, RC_FORCE_FIXED] = f_fixed
                    rec[f, r, RC_TIP] = tip
                    rec[f, r, RC_TWIST] = twist
                    rec[f, r, RC_KINETIC] = kinetic
                    fi[f, FI_REC_COUNT] = r + 1
            if status != RUNNING:
                fi[f, FI_STATUS] = status
                break

            # ---- law of motion: central differences with local damping ----
            for i in range(b0, b0 + nb):
                bc = ball_bc[i]
                if bc & BC_TRANSLATION:
                    vel[i] = ball_ext[i, EXT_VEL]
                else:
                    ftot = laws.local_damping(force[i] + ball_ext[i, EXT_FORCE], vel[i], alpha)
                    vel[i] = vel[i] + ftot * (dt * ball_prop[i, BP_INV_MASS])
                pos[i] = pos[i] + vel[i] * dt
                if bc & BC_ROTATION:
                    spin[i] = ball_ext[i, EXT_SPIN]
                else:
                    mtot = laws.local_damping(moment[i] + ball_ext[i, EXT_MOMENT], spin[i], alpha)
                    spin[i] = spin[i] + mtot * (dt * ball_prop[i, BP_INV_INERTIA])
                rot[i] = rot[i] + spin[i] * dt
            fi[f, FI_STEP] = step + 1
            ff[f, FF_TIME] += dt


@ti.kernel
def energies(
    pos: V3_1, vel: V3_1, spin: V3_1, ball_prop: F64_2,
    bond_prop: F64_2, bond_vec: V3_2, bond_scal: F64_2, bond_broken: I32_1,
    con_balls: I32_2, con_prop: F64_2, con_vec: V3_2,
    fi: I32_2, out: F64_2,
):
    """Kinetic and elastic energy per fibre [J] into ``out`` (F, 2).

    Strain energy of a parallel bond: Fn^2/(2 kn A) + |Fs|^2/(2 ks A)
    + Mt^2/(2 ks J) + |Mb|^2/(2 kn I); of a contact: kn U^2 / 2 + |Fs|^2/(2 ks).
    """
    for f in range(fi.shape[0]):
        kinetic = 0.0
        for i in range(fi[f, FI_BALL0], fi[f, FI_BALL0] + fi[f, FI_NBALL]):
            kinetic += 0.5 * ball_prop[i, BP_MASS] * vel[i].norm_sqr() \
                + 0.5 * ball_prop[i, BP_INERTIA] * spin[i].norm_sqr()
        strain = 0.0
        for b in range(fi[f, FI_BOND0], fi[f, FI_BOND0] + fi[f, FI_NBOND]):
            if bond_broken[b] == MODE_NONE:
                strain += bond_scal[b, BS_NORMAL] ** 2 / (2.0 * bond_prop[b, BD_KNA]) \
                    + bond_vec[b, BV_SHEAR].norm_sqr() / (2.0 * bond_prop[b, BD_KSA]) \
                    + bond_scal[b, BS_TWIST] ** 2 / (2.0 * bond_prop[b, BD_KSJ]) \
                    + bond_vec[b, BV_BENDING].norm_sqr() / (2.0 * bond_prop[b, BD_KNI])
        for c in range(fi[f, FI_CON0], fi[f, FI_CON0] + fi[f, FI_NCON]):
            ia = con_balls[c, 0]
            ib = con_balls[c, 1]
            overlap = ball_prop[ia, BP_RADIUS] + ball_prop[ib, BP_RADIUS] - (pos[ib] - pos[ia]).norm()
            if overlap > 0.0:
                strain += 0.5 * con_prop[c, CP_KN] * overlap**2 \
                    + con_vec[c, CV_SHEAR].norm_sqr() / (2.0 * con_prop[c, CP_KS])
        out[f, 0] = kinetic
        out[f, 1] = strain
