"""The ``fibre`` command line (Typer), a thin layer over taichi_fibre."""
