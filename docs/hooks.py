"""MkDocs hook: the pages generated from the code, never written twice.

- ``reference/scenario.md``: every scenario field, from the pydantic schema (its quantity and SI
  unit, default, range and description);
- ``reference/commands.md``: every command and option, from the Typer app;
- ``reference/results.md``: every result key and curve column, with its name and unit;
- ``reference/api.md``: the public Python API (``taichi_fibre._API``), from the docstrings
  (mkdocstrings);
- ``gallery/``: one page per shipped scenario, from the scenario file and ``gallery/manifest.json``
  (its figure made by ``python docs/gallery/make.py``);
- ``contributing.md`` and ``architecture.md``: CONTRIBUTING.md and ARCHITECTURE.md as they are.

``tests/test_docs.py`` calls these functions to check that nothing the code has is missing.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
GALLERY = ROOT / "docs" / "gallery"


# ---------------------------------------------------------------- scenario fields
def _section_models(annotation) -> list:
    """The pydantic models an annotation holds (``Fibre``, ``Interface | Literal['none'] | None``)."""
    import typing

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [a for arg in typing.get_args(annotation) for a in _section_models(arg)]


def _bounds(info) -> str:
    words = []
    for m in info.metadata:
        for attr, sign in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
            value = getattr(m, attr, None)
            if value is not None:
                words.append(f"{sign} {value:g}" if isinstance(value, float) else f"{sign} {value}")
    return ", ".join(words)


def _default(info, kind: str | None) -> str:
    from pydantic_core import PydanticUndefined

    from taichi_fibre import units

    value = info.default
    if value is PydanticUndefined:
        return "required"
    if info.default_factory is not None:
        value = info.default_factory()
    if value is None:
        return "none"
    if kind in units.SHOWN and isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{units.display(float(value), kind):.6g} {units.SHOWN[kind][0]}"
    if hasattr(value, "model_dump"):
        return "(section)"
    return str(value)


def scenario_fields() -> list[dict]:
    """Every field of the scenario schema, depth first: path, quantity, SI unit, default, range, description."""
    from taichi_fibre import scenario, units

    rows = []

    def walk(model, prefix: str):
        for name, info in model.model_fields.items():
            path = f"{prefix}{name}"
            subs = _section_models(info.annotation)
            try:
                kind = scenario.quantity_kind(path)
            except Exception:
                kind = None
            unit = units.KINDS[kind][0] if kind in units.KINDS else ""
            rows.append({"path": path, "quantity": kind or "", "unit": unit, "default": _default(info, kind),
                         "range": _bounds(info), "description": (info.description or "").replace("\n", " "),
                         "section": bool(subs)})
            for sub in subs:
                walk(sub, path + ".")

    walk(scenario.Scenario, "")
    seen, unique = set(), []
    for r in rows:  # a section reachable two ways (an interface's model) is listed once
        if r["path"] not in seen:
            seen.add(r["path"])
            unique.append(r)
    return unique


MATHTEXT = ((r"\mathrm", ""), (r"\bar{E}", "Ē"), (r"\theta", "θ"), (r"\ln", "ln"), (r"\rho", "ρ"),
            (r"\lambda", "λ"), (r"\alpha", "α"), (r"\sigma", "σ"), (r"\tau", "τ"), (r"\bar{k}", "k̄"),
            (r"\mu", "μ"), ("$", ""), ("{", ""), ("}", ""))


def _cell(text: str) -> str:
    """A table cell: a display name's matplotlib mathtext as plain text, pipes escaped."""
    text = str(text)
    if "$" in text:
        for a, b in MATHTEXT:
            text = text.replace(a, b)
    return text.replace("|", "\\|").replace("\n", " ")


def scenario_page() -> str:
    lines = ["# Scenario fields", "",
             "Every field a scenario file may set, generated from the schema (`taichi_fibre.scenario`). A "
             "quantity takes its value with a unit (`25 mm`, `2 mm/min`, `358 MPa`); inside the code every "
             "value is SI, the unit this table names. `fibre show SCENARIO` prints a scenario resolved.", "",
             "| field | quantity [SI unit] | default | range | description |", "|---|---|---|---|---|"]
    for r in scenario_fields():
        q = f"{r['quantity']} [{r['unit']}]" if r["unit"] else r["quantity"]
        lines.append(f"| `{r['path']}` | {_cell(q)} | {_cell(r['default'])} | {_cell(r['range'])} | "
                     f"{_cell(r['description'])} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- commands
def commands() -> dict[str, dict]:
    """Every command of the Typer app: its help and its parameters (name, options, default, help)."""
    import typer.main

    from taichi_fibre_cli.app import app

    group = typer.main.get_command(app)
    out = {"fibre": {"help": "The global options, before or without a command.", "params": _params(group)}}
    for name, cmd in group.commands.items():  # in the order --help lists them
        out[name] = {"help": cmd.help or "", "params": _params(cmd)}
    return out


def _params(cmd) -> list[dict]:
    rows = []
    for p in cmd.params:
        if getattr(p, "hidden", False):
            continue
        is_option = type(p).__name__.endswith("Option")
        names = ", ".join([*p.opts, *p.secondary_opts]) if is_option else p.name.upper()
        shown = getattr(p, "show_default", None)
        if isinstance(shown, str):  # the default the help names in words ("the scenario's seed")
            default = shown
        elif p.default is None or p.default is False or p.default == () or callable(p.default):
            default = ""
        else:
            default = str(p.default)
        low, high = getattr(p, "min", None), getattr(p, "max", None)
        span = f" ({low if low is not None else ''}..{high if high is not None else ''})" if (low, high) != (None, None) else ""
        rows.append({"name": p.name, "opts": names, "default": default, "help": (getattr(p, "help", "") or "") + span,
                     "argument": not is_option})
    return rows


def commands_page() -> str:
    lines = ["# Commands", "",
             "Every command and option of `fibre`, generated from the Typer app (`fibre COMMAND --help` "
             "prints each command's); an integer option's range in brackets.", ""]
    for name, c in commands().items():
        lines += [f"## `{name if name == 'fibre' else 'fibre ' + name}`", "", c["help"].strip(), "",
                  "| argument or option | default | what it does |", "|---|---|---|"]
        lines += [f"| `{_cell(p['opts'])}` | {_cell(p['default'])} | {_cell(p['help'])} |" for p in c["params"]]
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------- result keys
CURVE_NAMES = {"strain_percent": ("strain over the fibre length", "%")}  # a column is no maximum


def result_keys() -> list[tuple[str, str, str]]:
    """(key, display name, unit) of every result key, then of every curve column."""
    from taichi_fibre import style
    from taichi_fibre.results import CURVE_COLUMNS, result_keys as keys

    return [(k, *style.quantity(k)) for k in keys()] + [(k, *CURVE_NAMES.get(k, style.quantity(k)))
                                                         for k in CURVE_COLUMNS]


def results_page() -> str:
    from taichi_fibre.results import CURVE_COLUMNS

    lines = ["# Result keys", "",
             "Every key of a result (`result.json`'s `result`, `fibre run --json`, a sweep's and a "
             "population's columns), then the columns of `curve.csv`, generated from the code "
             "(`taichi_fibre.results`, the display names of `taichi_fibre.style`). A key names its unit "
             "(`max_force_N`, `elongation_mm`); a test kind's own keys are null for the other kinds.", "",
             "| key | quantity | unit |", "|---|---|---|"]
    rows = result_keys()
    keys, columns = rows[:-len(CURVE_COLUMNS)], rows[-len(CURVE_COLUMNS):]
    lines += [f"| `{k}` | {_cell(n)} | {_cell(u)} |" for k, n, u in keys]
    lines += ["", "## `curve.csv`", "", "One row per record of the curve.", "",
              "| column | quantity | unit |", "|---|---|---|"]
    lines += [f"| `{k}` | {_cell(n)} | {_cell(u)} |" for k, n, u in columns]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- Python API
def api_names() -> dict[str, tuple[str, str | None]]:
    import taichi_fibre as tf

    return dict(tf._API)


def api_page() -> str:
    lines = ["# Python API reference", "",
             "The names `import taichi_fibre as tf` offers, from their docstrings. The guide with a worked "
             "example is [Python API by example](python.md); a scenario's fields are in "
             "[scenario fields](scenario.md).", ""]
    for name, (module, attr) in api_names().items():
        target = module if attr is None else f"{module}.{attr}"
        members = "false" if attr is None or name == "Scenario" else "true"
        lines += [f"## `tf.{name}`", "", f"::: {target}", "    options:", "      show_root_heading: false",
                  "      show_signature: true", "      separate_signature: true", "      show_bases: false",
                  '      filters: ["!^_"]', f"      members: {members}", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- gallery
def gallery_entries() -> dict[str, dict]:
    path = GALLERY / "manifest.json"
    return json.loads(path.read_text())["scenarios"] if path.exists() else {}


def _number(v) -> str:
    if isinstance(v, float):
        return f"{v:.5g}" if math.isfinite(v) else str(v)
    return str(v)


def gallery_pages() -> dict[str, str]:
    """gallery/index.md and gallery/<stem>.md for every shipped scenario."""
    entries = gallery_entries()
    pages = {}
    index = ["# Gallery", "",
             "One page per shipped scenario (`scenarios/`): what it is, the file, the command that runs "
             "it and the figure that command writes. `python docs/gallery/make.py` runs them all again "
             "(a population with 100 fibres) and records the figures in `docs/gallery/manifest.json`.", "",
             "| scenario | what it is |", "|---|---|"]
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        raw = yaml.safe_load(path.read_text())
        stem = path.stem
        if not raw.get("description"):  # the file's opening comment says what it is
            lead = [ln.lstrip("# ").strip() for ln in path.read_text().splitlines()]
            raw["description"] = " ".join(ln for ln in lead[:lead.index("") if "" in lead else 3] if ln)[:300]
        index.append(f"| [{stem}]({stem}.md) | {_cell(raw.get('description', ''))} |")
        e = entries.get(stem)
        page = [f"# {stem}", "", raw.get("description", ""), "", f"`scenarios/{path.name}`:", "", "```yaml",
                path.read_text().rstrip(), "```", ""]
        if e is None:
            page += ["No figure yet: run `python docs/gallery/make.py " + stem + "`.", ""]
        else:
            page += ["Run with:", "", "```bash", e["command"], "```", "",
                     f"![{stem}: {e['written_as']}]({e['figure']})", "",
                     f"The figure is the command's `{e['written_as']}`."]
            numbers = {}
            for k, v in e.get("result", {}).items():
                if isinstance(v, dict) and k in ("calibrated",):
                    numbers.update({f"calibrated {p}": x for p, x in v.items()})
                elif not isinstance(v, (dict, list)):
                    numbers[k] = v
            if numbers:
                page += ["", "| result | value |", "|---|---|"]
                page += [f"| `{k}` | {_cell(_number(v))} |" for k, v in numbers.items()]
            page.append("")
        pages[f"gallery/{stem}.md"] = "\n".join(page)
    pages["gallery/index.md"] = "\n".join(index) + "\n"
    return pages


# ---------------------------------------------------------------- contributor pages
def _outside(name: str) -> str:
    """A top-level Markdown file as a docs page: its links to the repository's files made absolute."""
    text = (ROOT / name).read_text()
    for a, b in (("](docs/", "]("), ("](README.md)", "](index.md)"), ("](ARCHITECTURE.md)", "](architecture.md)"),
                 ("](CONTRIBUTING.md)", "](contributing.md)")):
        text = text.replace(a, b)
    return text


def generated() -> dict[str, str]:
    return {"reference/scenario.md": scenario_page(), "reference/commands.md": commands_page(),
            "reference/results.md": results_page(), "reference/api.md": api_page(), **gallery_pages(),
            "contributing.md": _outside("CONTRIBUTING.md"), "architecture.md": _outside("ARCHITECTURE.md")}


def on_files(files, config):
    from mkdocs.structure.files import File

    for uri, content in generated().items():
        files.append(File.generated(config, uri, content=content))
    return files
