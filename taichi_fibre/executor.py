"""Many scenarios run as batches, in this process or on a Dask cluster; Ctrl-C keeps what finished.

The one way the studies (sweeps, calibrations, populations) run their
scenarios. In this process the batches go through ``runner.run_batch`` with
a progress callback; with a scheduler they go to the workers of a Dask
cluster, each with its own Taichi runtime. A fibre's numbers do not depend
on the batch it runs in (one thread per fibre, no atomics), so the results
equal the in-process run.
"""
from __future__ import annotations

from typing import Callable, Sequence

from .errors import FibreError, Interrupted
from .engine import runtime
from . import runner
from .scenario import validate


def execute(scenarios: Sequence, sources: Sequence[str], *, progress: Callable | None = None,
            scheduler: str | None = None, batch_size: int | None = None, spread: int = 1,
            raise_on_divergence: bool = False, keep: Callable | None = None) -> list:
    """The results of ``scenarios``, in order (or what ``keep`` makes of each, as its batch ends:
    a long run then holds only that, not every curve).

    They run as batches of ``batch_size`` (None: in this process one batch, on
    a cluster ``spread`` batches, one per worker). ``progress`` is called with
    the batch between kernel launches (in this process). A fibre that diverged
    is kept, marked ``diverged``, unless ``raise_on_divergence``. ``scheduler``:
    the address of a Dask scheduler (``tcp://HOST:PORT``). Ctrl-C (or SIGTERM)
    raises ``errors.Interrupted`` whose ``results`` hold the result of every
    fibre that finished and None for the others.
    """
    keep = keep or (lambda result: result)
    n = len(scenarios)
    if not n:
        return []
    size = batch_size or (n if scheduler is None else max(1, -(-n // spread)))
    batches = [(scenarios[s:s + size], sources[s:s + size]) for s in range(0, n, size)]
    results: list = []
    try:
        for done in (_here(batches, progress, raise_on_divergence) if scheduler is None
                     else _on_cluster(scheduler, batches, raise_on_divergence)):
            results += [keep(r) for r in done]
    except Interrupted as exc:  # inside a batch: the batch's fibres that had finished
        results += [None if r is None else keep(r) for r in exc.results]
        raise Interrupted(results + [None] * (n - len(results))) from None
    except KeyboardInterrupt:  # between batches, or waiting for the cluster
        raise Interrupted(results + [None] * (n - len(results))) from None
    return results


def _here(batches: list, progress: Callable | None, raise_on_divergence: bool):
    """Each batch's results, in order, computed in this process."""

    for scenarios, sources in batches:
        yield runner.run_batch(scenarios, sources, progress=progress, raise_on_divergence=raise_on_divergence)


def _on_cluster(scheduler: str, batches: list, raise_on_divergence: bool):
    """Each batch's results, in order, computed on the workers of the Dask cluster at ``scheduler``."""
    try:
        from distributed import Client
    except ImportError:
        raise FibreError("--scheduler needs Dask: pip install 'dask[distributed]'") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise FibreError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc.__class__.__name__})") from None
    try:
        futures = [client.submit(_run_on_worker, [s.model_dump(mode="python") for s in scenarios], list(sources),
                                 raise_on_divergence, pure=False) for scenarios, sources in batches]
        for future in futures:
            yield future.result()
    finally:
        client.close()


def _run_on_worker(raws: list[dict], sources: list[str], raise_on_divergence: bool) -> list:
    """Runs on a Dask worker: validate, init Taichi once per worker process, run one batch."""

    if runtime.current() is None:
        runtime.init()
    return runner.run_batch([validate(r, s) for r, s in zip(raws, sources)], sources, raise_on_divergence=raise_on_divergence)
