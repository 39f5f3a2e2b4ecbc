"""A child process that draws figures for its parent (``fibre run``'s curve.png).

matplotlib takes about as long to import as the rest of a short ``fibre run`` on a 2-core
machine, and drawing the curve as long again. So the command line starts this worker
before it reads its input (``plots.start_worker``): matplotlib is imported on another core
while the parent reads the scenario and runs the test, then the parent hands the worker
the Result and the worker draws it with the same ``plots`` function and settings as the
parent would (so the file is the same), while the parent writes its other files.

Protocol: pickles over the worker's stdin (jobs) and its original stdout (answers); the
worker's own prints go to stderr. A job is ``(function, args, kwargs, path, format)``,
answered ``("ok", path written)`` or ``("error", exception)``. End of input: exit 0.
Ctrl-C is the parent's to handle: the worker ignores SIGINT and is killed by its parent.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed while drawing goes to stderr, never into the answers
    jobs = sys.stdin.buffer
    import matplotlib.backends.backend_agg  # noqa: F401  the slow imports, done before any job comes
    import matplotlib.figure  # noqa: F401

    from taichi_fibre import plots, results  # noqa: F401  what a Result and its figure need

    while True:
        try:
            job = pickle.load(jobs)
        except EOFError:
            return
        fn, args, kwargs, path, fmt = job
        try:
            plots.FORMAT = fmt
            answer = ("ok", str(plots.save(getattr(plots, fn)(*args, **kwargs), path)))
        except Exception as exc:  # handed to the parent, raised there as if drawn in-process
            try:
                pickle.dumps(exc)
                answer = ("error", exc)
            except Exception:
                answer = ("error", RuntimeError(f"{type(exc).__name__}: {exc}"))
        pickle.dump(answer, answers)
        answers.flush()


if __name__ == "__main__":
    main()
