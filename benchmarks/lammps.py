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
    cmd = [lmp, "-in", str(deck), "-log", "none"]
    for k, v in variables.items():
        cmd += ["-var", k, v]
    if ranks > 1:
        mpirun = str(Path(lmp).with_name("mpirun")) if Path(lmp).with_name("mpirun").exists() else "mpirun"
        cmd = [mpirun, "-np", str(ranks)] + cmd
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


def write_yarn(spec, scn, folder: Path) -> dict[str, str]:
    """taichi-fibre's specimen (balls, bonds, initial velocities and spins, grips) as a LAMMPS data
    file and bond coefficients (one bond type per distinct stiffness row: each strand's bonds have
    their own rest length, kn_bar = E_bar / L0); the deck's -var values. LAMMPS takes each bond's
    rest length and orientation from the positions at the start of the run, as the engine does.
    Atom i + 1 is ball i, so the grips keep their indices: 1..k and N-k+1..N."""
    import numpy as np

    n, k = spec.n_balls, spec.strands
    rows = np.column_stack([spec.bond_prop[c] for c in BOND_COEFFS])
    kinds, bond_type = np.unique(rows, axis=0, return_inverse=True)
    vel = np.where(spec.fix_translation[:, None], spec.velocity, spec.vel0)
    spin = np.where(spec.fix_rotation[:, None], spec.spin, spec.spin0)
    density = spec.mass / (4.0 / 3.0 * np.pi * spec.radius**3)
    lo = spec.pos.min(axis=0) - 2 * spec.radius.max()
    hi = spec.pos.max(axis=0) + 2 * spec.radius.max()
    strand_of = np.zeros(n, dtype=int)  # molecule ID: 1 (the bonds define the topology)
    lines = ["taichi-fibre specimen (benchmarks/lammps.py write_yarn)", "",
             f"{n} atoms", "1 atom types", f"{len(spec.bonds)} bonds", f"{len(kinds)} bond types", "",
             *(f"{a:.17g} {b:.17g} {c}lo {c}hi" for a, b, c in zip(lo, hi, "xyz")), "", "Atoms # bpm/sphere", ""]
    lines += [f"{i + 1} {strand_of[i] + 1} 1 {2 * spec.radius[i]:.17g} {density[i]:.17g} "
              f"{spec.pos[i, 0]:.17g} {spec.pos[i, 1]:.17g} {spec.pos[i, 2]:.17g}" for i in range(n)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} " + " ".join(f"{x:.17g}" for x in (*vel[i], *spin[i])) for i in range(n)]
    lines += ["", "Bonds", ""]
    lines += [f"{j + 1} {bond_type[j] + 1} {a + 1} {b + 1}" for j, (a, b) in enumerate(spec.bonds)]
    folder = Path(folder)
    (folder / "yarn.data").write_text("\n".join(lines) + "\n")
    # Kr Ks Kt Kb, then the failure criteria (never: break no) and the damping (none: the local damping acts)
    (folder / "coeffs.lmp").write_text("".join(
        f"bond_coeff {t + 1} " + " ".join(f"{x:.17g}" for x in row) + " 1e30 1e30 1e30 1e30 0.0 0.0 0.0 0.0\n"
        for t, row in enumerate(kinds)))
    from taichi_fibre.engine.state import pair_contacts

    pc = pair_contacts(spec.contact_prop, spec.radius, np.array([[0, 1]]))  # two balls in series
    return {"DATA": str(folder / "yarn.data"), "COEFFS": str(folder / "coeffs.lmp"), "K": str(k), "N": str(n),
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
