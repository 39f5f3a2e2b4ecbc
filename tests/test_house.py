"""The house rules of the code: the front end installs under its own name and stays thin."""
import json
import os
import subprocess
import sys

INSTALLED = """
import importlib.util, json
from importlib import metadata
dist = metadata.distribution("taichi-fibre")
print(json.dumps({"top_level": (dist.read_text("top_level.txt") or "").split(),
                  "files": sorted({f.parts[0] for f in dist.files or []}),
                  "fibre": [ep.value for ep in dist.entry_points if ep.name == "fibre"],
                  "cli": importlib.util.find_spec("cli") is not None,
                  "taichi_fibre_cli": importlib.util.find_spec("taichi_fibre_cli") is not None}))
"""


def test_the_distribution_installs_no_top_level_cli(tmp_path):
    """The folder cli/ installs as taichi_fibre_cli: a top-level 'cli' would collide with other distributions.

    Asked of the installed environment, away from the checkout (neither its folder, whose egg-info lists
    the sources, nor PYTHONPATH).
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", INSTALLED], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert "cli" not in got["top_level"] and {"taichi_fibre", "taichi_fibre_cli"} <= set(got["top_level"]), got
    assert "cli" not in got["files"], got
    assert got["fibre"] == ["taichi_fibre_cli:main"]
    assert got["taichi_fibre_cli"] and not got["cli"], got
