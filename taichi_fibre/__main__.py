"""``python -m taichi_fibre``: the ``fibre`` command line (the same entry point)."""
from taichi_fibre_cli import main

main()
