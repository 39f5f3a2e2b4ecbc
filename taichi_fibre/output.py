"""What each command writes into its results folder (see ``folders`` for the folder's rules),
the saved state read back for --resume, and the provenance kept beside every result."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, create_model

from . import __version__
from .errors import FibreError
from .results import atomic_write, curve_csv, to_json
from .scenario import Scenario, resolved


class _Saved(BaseModel):
    model_config = ConfigDict(extra="allow", allow_inf_nan=False)


def _result_model():
    """A schema of a saved Result (``Result.as_dict``): its fields with their types, extras allowed."""
    import dataclasses
    import typing

    from .results import Result

    from pydantic import Field

    from .results import STATUSES

    hints = typing.get_type_hints(Result)
    fields = {f.name: (hints[f.name], ... if f.default is dataclasses.MISSING else f.default)
              for f in dataclasses.fields(Result) if f.name not in ("curve", "extra")}
    fields.update(status=(Literal[STATUSES], ...), n_balls=(int, Field(ge=2)),
                  steps=(int, Field(ge=0)), broken_bonds=(int, Field(ge=0)))
    return create_model("SavedResult", __base__=_Saved, **fields)


class _SavedRow(_Saved):
    values: dict[str, float]
    simulated_elongation_mm: float
    simulated_max_stress_MPa: float
    relative_error_percent: float
    stress_error_percent: float | None = None


def read_saved(path: Path, schema: str) -> dict[str, Any]:
    """A JSON document this tool wrote, read back for --resume and checked against its schema.

    ``schema``: "sweep" (points: saved results), "calibration" (evaluated: candidate rows) or
    "population" (count, seed, done: saved results by fibre index). A file that is not JSON or
    does not fit is a FibreError naming the file and the field, never used as it is.
    """
    from pydantic import ValidationError

    from .folders import read_json

    path = Path(path)
    doc = read_json(path, "it cannot be resumed from, use --force to start again")
    result = _result_model()
    models = {
        "sweep": create_model("SavedSweep", __base__=_Saved, points=(list[result], ...)),
        "calibration": create_model("SavedCalibration", __base__=_Saved, evaluated=(list[_SavedRow], ...)),
        "population": create_model("SavedPopulation", __base__=_Saved, count=(int, ...), seed=(int, ...),
                                   done=(dict[int, result], {})),
    }
    try:
        checked = models[schema].model_validate(doc)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "(document)"
        raise FibreError(f"{path}: {where}: {err['msg']}; the saved run cannot be resumed, "
                         f"use --force to start again") from None
    if schema == "population" and any(not 0 <= i < checked.count for i in checked.done):
        raise FibreError(f"{path}: done: fibre index out of range 0..{checked.count - 1}; "
                         f"use --force to start again")
    return checked.model_dump()


CHECKPOINT = "checkpoint.npz"


def checkpoint_bytes(batch) -> bytes:
    """A batch's whole state as an .npz file (``fibre run --checkpoint-every``)."""
    import io

    import numpy as np

    buf = io.BytesIO()
    np.savez(buf, **batch.state())
    return buf.getvalue()


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The arrays of a checkpoint written by ``checkpoint_bytes``; a FibreError if it cannot be read."""
    import zipfile

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise FibreError(f"{path}: the checkpoint cannot be read ({exc.__class__.__name__}); "
                         f"use --force to start again") from None


def provenance(seed: int | None = None) -> dict[str, Any]:
    """Where a result comes from, kept beside it in every JSON document and report.

    The command line (``sys.argv``), the date (ISO 8601, local time with its
    offset), this package's version and, for a git checkout, its commit (and
    whether the working tree had changes), the versions of Python, NumPy and
    Taichi (read from the installed metadata: Taichi is not imported), the
    platform, the Taichi backend, precision, kernels and CPU threads of this
    process's runtime (None before ``init``), and the seed.
    """
    import datetime
    import os
    import platform
    import sys

    import numpy as np

    from .engine import runtime

    rt = runtime.current()
    threads = None
    if rt is not None and rt.arch in ("x64", "arm64"):  # the CPU: the cap asked for, else every core
        threads = rt.threads or os.cpu_count()
    return {"package": "taichi-fibre", "version": __version__, "git": git_revision(),
            "command": list(sys.argv),
            "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "python": platform.python_version(), "numpy": np.__version__, "taichi": _installed_version("taichi"),
            "platform": platform.platform(), "seed": seed,
            "backend": rt.arch if rt else None, "precision": rt.precision if rt else None,
            "kernels": rt.backend if rt else None,  # "aot": the saved module via the C API, "jit": Taichi's front end
            "threads": threads}


def provenance_markdown(prov: dict[str, Any]) -> list[str]:
    """A report's "Provenance" section: ``provenance()`` as a Markdown list."""
    import shlex

    git = prov.get("git")
    rows = [("command", f"`{shlex.join(prov['command'])}`" if prov.get("command") else None),
            ("date", prov.get("date")),
            ("taichi-fibre", prov.get("version")),
            ("git commit", (git["commit"] + (" (with local changes)" if git.get("dirty") else "")) if git else None),
            ("Python, NumPy, Taichi", f"{prov.get('python')}, {prov.get('numpy')}, {prov.get('taichi')}"),
            ("platform", prov.get("platform")),
            ("backend", f"{prov.get('backend')} ({prov.get('kernels')} kernels, {prov.get('precision')}), "
                        f"{prov.get('threads') or '-'} threads" if prov.get("backend") else None),
            ("seed", prov.get("seed"))]
    return ["## Provenance", ""] + [f"- {k}: {v}" for k, v in rows if v is not None] + [""]


def _installed_version(dist: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


_GIT: dict[str, Any] = {}


def git_revision() -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` when this package runs from a git checkout, else None.

    Only a ``.git`` beside the package's folder counts (an installed copy in a
    site-packages inside some other repository has none). Asks ``git`` (2 s at
    most); without git, reads ``.git/HEAD`` and the refs it names (``dirty``
    is then None). Never fails: anything unexpected gives None. Cached per process.
    """
    if "value" not in _GIT:
        try:
            _GIT["value"] = _git_revision(Path(__file__).resolve().parents[1])
        except Exception:  # provenance must never stop a command
            _GIT["value"] = None
    return _GIT["value"]


def _git_revision(root: Path) -> dict[str, Any] | None:
    import os
    import re
    import subprocess

    if not (root / ".git").exists():
        return None
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}  # this checkout, not the caller's
    try:
        def git(*args):
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=2,
                                  env=env, stdin=subprocess.DEVNULL)

        head = git("rev-parse", "HEAD")
        if head.returncode == 0 and re.fullmatch(r"[0-9a-f]{40,64}", head.stdout.strip()):
            status = git("status", "--porcelain", "--untracked-files=no")
            return {"commit": head.stdout.strip(),
                    "dirty": bool(status.stdout.strip()) if status.returncode == 0 else None}
    except (OSError, subprocess.SubprocessError):
        pass
    commit = _read_head(root / ".git")
    return {"commit": commit, "dirty": None} if commit else None


def _read_head(dotgit: Path) -> str | None:
    """The commit of HEAD read from the files: ``.git`` a folder or a ``gitdir:`` file (a worktree)."""
    import re

    if dotgit.is_file():
        text = dotgit.read_text(encoding="utf-8", errors="replace").strip()
        if not text.startswith("gitdir:"):
            return None
        gitdir = Path(text[len("gitdir:"):].strip())
        dotgit = gitdir if gitdir.is_absolute() else dotgit.parent / gitdir
    head = (dotgit / "HEAD").read_text(encoding="utf-8", errors="replace").strip()
    sha = re.compile(r"[0-9a-f]{40,64}")
    if sha.fullmatch(head):
        return head
    if not head.startswith("ref:"):
        return None
    ref = head[len("ref:"):].strip()
    common = dotgit
    if (dotgit / "commondir").is_file():  # a worktree: its refs live in the main repository
        common = (dotgit / (dotgit / "commondir").read_text(encoding="utf-8").strip()).resolve()
    for base in (dotgit, common):
        if (base / ref).is_file():
            value = (base / ref).read_text(encoding="utf-8", errors="replace").strip()
            return value if sha.fullmatch(value) else None
    packed = common / "packed-refs"
    if packed.is_file():
        for line in packed.read_text(encoding="utf-8", errors="replace").splitlines():
            parts = line.split()
            if len(parts) == 2 and parts[1] == ref and sha.fullmatch(parts[0]):
                return parts[0]
    return None


def write_resolved(out: Path, scn: Scenario, name: str = "scenario.resolved.yaml") -> None:
    doc = {"provenance": provenance(scn.seed), **resolved(scn)}
    atomic_write(Path(out) / name, yaml.safe_dump(doc, sort_keys=False))


def write_run(out: Path, result, scn: Scenario, plan, plot: bool = True, measured: dict | None = None) -> None:
    """result.json, curve.csv, curve.png (``measured`` curves overlaid) and scenario.resolved.yaml in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"result": result.as_dict(), "plan": plan.as_dict(), "provenance": provenance(scn.seed)}
    atomic_write(out / "result.json", to_json(doc))
    atomic_write(out / "curve.csv", curve_csv(result.curve))
    write_resolved(out, scn)
    if plot and result.kind == "tensile":
        from . import plots

        plots.save(plots.curve_figure(result, measured=measured), out / "curve.png")


def write_calibration(out: Path, cal, scn: Scenario) -> None:
    """calibration.json, calibration.csv and calibration.png (simulated elongation against the parameter)."""
    from . import plots
    from .results import csv_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = calibration_doc(cal)
    doc["provenance"] = provenance(scn.seed)
    atomic_write(out / "calibration.json", to_json(doc))
    cols = [*cal.parameters, "round", "measured_elongation_mm", "simulated_elongation_mm",
            "simulated_max_stress_MPa", "relative_error_percent"]
    rows = []
    for k, rnd in enumerate(cal.rounds):
        for row in rnd:
            rows.append([*(row.values[p] for p in cal.parameters), k, cal.measured_elongation_m * 1e3,
                         row.simulated_elongation_m * 1e3, row.simulated_max_stress_Pa * 1e-6,
                         row.relative_error_percent])
    atomic_write(out / "calibration.csv", csv_text(cols, rows))
    write_resolved(out, scn)
    plots.save(plots.calibration_figure(cal, scn.name), out / "calibration.png")


def calibration_row(r) -> dict[str, Any]:
    return {"values": r.values, "simulated_elongation_mm": r.simulated_elongation_m * 1e3,
            "simulated_max_stress_MPa": r.simulated_max_stress_Pa * 1e-6,
            "relative_error_percent": r.relative_error_percent,
            **({"stress_error_percent": r.stress_error_percent} if r.stress_error_percent is not None else {})}


def write_partial_calibration(out: Path, rows, scn: Scenario) -> None:
    """An interrupted calibration: every candidate evaluated so far, for --resume."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"partial": True, "evaluated": [calibration_row(r) for r in rows], "provenance": provenance(scn.seed)}
    atomic_write(out / "calibration.json", to_json(doc))
    write_resolved(out, scn)


def calibration_doc(cal) -> dict[str, Any]:
    row = calibration_row
    doc: dict[str, Any] = {
        "mode": cal.mode, "parameters": cal.parameters, "calibrated": cal.calibrated,
        "relative_error_percent": cal.best.relative_error_percent,
        "measured_elongation_mm": cal.measured_elongation_m * 1e3,
        "measured_max_stress_MPa": cal.measured_max_stress_Pa * 1e-6,
        "tolerance_percent": cal.tolerance_percent,
    }
    if cal.best.stress_error_percent is not None:
        doc["stress_error_percent"] = cal.best.stress_error_percent
    if cal.mode == "grid":
        doc["rows"] = [row(r) for r in cal.rows]
    else:
        doc["rounds"] = [[row(r) for r in rnd] for rnd in cal.rounds]
    doc["partial"] = False
    doc["evaluated"] = [row(r) for r in cal.rows]
    return doc


def write_sweep(out: Path, sweep, scn: Scenario, missing: list[str] | None = None) -> None:
    """sweep.csv, sweep.json and one plot per output: against the parameter (with the fitted line when
    there is one) when one number varies, a heat map over a full grid of two.

    With ``missing`` (an interrupted sweep) the files hold the completed points
    and sweep.json says ``partial: true`` and which points are missing.
    """
    from . import plots
    from .results import csv_text
    from .sweep import display

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = sweep.rows()
    cols = list(rows[0]) if rows else ["name"]
    atomic_write(out / "sweep.csv", csv_text(cols, [[r[c] for c in cols] for r in rows]))
    doc = {**sweep_doc(sweep), "partial": bool(missing), "missing": missing or [], "provenance": provenance(scn.seed)}
    atomic_write(out / "sweep.json", to_json(doc))
    write_resolved(out, scn)
    if missing or not rows:
        return
    from .style import name as display_name
    from .style import parameter

    numeric = [p for p in sweep.paths if all(p in pt.params for pt in sweep.points)]
    plotted = [o for o in sweep.outputs  # text outputs (failure_mode, curve_type) are tabulated only
               if all(v is None or isinstance(v, (int, float)) and not isinstance(v, bool)
                      for v in (r.as_dict().get(o) for r in sweep.results))]
    if len(sweep.paths) == 1 and numeric:
        path = sweep.paths[0]
        x = [pt.params[path] for pt in sweep.points]
        for name in plotted:
            y = [r.as_dict()[name] for r in sweep.results]
            fit = sweep.fits.get(name)
            fig = plots.sweep_figure(path, x, y, name, f"{scn.name}: {display_name(name)} against {parameter(path)[0]}",
                                     fit=fit.__dict__ if fit else None, fit_factor=display(path, 1.0)[0])
            plots.save(fig, out / f"sweep_{name}.png")
    elif len(sweep.paths) == 2 and len(numeric) == 2:
        grid = [(pt.params[numeric[0]], pt.params[numeric[1]]) for pt in sweep.points]
        xs, ys = {g[0] for g in grid}, {g[1] for g in grid}
        if len(set(grid)) == len(grid) == len(xs) * len(ys):  # a full cartesian grid: one heat map per output
            for name in plotted:
                values = {g: r.as_dict()[name] for g, r in zip(grid, sweep.results)}
                fig = plots.heatmap_figure((numeric[0], numeric[1]), [g[0] for g in grid], [g[1] for g in grid],
                                           values, name,
                                           f"{scn.name}: {display_name(name)} over {parameter(numeric[0])[0]} "
                                           f"and {parameter(numeric[1])[0]}")
                plots.save(fig, out / f"sweep_{name}.png")


def sweep_doc(sweep) -> dict[str, Any]:
    from .sweep import display

    points = []
    for pt, r in zip(sweep.points, sweep.results):
        params = {p: {"value": display(p, v)[0], "unit": display(p, v)[1], "si": v} for p, v in pt.params.items()}
        points.append({"parameters": params, **r.as_dict()})
    return {"parameters": sweep.paths, "points": points,
            "fit": {k: {"slope": f.slope, "intercept": f.intercept, "r2": f.r2} for k, f in sweep.fits.items()}}


def _md_value(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_reproduction(out: Path, rep) -> None:
    """report.md (tables: paper, ours, difference; figures) and reproduce.json."""
    from . import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prov = provenance()
    atomic_write(out / "reproduce.json", to_json({**rep.as_dict(), "provenance": prov}))
    from .style import spread_percent

    for fibre in ("unretted", "retted"):
        plots.save(plots.table3_figure(fibre, rep.series[f"table3_{fibre}"]), out / f"table3_{fibre}.png")
    plots.save(plots.fig8a_figure(rep.series["fig8a"]), out / "fig8a.png")
    plots.save(plots.fig8b_figure(rep.series["fig8b"]), out / "fig8b.png")
    lines = ["# Sadek et al. (2014) reproduced with taichi-fibre", "",
             f"taichi-fibre {__version__}. Paper values from the packaged reference data; ours from the physics.", ""]
    for t in rep.tables:
        lines += [f"## {t.title}", ""]
        header = [*t.columns, "paper", "ours", "difference"]
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "---|" * len(header))
        for row in t.rows:
            lines.append("| " + " | ".join(_md_value(row.get(c)) for c in header) + " |")
        lines.append("")
        lines += [f"_{n}_" for n in t.notes] + [""]
    lines += ["## Checks", ""] + [f"- {k}: {'pass' if v else 'FAIL'}" for k, v in rep.checks.items()] + [""]
    ext = plots.FORMAT
    spread = spread_percent(rep.series["fig8b"]["ours"])
    lines += ["## Figures", "",
              f"![Table 3 unretted](table3_unretted.{ext}) ![Table 3 retted](table3_retted.{ext})", "",
              "Table 3: simulated elongation at the measured maximum stress and its relative error (Eq. 4) against "
              "the bond modulus, the paper's values (open squares, hatched bars) beside ours.", "",
              f"![Figure 8a](fig8a.{ext}) ![Figure 8b](fig8b.{ext})", "",
              "Figure 8a: elongation against fibre length, with the paper's range and mean strain. "
              f"Figure 8b: elongation against fibre diameter, flat within {spread:.2g} % (max - min over mean), "
              "drawn on a range of the mean +- 10 % so that rounding does not look like a trend.", ""]
    lines += provenance_markdown(prov)
    atomic_write(out / "report.md", "\n".join(lines))


def write_measurement(out: Path, m) -> None:
    """samples.csv, summary.json, summary.csv and curves.png (each group's curves overlaid)."""
    from .measure import PROPERTIES, samples_rows
    from .results import csv_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols, rows = samples_rows(m)
    atomic_write(out / "samples.csv", csv_text(cols, rows))
    atomic_write(out / "summary.json", to_json({**m.summary(), "provenance": provenance()}))
    srows = []
    for g, props in m.groups.items():
        for p in PROPERTIES:
            t = m.ttests.get(p, {})
            srows.append([g, p, props[p]["mean"], props[p]["sd"], props[p]["n"], t.get("t"), t.get("p"),
                          t.get("significant")])
    atomic_write(out / "summary.csv", csv_text(["group", "property", "mean", "sd", "n", "t", "p", "significant"], srows))
    from . import plots

    plots.save(plots.measured_curves_figure(m), out / "curves.png")


def population_doc(pop) -> dict[str, Any]:
    from .population import paper_curve_fractions, table1_comparison

    return {"count": pop.count, "seed": pop.seed, "reference": pop.reference, "stats": pop.stats,
            "table1": table1_comparison(pop), "curve_types": pop.curve_fractions,
            "paper_curve_types": paper_curve_fractions(pop), "weibull_strength": pop.weibull,
            "wall_time_s": pop.wall_time_s, "partial": False}


def population_rows(drawn, rows: dict[int, dict]) -> tuple[list[str], list[list[Any]]]:
    """One row per finished fibre (``rows`` by fibre index), its drawn values first."""
    keys = ["max_force_N", "max_stress_MPa", "strain_percent", "elongation_mm", "work_of_rupture_mJ",
            "modulus_GPa", "modulus_cN_per_tex", "failure_mode", "broken_bonds", "curve_type", "status"]
    cols = ["fibre", "seed", "diameter_m", "bond_modulus_Pa", "bond_tensile_strength_Pa"] + keys
    out = []
    for d in drawn:
        r = rows.get(d["fibre"])
        if r is None:
            continue
        out.append([d["fibre"], d["seed"], d["fibre.diameter"], d["bond.modulus"], d["bond.tensile_strength"]]
                   + [r.get(k) for k in keys])
    return cols, out


def write_population(out: Path, pop) -> None:
    """population.csv (one row per fibre, drawn parameters and results), population.json, histograms.png
    (Table 1's properties), weibull.png (Weibull plot of the strengths), curves.png (curve types, Figure 4)."""
    from . import plots
    from .results import csv_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols, rows = population_rows(pop.drawn, dict(enumerate(pop.results)))
    atomic_write(out / "population.csv", csv_text(cols, rows))
    atomic_write(out / "population.json", to_json({**population_doc(pop), "provenance": provenance(pop.seed)}))
    write_resolved(out, pop.scenario)
    plots.save(plots.histograms_figure(pop), out / "histograms.png")
    plots.save(plots.weibull_figure(pop), out / "weibull.png")
    plots.save(plots.curve_types_figure(pop), out / "curves.png")


def write_partial_population(out: Path, scn: Scenario, count: int, seed: int, rows, drawn) -> None:
    from .results import csv_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols, table = population_rows(drawn, rows)
    atomic_write(out / "population.csv", csv_text(cols, table))
    doc = {"count": count, "seed": seed, "partial": True, "done": {str(i): r for i, r in rows.items()},
           "provenance": provenance(seed)}
    atomic_write(out / "population.json", to_json(doc))
    write_resolved(out, scn)
