"""SIGINT and SIGTERM as one kind of interruption, and sections they wait for.

The CLI installs the handlers: both raise ``KeyboardInterrupt`` (SIGTERM as
its subclass ``Terminated``), so every path that keeps finished work on
Ctrl-C keeps it on SIGTERM too, and the exit code says which it was (130 or
143). Inside ``deferred()`` (renaming results into place) a signal is
remembered and raised when the section ends; work inside it that the results
can do without (``skippable``: the figures) is left undone, so that an
interruption acts within a moment. A second signal soon after the first is
ignored, so that it cannot cut short the saving of finished work.
"""
from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager

_STATE: dict[str, object] = {"signal": None, "defer": 0, "pending": None, "first": None, "skip": 0, "skipped": []}
# After a first signal, others within this many seconds are ignored: the first one is
# being handled (finished work saved), and a second must not interrupt the saving.
GRACE_S = 10.0


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C."""


class Skipped(Exception):
    """Work left undone because an interrupt is waiting (``skippable``)."""


def _raise(signum: int) -> None:
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum, frame) -> None:
    now = time.monotonic()
    if _STATE["first"] is not None and now - _STATE["first"] < GRACE_S:
        return  # the first interruption is being handled
    _STATE["signal"], _STATE["first"] = signum, now
    if _STATE["defer"]:
        _STATE["pending"] = signum
        if _STATE["skip"]:
            raise Skipped()
        return
    _raise(signum)


def reset() -> None:
    """Forget earlier signals (a new command in the same process)."""
    _STATE.update(signal=None, pending=None, first=None, skipped=[])


def install() -> None:
    """SIGINT and SIGTERM raise as above (main thread only)."""
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)


def closing() -> None:
    """From now on SIGINT and SIGTERM are ignored: the command has finished, its results are in place
    and its exit code is the answer. (Ignored, not handled: Python puts the default action back for
    a signal it handles as the interpreter exits, and a signal then would kill the process with no
    word said.)"""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)


@contextmanager
def deferred():
    """Hold SIGINT and SIGTERM until the block ends, then raise the one that came."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STATE["defer"] += 1
    try:
        yield
    finally:
        _STATE["defer"] -= 1
    if not _STATE["defer"] and _STATE["pending"] is not None:
        signum, _STATE["pending"] = _STATE["pending"], None
        _raise(signum)


@contextmanager
def skippable(name: str):
    """Inside ``deferred()``: work the results can do without (a figure, ``name``), left undone once
    SIGINT or SIGTERM has come: ``Skipped`` is raised at once if one is waiting, or as soon as one
    comes, so that the interruption acts within a moment and the results are written without it.
    ``skipped()`` lists what was left undone."""
    try:
        if _STATE["pending"] is not None:
            raise Skipped()
        _STATE["skip"] += 1
        try:
            yield
        finally:
            _STATE["skip"] -= 1
    except Skipped:
        _STATE["skipped"].append(name)
        raise


def skipped() -> list[str]:
    """The names of the work ``skippable`` left undone since ``reset``."""
    return list(_STATE["skipped"])


def exit_code(exc: BaseException | None = None) -> int:
    """128 + the signal: 130 for SIGINT (and a plain Ctrl-C), 143 for SIGTERM."""
    if isinstance(exc, Terminated) or (exc is None and _STATE["signal"] == signal.SIGTERM):
        return 128 + signal.SIGTERM
    return 128 + signal.SIGINT
