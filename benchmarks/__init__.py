"""Benchmarks of taichi-fibre: `python -m benchmarks` (see docs/benchmarks.md)."""
