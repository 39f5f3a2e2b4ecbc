"""Test kinds as objects: each module here is one kind (or a family), registered below.

``get(name)`` gives the kind a scenario's ``test.kind`` names; nothing
outside this package branches on the kind. A new kind is a new module with
a ``TestKind`` subclass (its ``test:`` fields, loads, stop rule, theory and
result rows) and one line in ``KINDS``.
"""
from __future__ import annotations

from .base import Loading, Outcome, Setup, TestKind
from .beams import Cantilever, Torsion
from .capstan import Capstan
from .crossing import Crossing
from .cyclic import Cyclic
from .tensile import Tensile

KINDS: dict[str, TestKind] = {k.name: k for k in (Tensile(), Cantilever(), Torsion(), Cyclic(), Crossing(), Capstan())}

__all__ = ["KINDS", "Loading", "Outcome", "Setup", "TestKind", "as_kind", "get", "names"]


def names() -> tuple[str, ...]:
    return tuple(KINDS)


def get(name: str) -> TestKind:
    try:
        return KINDS[name]
    except KeyError:
        raise ValueError(f"unknown test kind {name!r}; choose one of {', '.join(KINDS)}") from None


def as_kind(test, name: str) -> dict:
    """``--set``-style overrides that make the test: block ``test`` a test of kind ``name``: its kind, and
    every field that kind does not read back to its default (a calibration pulls tensile tests)."""
    uses = set(get(name).uses)
    fields = type(test).model_fields
    return {"test.kind": name, **{f"test.{k}": info.default for k, info in fields.items()
                                  if k != "kind" and k not in uses and getattr(test, k) != info.default}}
