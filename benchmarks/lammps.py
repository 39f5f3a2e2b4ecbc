"""Run the LAMMPS BPM peer deck (tensile_bpm.lmp) on the same fibre as taichi-fibre."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

DECK = Path(__file__).with_name("tensile_bpm.lmp")


def find_lmp() -> str | None:
    """`lmp` from $LMP, PATH, or beside this Python (the `bench` extra installs it there)."""
    import sys

    for cand in (os.environ.get("LMP"), shutil.which("lmp"), str(Path(sys.executable).with_name("lmp"))):
        if cand and Path(cand).exists():
            return cand
    return None


def deck_variables(scn, plan, n_side: int, velocity: float, steps: int, halt: bool) -> dict[str, str]:
    """The deck's -var values for a scenario (unretted by default): the same stiffnesses and step."""
    from taichi_fibre import specimen

    d = scn.fibre.diameter
    sec = specimen.bond_section(scn.bond.radius_multiplier, d / 2, d / 2)
    kn_bar, ks_bar = specimen.bond_stiffness(scn.bond.modulus, d, scn.bond.stiffness_ratio)
    k_ball = specimen.ball_contact_stiffness(d / 2, scn.ball.modulus)
    return {
        "D": repr(d), "N": str(plan.n_balls), "F": str(n_side), "RHO": repr(scn.fibre.density),
        "KR": repr(kn_bar * sec.area), "KS": repr(ks_bar * sec.area), "KT": repr(ks_bar * sec.polar),
        "KB": repr(kn_bar * sec.inertia), "FRC": repr(scn.bond.tensile_strength * sec.area), "KC": repr(k_ball / 2),
        "DT": repr(plan.timestep_s), "V": repr(velocity), "DAMP": repr(scn.solver.damping),
        "STEPS": str(steps), "HALT": "1" if halt else "0",
    }


def run(scn, plan, n_side: int = 1, ranks: int = 1, velocity: float = 1.0, steps: int = 100_000,
        halt: bool = True, lmp: str | None = None) -> dict:
    """Run the deck; return loop time, steps, atoms, extension at the end and ball-steps per second."""
    with tempfile.TemporaryDirectory() as tmp:
        out, res = _run_deck(DECK, deck_variables(scn, plan, n_side, velocity, steps, halt), ranks, lmp, tmp,
                             r"RESULT steps (\d+) extension ([0-9.eE+-]+)")
    return {**out, "fibres": n_side * n_side, "extension_m": float(res[2])}


def _run_deck(deck: Path, variables: dict[str, str], ranks: int, lmp: str | None, cwd: str, result: str):
    """Run ``deck`` with ``variables`` on ``ranks`` ranks in ``cwd``: (loop time, ranks, steps, atoms,
    ball-steps per second and, where LAMMPS says its CPU use, CPU seconds; the match of ``result``)."""
    lmp = lmp or find_lmp()
    if lmp is None:
        raise FileNotFoundError("LAMMPS (lmp) not found; install the bench extra: pip install -e '.[bench]'")
    cmd = command(lmp, deck, variables, ranks)
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900)
    text = proc.stdout + proc.stderr
    loop = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    res = re.search(result, text)
    if proc.returncode != 0 or loop is None or res is None:
        tail = "\n".join(text.splitlines()[-8:])
        raise RuntimeError(f"LAMMPS failed (exit {proc.returncode}):\n{tail}")
    wall, procs, n_steps, atoms = float(loop[1]), int(loop[2]), int(loop[3]), int(loop[4])
    out = {"loop_time_s": wall, "ranks": procs, "steps": n_steps, "atoms": atoms,
           "ball_steps_per_s": atoms * n_steps / wall}
    use = re.search(r"([0-9.]+)% CPU use with", text)  # LAMMPS's CPU time over its loop time, per rank
    if use is not None and float(use[1]) > 0:
        out["cpu_s"] = wall * float(use[1]) / 100.0 * procs
        out["ball_steps_per_cpu_s"] = atoms * n_steps / out["cpu_s"]
    return out, res


YARN_DECK = Path(__file__).with_name("yarn_bpm.lmp")
BOND_COEFFS = ("kn_area", "ks_area", "ks_polar", "kn_inertia")  # Kr, Ks, Kt, Kb of bpm/rotational [N/m, N m]


def write_data(spec, folder: Path, strengths: bool = False) -> tuple[Path, Path]:
    """taichi-fibre's specimen (balls, bonds, initial velocities and spins) as a LAMMPS data file
    ``specimen.data`` and its bond coefficients ``coeffs.lmp`` in ``folder``. One bond type per
    distinct row of (Kr, Ks, Kt, Kb) of bpm/rotational = our (kn_bar A, ks_bar A, ks_bar J,
    kn_bar I), and, with ``strengths``, the bond's tensile force at failure Fcr = sigma_t A (each
    bond its own: Weibull strengths, sections that differ); otherwise, and for the shear force and
    the torques always, 1e30 (never). Under an axial pull (no shear, no moments) LAMMPS's combined
    criterion Fr / Fcr + ... >= 1 is then PFC's tensile one. Atom i + 1 is ball i. The start is
    the specimen's: its initial velocities (vel0, spin0) on the free balls, the prescribed ones on
    the held balls. LAMMPS takes each bond's rest length and orientation from the positions at the
    start of the run, as the engine does."""
    import numpy as np

    n = spec.n_balls
    columns = [spec.bond_prop[c] for c in BOND_COEFFS]
    if strengths:
        columns.append(spec.bond_prop["tensile_strength"] * spec.bond_prop["area"])
    rows = np.column_stack(columns)
    kinds, bond_type = np.unique(rows, axis=0, return_inverse=True)
    bond_type = np.asarray(bond_type).reshape(-1)
    vel = np.where(spec.fix_translation[:, None], spec.velocity, spec.vel0)
    spin = np.where(spec.fix_rotation[:, None], spec.spin, spec.spin0)
    density = spec.mass / (4.0 / 3.0 * np.pi * spec.radius**3)
    lo = spec.pos.min(axis=0) - 2 * spec.radius.max()
    hi = spec.pos.max(axis=0) + 2 * spec.radius.max()
    lines = ["taichi-fibre specimen (benchmarks/lammps.py write_data)", "",
             f"{n} atoms", "1 atom types", f"{len(spec.bonds)} bonds", f"{len(kinds)} bond types", "",
             *(f"{a:.17g} {b:.17g} {c}lo {c}hi" for a, b, c in zip(lo, hi, "xyz")), "", "Atoms # bpm/sphere", ""]
    # molecule ID 1 for every ball (the bonds define the topology)
    lines += [f"{i + 1} 1 1 {2 * spec.radius[i]:.17g} {density[i]:.17g} "
              f"{spec.pos[i, 0]:.17g} {spec.pos[i, 1]:.17g} {spec.pos[i, 2]:.17g}" for i in range(n)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} " + " ".join(f"{x:.17g}" for x in (*vel[i], *spin[i])) for i in range(n)]
    lines += ["", "Bonds", ""]
    lines += [f"{j + 1} {bond_type[j] + 1} {a + 1} {b + 1}" for j, (a, b) in enumerate(spec.bonds)]
    folder = Path(folder)
    data, coeffs = folder / "specimen.data", folder / "coeffs.lmp"
    data.write_text("\n".join(lines) + "\n")
    # Kr Ks Kt Kb, then the failure criteria Fcr Fcs Tct Tcb, then the damping (none: the local damping acts)
    coeff_lines = []
    for t, row in enumerate(kinds):
        fcr = row[4] if strengths else 1e30
        coeff_lines.append(f"bond_coeff {t + 1} " + " ".join(f"{x:.17g}" for x in row[:4])
                           + f" {fcr:.17g} 1e30 1e30 1e30 0.0 0.0 0.0 0.0\n")
    coeffs.write_text("".join(coeff_lines))
    return data, coeffs


def write_yarn(spec, scn, folder: Path) -> dict[str, str]:
    """taichi-fibre's specimen (balls, bonds, initial velocities and spins, grips) as a LAMMPS data
    file and bond coefficients (``write_data``: one bond type per distinct stiffness row: each
    strand's bonds have their own rest length, kn_bar = E_bar / L0; unbreakable); the deck's -var
    values. Atom i + 1 is ball i, so the grips keep their indices: 1..k and N-k+1..N."""
    n, k = spec.n_balls, spec.strands
    data, coeffs = write_data(spec, folder, strengths=False)
    from taichi_fibre.engine.state import pair_contacts
    import numpy as np

    pc = pair_contacts(spec.contact_prop, spec.radius, np.array([[0, 1]]))  # two balls in series
    return {"DATA": str(data), "COEFFS": str(coeffs), "K": str(k), "N": str(n),
            "LO": str(n - k + 1), "KC": repr(float(pc["kn"][0])), "KT": repr(float(pc["ks"][0])),
            "MU": repr(float(pc["friction"][0])), "DAMP": repr(scn.solver.damping),
            "SKIN": repr(0.1 * 2 * float(spec.radius.max())), "CUT": repr(3.0 * 2 * float(spec.radius.max()))}


def run_yarn(spec, scn, dt: float, steps: int, ranks: int = 1, lmp: str | None = None) -> dict:
    """The yarn deck on ``spec`` for ``steps`` steps of ``dt``: loop time, atoms, ball-steps per
    second and the pairs in contact at the end (unbonded: special_bonds excludes bonded pairs)."""
    with tempfile.TemporaryDirectory() as tmp:
        variables = {**write_yarn(spec, scn, Path(tmp)), "DT": repr(dt), "STEPS": str(steps)}
        out, res = _run_deck(YARN_DECK, variables, ranks, lmp, tmp, r"RESULT steps (\d+) contacts ([0-9.eE+-]+)")
    return {**out, "contacts": float(res[2])}


STAGES_DECK = Path(__file__).with_name("tensile_stages.lmp")
# The neighbour skin of the staged test, in ball diameters: one diameter, so that the list is rebuilt a
# few times over a test (the grip travels 2.6 D to the unretted fibre's break) rather than every
# 10 to 20 steps at 0.1 D (measured: LAMMPS's loop 1.28x faster, median of 5 pairs, with the schedule
# of branch sched). No pair of balls that are not bonded touches in an axial pull, so the list's size
# does not matter; its rebuilds do.
SKIN_DIAMETERS = 1.0


def write_stages(stages: list[dict], path: Path, n_balls: int, grip_k: int, record: Path | None = None,
                 cap_steps: int = 10**7) -> None:
    """The include file of tensile_stages.lmp: each stage (``steps``; ``grip_velocity`` [m/s], a
    3-vector; ``velocities``: the balls' velocities set as the stage starts, (n, 3), or None to keep
    LAMMPS's own) as a ``run``, the last stage run on until the first broken bond (the deck's fix
    halt) or ``cap_steps``; a halt in an earlier stage ends the test there. ``record``: a file of
    the grip's travel and pull at every step (fix ave/time; for the answers, not for the timing)."""
    free = range(grip_k, n_balls - grip_k)  # atoms (ball + 1) not held
    lines = []
    if record is not None:
        lines.append(f"fix rec all ave/time 1 1 1 v_ext v_force file {record} format ' %.17g'")
    for i, st in enumerate(stages):
        last = i == len(stages) - 1
        if i > 0:
            lines.append('if "$(v_bonds) < ${intact}" then "jump SELF stages_end"')
        if st.get("velocities") is not None:
            v = st["velocities"]
            lines += [f"set atom {b + 1} vx {v[b][0]:.17g} vy {v[b][1]:.17g} vz {v[b][2]:.17g}" for b in free]
        gx, gy, gz = (float(x) for x in st["grip_velocity"])
        lines.append(f"velocity last set {gx:.17g} {gy:.17g} {gz:.17g} units box")
        lines.append(f"run {cap_steps if last or st.get('steps') is None else int(st['steps'])}")
    lines.append("label stages_end")
    Path(path).write_text("\n".join(lines) + "\n")


def run_staged(spec, scn, dt: float, stages: list[dict], ranks: int = 1, lmp: str | None = None,
               record: bool = False, cap_steps: int = 10**7, halt: bool = True) -> dict:
    """One tensile test of ``spec`` (taichi-fibre's specimen: its balls, bonds, strengths and start) in
    LAMMPS with the grip speeds of ``stages`` (``write_stages``), to its first broken bond. Returns the
    loop time (the sum of the stages' "Loop time", LAMMPS's start-up and set-ups not in it), the whole
    process's wall time, steps, atoms, the extension at the break [m] and, with ``record``, the peak
    pull [N] and the extension at it [m] from a record of every step. ``halt`` False: no check for a
    broken bond (its cost per step out of the loop), the last stage run for ``cap_steps``."""
    import time

    import numpy as np

    lmp = lmp or find_lmp()
    if lmp is None:
        raise FileNotFoundError("LAMMPS (lmp) not found; install the bench extra: pip install -e '.[bench]'")
    k, n = spec.strands, spec.n_balls
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data, coeffs = write_data(spec, tmp, strengths=True)
        rec = tmp / "record.txt" if record else None
        write_stages(stages, tmp / "stages.lmp", n, k, rec, cap_steps)
        from taichi_fibre.engine.state import pair_contacts

        pc = pair_contacts(spec.contact_prop, spec.radius, np.array([[0, 1]]))
        x0 = spec.pos[-1]
        variables = {"DATA": str(data), "COEFFS": str(coeffs), "STAGES": str(tmp / "stages.lmp"), "K": str(k),
                     "N": str(n), "LO": str(n - k + 1), "KC": repr(float(pc["kn"][0])), "DT": repr(dt),
                     "DAMP": repr(scn.solver.damping), "SKIN": repr(SKIN_DIAMETERS * 2 * float(spec.radius.max())),
                     "CUT": repr(3.0 * 2 * float(spec.radius.max())), "NB": str(len(spec.bonds)), "HALT": "1" if halt else "0",
                     **{f"{c}0": repr(float(x)) for c, x in zip("XYZ", x0)},
                     **{f"A{c}": repr(float(a)) for c, a in zip("XYZ", spec.axis)}}
        cmd = command(lmp, STAGES_DECK, variables, ranks)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=900)
        wall = time.perf_counter() - t0
        text = proc.stdout + proc.stderr
        loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
        res = re.search(r"RESULT steps (\d+) extension ([0-9.eE+-]+) bonds ([0-9.eE+-]+)", text)
        if proc.returncode != 0 or not loops or res is None:
            tail = "\n".join(text.splitlines()[-8:])
            raise RuntimeError(f"LAMMPS failed (exit {proc.returncode}):\n{tail}")
        out = {"loop_time_s": sum(float(x[0]) for x in loops), "whole_process_wall_s": wall,
               "ranks": int(loops[0][1]), "steps": int(res[1]), "atoms": int(loops[0][3]),
               "stage_steps": [int(x[2]) for x in loops], "extension_at_break_m": float(res[2]),
               "bonds_broken": len(spec.bonds) - round(float(res[3]) / 2), "fibres": 1}
        out["ball_steps_per_s"] = out["atoms"] * out["steps"] / out["loop_time_s"]
        if rec is not None:
            rows = {}
            for line in rec.read_text().splitlines():
                if line.strip() and not line.startswith("#"):
                    step, ext, force = line.split()[:3]
                    rows[int(step)] = (float(ext), float(force))  # a step at a stage's seam: the later
            steps = sorted(rows)
            force = np.array([rows[s][1] for s in steps])
            i = int(np.argmax(force))
            out.update(max_force_N=float(force[i]), extension_at_peak_m=rows[steps[i]][0], peak_step=steps[i])
    return out


def command(lmp: str, deck: Path, variables: dict[str, str], ranks: int = 1) -> list[str]:
    """The command line that runs ``deck`` with ``variables`` on ``ranks`` ranks (mpirun beside lmp)."""
    cmd = [lmp, "-in", str(deck), "-log", "none"]
    for k, v in variables.items():
        cmd += ["-var", k, v]
    if ranks > 1:
        mpirun = str(Path(lmp).with_name("mpirun")) if Path(lmp).with_name("mpirun").exists() else "mpirun"
        cmd = [mpirun, "-np", str(ranks)] + cmd
    return cmd
