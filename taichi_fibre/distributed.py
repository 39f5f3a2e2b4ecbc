"""Scale-out on a Dask cluster: batches of scenarios sent to workers, each with its own Taichi runtime.

Without a scheduler everything stays in-process. A fibre's numbers do not
depend on the batch it runs in (one thread per fibre, no atomics), so the
results equal the in-process run.
"""
from __future__ import annotations

from typing import Sequence


def _run_on_worker(raws: list[dict], sources: list[str]):
    """Runs on a Dask worker: validate, init Taichi once per worker process, run one batch."""
    from .engine import runtime
    from .runner import run_batch
    from .scenario import validate

    if runtime.current() is None:
        runtime.init()
    return run_batch([validate(r, s) for r, s in zip(raws, sources)], sources)


def run_batches(scenarios: Sequence, sources: Sequence[str], scheduler: str, batch_size: int) -> list:
    """Results in order, computed as batches of ``batch_size`` on the cluster at ``scheduler``."""
    try:
        from distributed import Client
    except ImportError:
        from .errors import FibreError

        raise FibreError("--scheduler needs Dask: pip install 'dask[distributed]'") from None
    from .errors import FibreError

    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise FibreError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc.__class__.__name__})") from None
    try:
        futures = []
        for start in range(0, len(scenarios), batch_size):
            chunk = scenarios[start:start + batch_size]
            raws = [s.model_dump(mode="python") for s in chunk]
            futures.append(client.submit(_run_on_worker, raws, list(sources[start:start + batch_size]), pure=False))
        return [r for batch in client.gather(futures) for r in batch]
    finally:
        client.close()
