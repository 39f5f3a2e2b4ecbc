"""Benchmarks of taichi-fibre: `python -m benchmarks` (see README)."""
