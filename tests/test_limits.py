"""Every integer a user can give is range-checked against what the engine holds (its counters are 32-bit)."""
import typing

import pytest
import typer
from pydantic import BaseModel
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS
from taichi_fibre.limits import MAX_SEED
from taichi_fibre.scenario import Scenario

INT32 = 2**31 - 1


def int_options():
    """(command, option, its click parameter) of every integer option of every command."""
    group = typer.main.get_command(app)
    for name, command in group.commands.items():
        for param in command.params:
            if param.type_descriptor.annotation is int:
                yield name, param.opts[0], param


@pytest.mark.parametrize("command, option, param", list(int_options()), ids=lambda x: x if isinstance(x, str) else "")
def test_every_integer_option_has_a_range_the_engine_holds(command, option, param):
    assert param.max is not None and param.max <= max(INT32, MAX_SEED), (command, option)
    assert param.min is not None, (command, option)


def test_an_integer_option_past_its_range_is_one_line_exit_2(tmp_path):
    """The step intervals reach a 32-bit counter: past 2^31 they were a TypeError traceback."""
    for option in ("--checkpoint-every", "--vtk-every", "--dump-every"):
        r = CliRunner().invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), option, "3000000000",
                                     "--out", str(tmp_path / "o")])
        assert r.exit_code == 2 and option in r.output and "Traceback" not in r.output, r.output
        assert not (tmp_path / "o").exists()


def integer_fields(model=Scenario, prefix=""):
    """(dotted path, field) of every integer field of the scenario schema, sections and distributions too."""
    for name, f in model.model_fields.items():
        path = f"{prefix}{name}"
        sections = {inner for t in [f.annotation, *typing.get_args(f.annotation)] for inner in [t, *typing.get_args(t)]
                    if isinstance(inner, type) and issubclass(inner, BaseModel)}
        for section in sections:
            yield from integer_fields(section, path + ".")
        if is_int(f.annotation):
            yield path, f


def is_int(annotation) -> bool:
    """An int, Optional or Annotated (Integer) or not (a bool is no integer here)."""
    if annotation is int:
        return True
    return any(is_int(a) for a in typing.get_args(annotation) if a is not type(None))


def bound(f, key):
    return next((getattr(m, key) for m in f.metadata if getattr(m, key, None) is not None), None)


@pytest.mark.parametrize("path, f", list(integer_fields()), ids=lambda x: x if isinstance(x, str) else "")
def test_every_integer_field_has_a_range_the_engine_holds(path, f):
    upper = bound(f, "le") if bound(f, "le") is not None else bound(f, "lt")
    assert upper is not None and upper <= max(INT32, MAX_SEED), path
    assert bound(f, "ge") is not None or bound(f, "gt") is not None, path
