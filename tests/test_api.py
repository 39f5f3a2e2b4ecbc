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
    import taichi_fibre as tf

    for name in tf.__all__:
        assert getattr(tf, name) is not None
