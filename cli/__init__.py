"""The ``fibre`` command line (Typer), a thin layer over taichi_fibre."""
import sys

# The commands that run the engine (the ones taking --arch and --threads).
ENGINE_COMMANDS = ("run", "calibrate", "sweep", "reproduce", "population", "animate")


def main() -> None:
    """Entry point: start loading the engine's kernels, then import and run the Typer app."""
    _preload(sys.argv[1:])
    from .app import app

    app()


def _preload(args: list[str]) -> None:
    """Load the AOT kernels in the background while Typer, rich and the input are read.

    Only for an engine command on the CPU with all cores (what ``runtime.init``
    will then ask for); anything else loads nothing here.
    """
    names = [a.split("=")[0] for a in args]
    words = [a for a in args if not a.startswith("-")]
    if not words or words[0] not in ENGINE_COMMANDS or "--help" in names or "--threads" in names:
        return
    if "--arch" in names:
        k = names.index("--arch")
        arch = args[k].split("=", 1)[1] if "=" in args[k] else (args[k + 1:k + 2] or [""])[0]
        if arch != "cpu":
            return
    from taichi_fibre.engine import runtime

    runtime.preload()
