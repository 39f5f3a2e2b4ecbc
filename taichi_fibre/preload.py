"""The engine's saved kernels, loading in the background while the command line reads its input.

A module of its own, light to import, so that the command line starts the load before it imports
the commands (and all they import). An optimisation only: a preload that cannot even start is left to
the command's own ``runtime.init`` to report.
"""
from .engine import runtime


def start() -> None:
    try:
        runtime.preload()
    except Exception:
        return
