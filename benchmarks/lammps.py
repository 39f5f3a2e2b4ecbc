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
    lmp = lmp or find_lmp()
    if lmp is None:
        raise FileNotFoundError("LAMMPS (lmp) not found; install the bench extra: pip install -e '.[bench]'")
    cmd = [lmp, "-in", str(DECK), "-log", "none"]
    for k, v in deck_variables(scn, plan, n_side, velocity, steps, halt).items():
        cmd += ["-var", k, v]
    if ranks > 1:
        mpirun = str(Path(lmp).with_name("mpirun")) if Path(lmp).with_name("mpirun").exists() else "mpirun"
        cmd = [mpirun, "-np", str(ranks)] + cmd
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=900)
    text = out.stdout + out.stderr
    loop = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    res = re.search(r"RESULT steps (\d+) extension ([0-9.eE+-]+)", text)
    if out.returncode != 0 or loop is None or res is None:
        tail = "\n".join(text.splitlines()[-5:])
        raise RuntimeError(f"LAMMPS failed (exit {out.returncode}):\n{tail}")
    wall, procs, n_steps, atoms = float(loop[1]), int(loop[2]), int(loop[3]), int(loop[4])
    return {"loop_time_s": wall, "ranks": procs, "steps": n_steps, "atoms": atoms,
            "fibres": n_side * n_side, "extension_m": float(res[2]),
            "ball_steps_per_s": atoms * n_steps / wall}
