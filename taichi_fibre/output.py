"""Output folders: refuse to overwrite without force, write every file atomically,
and keep the resolved scenario, package version, seed and backend beside the results."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from . import __version__
from .errors import FibreError
from .results import atomic_write, curve_csv, to_json
from .scenario import Scenario, resolved


def check_out_dir(out: Path, force: bool) -> Path:
    """Fail before any work if ``out`` already holds results and ``force`` is not set."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FibreError(f"{out}: --out exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise FibreError(f"{out}: results folder exists and is not empty; use --force to overwrite it")
    return out


def provenance(seed: int | None = None) -> dict[str, Any]:
    from .engine import runtime

    rt = runtime.current()
    return {"package": "taichi-fibre", "version": __version__, "seed": seed,
            "backend": rt.arch if rt else None, "precision": rt.precision if rt else None}


def write_resolved(out: Path, scn: Scenario, name: str = "scenario.resolved.yaml") -> None:
    doc = {"provenance": provenance(scn.seed), **resolved(scn)}
    atomic_write(Path(out) / name, yaml.safe_dump(doc, sort_keys=False))


def write_run(out: Path, result, scn: Scenario, plan, plot: bool = True) -> list[Path]:
    """result.json, curve.csv, curve.png and scenario.resolved.yaml in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"result": result.as_dict(), "plan": plan.as_dict(), "provenance": provenance(scn.seed)}
    atomic_write(out / "result.json", to_json(doc))
    atomic_write(out / "curve.csv", curve_csv(result.curve))
    write_resolved(out, scn)
    files = [out / "result.json", out / "curve.csv", out / "scenario.resolved.yaml"]
    if plot and result.kind == "tensile":
        from . import plots

        plots.load_extension(result, out / "curve.png")
        files.append(out / "curve.png")
    return files
