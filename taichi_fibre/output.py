"""What ``fibre run`` writes into its results folder (see ``folders`` for the folder's rules) and its
checkpoints, the provenance kept beside every result, and the checked reading of saved state for
--resume. Each study writes its own files and reads them back (``sweep``, ``calibration``,
``population``, ``reproduce``, ``measure``)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, create_model

from . import __version__
from .errors import FibreError
from .results import atomic_write, curve_csv, to_json
from .scenario import Scenario, resolved
from . import kinds
from .folders import read_json
from .results import Result, STATUSES


class Saved(BaseModel):
    """A document this tool saved, read back: extra keys allowed, no NaN or infinity."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)


def saved_result():
    """A schema of a saved Result (``Result.as_dict``): its fields with their types, extras allowed."""
    import dataclasses
    import typing

    from pydantic import Field

    hints = typing.get_type_hints(Result)
    fields = {f.name: (hints[f.name], ... if f.default is dataclasses.MISSING else f.default)
              for f in dataclasses.fields(Result) if f.name not in ("curve", "extra")}
    fields.update(status=(Literal[STATUSES], ...), n_balls=(int, Field(ge=2)),
                  steps=(int, Field(ge=0)), broken_bonds=(int, Field(ge=0)))
    return create_model("SavedResult", __base__=Saved, **fields)


def read_saved(path: Path, **fields) -> dict[str, Any]:
    """A JSON document this tool wrote, read back for --resume and checked against a schema.

    ``fields``: the schema's fields as pydantic takes them (``points=(list[saved_result()], ...)``),
    other keys allowed. A file that is not JSON or does not fit is a FibreError naming the file and
    the field, never used as it is.
    """
    from pydantic import ValidationError

    path = Path(path)
    doc = read_json(path, "it cannot be resumed from, use --force to start again")
    try:
        checked = create_model("Saved", __base__=Saved, **fields).model_validate(doc)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "(document)"
        raise FibreError(f"{path}: {where}: {err['msg']}; the saved run cannot be resumed, "
                         f"use --force to start again") from None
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

    from .engine import runtime  # here, not above: --version reads git_revision from this module, engine-free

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


def run_doc(result, scn: Scenario, plan) -> dict:
    """A run's result.json (what ``fibre run --json`` prints): the result, its plan, its provenance."""
    return {"result": result.as_dict(), "plan": plan.as_dict(), "provenance": provenance(scn.seed)}


def write_run(out: Path, result, scn: Scenario, plan, plot: bool = True, measured: dict | None = None) -> dict:
    """result.json, curve.csv, curve.png (``measured`` curves overlaid) and scenario.resolved.yaml in ``out``;
    the document result.json holds (``run_doc``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = run_doc(result, scn, plan)
    atomic_write(out / "result.json", to_json(doc))
    atomic_write(out / "curve.csv", curve_csv(result.curve))
    write_resolved(out, scn)

    kind = kinds.get(result.kind)
    if plot and kind.plots_curve:
        from . import plots  # only a run that draws imports the figures' module (and matplotlib)

        plots.draw(out / "curve.png", lambda: plots.RUN_FIGURES[kind.figure](result, measured=measured))
    return doc
