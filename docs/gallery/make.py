"""Regenerate the documentation's figures: the gallery, one figure per shipped scenario
(docs/gallery/*.png and manifest.json), and the example figures of docs/figures/.

    python docs/gallery/make.py              # from the repository root; about half an hour on 2 cores
    python docs/gallery/make.py capstan      # only the scenarios named (their stem)
    python docs/gallery/make.py figures      # only docs/figures/ (docs/figures/make.py lists them)

Each scenario in ``scenarios/`` runs with the command its blocks call for (``sweep:`` a sweep,
``calibrate:`` a calibration, ``population:`` a population of ``POPULATION_COUNT`` fibres, else
a single test), unchanged except for 100 dpi figures, in a temporary folder; its figure is copied
here as ``<stem>.png`` and ``manifest.json`` records, per scenario, the command, the figure, the
scenario file's digest, the digest of the code that draws the figures (``DRAWING_CODE``) and a
few numbers of its result. The documentation's gallery pages are built from the
manifest (``docs/hooks.py``); ``tests/test_docs.py`` fails when a scenario, or the drawing code,
changed since its figure was made.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCENARIOS = ROOT / "scenarios"
MANIFEST = HERE / "manifest.json"
DPI = 100
POPULATION_COUNT = 100
DRAWING_CODE = ("taichi_fibre/plots.py", "taichi_fibre/style.py")
# the figure each command writes, and the result keys the page quotes
FIGURES = {"run": "curve.png", "sweep": None, "calibrate": "calibration.png", "population": "histograms.png"}
FIBRE = f"from taichi_fibre import style; style.DPI = {DPI}; import taichi_fibre_cli; taichi_fibre_cli.main()"


def digest(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()


def drawing_digest() -> str:
    return digest(ROOT / p for p in DRAWING_CODE)


def command(path: Path) -> list[str]:
    """The fibre arguments that run scenario ``path`` as its blocks call for."""
    raw = yaml.safe_load(path.read_text())
    rel = str(path.relative_to(ROOT))
    if raw.get("sweep"):
        return ["sweep", rel]
    if raw.get("calibrate"):
        return ["calibrate", rel]
    from taichi_fibre.scenario import load_scenario

    if raw.get("population") or load_scenario(path).distributions():
        return ["population", rel, "--count", str(POPULATION_COUNT)]
    return ["run", rel]


def summary(out: Path, kind: str) -> dict:
    """A few numbers of the result, by command."""
    if kind == "run":
        r = json.loads((out / "result.json").read_text())["result"]
        keys = ("status", "max_force_N", "max_stress_MPa", "elongation_mm", "strain_percent", "tension_ratio",
                "capstan_ratio", "friction_coefficient", "tip_deflection_mm", "theory_tip_deflection_mm",
                "twist_rad", "theory_twist_rad", "curve_type", "steps")
        return {k: r[k] for k in keys if r.get(k) is not None}
    name = {"sweep": "sweep.json", "calibrate": "calibration.json", "population": "population.json"}[kind]
    doc = json.loads((out / name).read_text())
    return {k: v for k, v in doc.items() if k in ("fits", "calibrated", "best", "curve_types", "summary")}


def _sweep_figure(path: Path, out: Path) -> str:
    """A sweep's figure of its first output (its first figure by name when none is listed)."""
    outputs = (yaml.safe_load(path.read_text())["sweep"] or {}).get("outputs") or []
    drawn = sorted(p.name for p in out.glob("sweep_*.png"))
    first = [f"sweep_{o}.png" for o in outputs if f"sweep_{o}.png" in drawn]
    return (first or drawn)[0]


def make(path: Path, tmp: Path) -> dict:
    args = command(path)
    out = tmp / path.stem
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    print("fibre", " ".join(args), flush=True)
    subprocess.run([sys.executable, "-c", FIBRE, "--plot-format", "png", *args, "--out", str(out), "--quiet"],
                   cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
    figure = FIGURES[args[0]] or _sweep_figure(path, out)
    if not (out / figure).exists():
        raise SystemExit(f"{path.name}: `fibre {' '.join(args)}` wrote no {figure}")
    shutil.copyfile(out / figure, HERE / f"{path.stem}.png")
    return {"command": "fibre " + " ".join(args), "figure": f"{path.stem}.png", "written_as": figure,
            "scenario_sha256": digest([path]), "drawing_code_sha256": drawing_digest(),
            "result": summary(out, args[0])}


def figures_module():
    """docs/figures/make.py: the example figures' commands."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("figures_make", ROOT / "docs" / "figures" / "make.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(names: list[str]) -> int:
    paths = sorted(SCENARIOS.glob("*.yaml"))
    if names:
        paths = [p for p in paths if p.stem in names]
    old = json.loads(MANIFEST.read_text()) if MANIFEST.exists() else {"scenarios": {}}
    entries = {k: v for k, v in old.get("scenarios", {}).items() if (SCENARIOS / f"{k}.yaml").exists()}
    examples = old.get("figures")

    def save():  # after each: a long run keeps what it made
        doc = {"scenarios": dict(sorted(entries.items())), **({"figures": examples} if examples else {})}
        MANIFEST.write_text(json.dumps(doc, indent=1) + "\n")

    with tempfile.TemporaryDirectory(prefix="fibre-gallery-") as tmp:
        for path in paths:
            entries[path.stem] = make(path, Path(tmp))
            save()
        if not names or "figures" in names:
            fm = figures_module()
            made = fm.make(Path(tmp) / "figures")
            examples = {"command": "python docs/gallery/make.py figures", "files": made,
                        "inputs_sha256": digest(fm.inputs()), "drawing_code_sha256": drawing_digest()}
            save()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
