"""The README's Python example runs as written."""
import os
import re

from conftest import ROOT


def test_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Python API.*?```python\n(.*?)```", text, re.S).group(1)
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(block, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)


def test_lazy_api_names():
    """Each public name resolves to the object its module defines (a wrong mapping fails), is
    documented in the package docstring, and an unknown name is an AttributeError."""
    import importlib

    import pytest

    import taichi_fibre as tf

    for name, (module, attr) in tf._API.items():
        obj = getattr(tf, name)
        assert obj is getattr(importlib.import_module(module), attr), name
        assert callable(obj) and obj.__doc__, name
        assert f"tf.{name}" in tf.__doc__, f"tf.{name} is not in the package docstring"
    with pytest.raises(AttributeError):
        tf.no_such_function  # noqa: B018
