"""The example figures of the documentation (docs/figures/*.png), made with the gallery:

    python docs/gallery/make.py figures   # from the repository root; a few minutes on 2 cores

Runs the ``fibre`` commands listed in COMMANDS, unchanged except for 100 dpi
(``style.DPI``), in a temporary folder, and copies one figure of each kind here.
The lab curves for ``fibre measure`` are synthetic exports written by this script
(seeded), not measurements.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DPI = 100
MAX_BYTES = 150_000

# (fibre arguments, {figure written by the command: name here})
COMMANDS = [
    (["run", "scenarios/unretted.yaml"], {"curve.png": "curve.png"}),
    (["reproduce"], {"table3_unretted.png": "table3_unretted.png", "fig8a.png": "fig8a.png", "fig8b.png": "fig8b.png"}),
    (["calibrate", "scenarios/calibrate_unretted.yaml"], {"calibration.png": "calibration.png"}),
    (["calibrate", "scenarios/calibrate_unretted.yaml", "--two-targets"],
     {"calibration.png": "calibration_two_targets.png"}),
    (["sweep", "scenarios/sweep_length.yaml"], {"sweep_elongation_mm.png": "sweep.png"}),
    (["sweep", "scenarios/unretted.yaml", "--vary", "fibre.length=15mm,20mm,25mm,30mm",
      "--vary", "bond.modulus=9e9 Pa,9.5e9 Pa,1.02e10 Pa,1.05e10 Pa,1.1e10 Pa", "--outputs", "elongation_mm"],
     {"sweep_elongation_mm.png": "sweep_heatmap.png"}),
    (["sweep", "scenarios/sweep_twist_friction.yaml"], {"sweep_modulus_GPa.png": "sweep_twist_modulus.png"}),
    (["sweep", "scenarios/sweep_twist_friction_strength.yaml"], {"sweep_max_stress_MPa.png": "sweep_twist_strength.png"}),
    (["population", "scenarios/population_unretted.yaml", "--count", "200"],
     {"histograms.png": "histograms.png", "weibull.png": "weibull.png"}),
    # crimped fibres, so that panels (a) and (b) both have curves (a single strand is never gradual)
    (["population", "scenarios/population_unretted.yaml", "--count", "100",
      "--set", "fibre.crimp={amplitude: 0.2 mm, wavelength: 5 mm}"], {"curves.png": "curve_types.png"}),
    (["measure", "{lab}/samples.csv"], {"curves.png": "measure_curves.png"}),
]

# the command line, with figures at DPI (everything else as `fibre` does it)
FIBRE = f"from taichi_fibre import style; style.DPI = {DPI}; import taichi_fibre_cli; taichi_fibre_cli.main()"


def synthetic_lab(folder: Path, seed: int = 2014) -> Path:
    """A sample table and tester exports of two groups (Table 1-like spreads, seeded): linear or
    polynomial rises to a sudden break, and a few gradual failures."""
    rng = np.random.default_rng(seed)
    lines = ["id,group,mass (mg),length (mm)"]
    for group, tex, load, elong, n in (("unretted", 139, 31.6, 0.88, 8), ("retted", 107, 24.5, 0.80, 6)):
        for i in range(n):
            sid = f"{group[0]}{i + 1:02d}"
            lines.append(f"{sid},{group},{max(40.0, rng.normal(tex, 30)) * 45e-3:.4g},45")
            f_max = max(8.0, rng.normal(load, 7.0))
            e_max = max(0.35, rng.normal(elong, 0.2))
            e = np.linspace(0.0, e_max, 120)
            bend = rng.uniform(0.0, 0.6)          # 0: linear rise, > 0: polynomial
            f = f_max * ((1 - bend) * e / e_max + bend * (e / e_max) ** 2)
            if i % 4 == 3:                       # gradual failure: the load falls in steps
                tail_e = e_max + np.linspace(0.01, 0.25, 40)
                tail_f = f_max * np.clip(1 - np.floor(np.linspace(0, 4, 40)) * 0.3, 0.0, None)
            else:
                tail_e, tail_f = np.array([e_max * 1.002]), np.array([0.0])
            e, f = np.concatenate([e, tail_e]), np.concatenate([f, tail_f])
            f = np.clip(f + rng.normal(0.0, 0.05, len(f)), 0.0, None)
            (folder / f"{sid}.csv").write_text("extension (mm),load (N)\n"
                                               + "".join(f"{a:.5f},{b:.4f}\n" for a, b in zip(e, f)))
    (folder / "samples.csv").write_text("\n".join(lines) + "\n")
    return folder / "samples.csv"


def inputs() -> list[Path]:
    """What the figures are made from besides the drawing code: this script, the scenarios its
    commands run and the paper's packaged data (``fibre reproduce``)."""
    used = sorted({ROOT / a for args, _ in COMMANDS for a in args if a.startswith("scenarios/")})
    return [Path(__file__).resolve(), *used, ROOT / "taichi_fibre" / "data" / "sadek2014.yaml"]


def make(tmp: Path) -> list[str]:
    """Run COMMANDS in ``tmp`` and copy their figures here; the figures' names."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    lab = tmp / "lab"
    lab.mkdir(parents=True)
    synthetic_lab(lab)
    made = []
    for k, (args, figures) in enumerate(COMMANDS):
        out = tmp / f"out{k}"
        args = [a.replace("{lab}", str(lab)) for a in args] + ["--out", str(out)]
        print("fibre", " ".join(args[:-2]), flush=True)
        subprocess.run([sys.executable, "-c", FIBRE, "--plot-format", "png", *args], cwd=ROOT, env=env,
                       check=True, stdout=subprocess.DEVNULL)
        for src, dst in figures.items():
            shutil.copyfile(out / src, HERE / dst)
            size = (HERE / dst).stat().st_size
            print(f"  docs/figures/{dst}: {size / 1000:.0f} kB")
            if size > MAX_BYTES:
                raise SystemExit(f"docs/figures/{dst} is larger than {MAX_BYTES / 1000:.0f} kB")
            made.append(dst)
    return made


if __name__ == "__main__":
    sys.exit("the figures are made with the gallery: python docs/gallery/make.py figures")
