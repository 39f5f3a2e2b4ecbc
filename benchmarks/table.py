"""The performance targets as rows (value, peer, ratio, bound, met) and the docs table they make.

Pure logic, no measurement: ``python -m benchmarks`` fills the rows from one run; the tests
(tests/test_bench_harness.py) check the verdicts and the docs writer without running anything.
"""
from __future__ import annotations

import os
from pathlib import Path

BEGIN = "<!-- benchmarks:begin -->"
END = "<!-- benchmarks:end -->"
_OPS = ("<=", ">=", "<", ">")


def judge(x: float | None, bound: str | None) -> bool | None:
    """Whether ``x`` meets ``bound`` ("<= 1", ">= 4", "< 0.3", "> 2"); None when ``x`` is missing
    (a peer not measured, a part that failed) or there is no bound."""
    if x is None or bound is None:
        return None
    op = next(o for o in _OPS if bound.strip().startswith(o))
    limit = float(bound.strip()[len(op):].split()[0])
    x = float(x)
    return {"<=": x <= limit, ">=": x >= limit, "<": x < limit, ">": x > limit}[op]


def ratio(a: float | None, b: float | None) -> float | None:
    """a / b, None where either is missing or b is zero."""
    return a / b if a is not None and b else None


def target(key: str, name: str, value: float | None, unit: str, bound: str | None, *, peer: float | None = None,
           ratio_value: float | None = None, on: str = "value", note: str = "") -> dict:
    """One target row. ``on``: what the bound applies to, "value" (ours) or "ratio" (against the
    peer, whose definition the name gives). A row whose ``on`` figure is missing is not met nor
    failed: its ``met`` is None ("-" in the table)."""
    judged = value if on == "value" else ratio_value
    return {"key": key, "target": name, "value": value, "unit": unit, "peer": peer, "ratio": ratio_value,
            "bound": bound, "on": on, "met": judge(judged, bound), "note": note}


def fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    if isinstance(x, (int,)) or (isinstance(x, float) and x.is_integer() and abs(x) >= 100):
        s = f"{int(x):,}".replace(",", " ")
    else:
        s = f"{x:.3g}"
    return f"{s} {unit}".strip()


MET = {True: "yes", False: "**no**", None: "-"}


def markdown(rows: list[dict], header: str = "") -> str:
    """The targets as a markdown table (and ``header`` above it, notes of the rows below)."""
    lines = [header, ""] if header else []
    lines += ["| target | ours | peer | ratio | bound | met |", "|---|---|---|---|---|---|"]
    notes = []
    for r in rows:
        unit_of_bound = r["unit"] if r["on"] == "value" else ""
        bound = "-" if r["bound"] is None else f"{r['bound']} {unit_of_bound}".strip()
        name = r["target"]
        if r.get("note"):
            notes.append(r["note"])
            name += f" [{len(notes)}]"
        lines.append(f"| {name} | {fmt(r['value'], r['unit'])} | {fmt(r['peer'], r['unit'])} | "
                     f"{fmt(r['ratio'])} | {bound} | {MET[r['met']]} |")
    if notes:
        lines.append("")
        lines += [f"[{i}] {n}" + ("" if n.endswith(".") else ".") for i, n in enumerate(notes, 1)]
    return "\n".join(lines) + "\n"


def replace_between(text: str, body: str, source: str = "docs/benchmarks.md") -> str:
    """``text`` with what lies between the markers replaced by ``body``; nothing else changes.
    Refuses (ValueError) when a marker is missing, repeated, or the end comes first."""
    for m in (BEGIN, END):
        count = text.count(m)
        if count != 1:
            raise ValueError(f"{source}: the marker {m} is {'missing' if count == 0 else f'there {count} times'}; "
                             f"put {BEGIN} and {END} once each where the table goes")
    i, j = text.index(BEGIN) + len(BEGIN), text.index(END)
    if j < i:
        raise ValueError(f"{source}: {END} comes before {BEGIN}")
    return text[:i] + "\n" + body.strip("\n") + "\n" + text[j:]


def write_between(path: Path, body: str) -> None:
    """Write ``body`` between the markers of ``path``, atomically (``folders.write_text``: a new
    temporary file beside it, then a rename over it), its mode kept; refuses, writing nothing, when
    the markers are not right."""
    from taichi_fibre.folders import write_text

    path = Path(path)
    mode = path.stat().st_mode & 0o777
    write_text(path, replace_between(path.read_text(), body, path.name))
    os.chmod(path, mode)
