"""Errors a user can cause, each rendered as one clear line.

``BackendError`` (a Taichi backend this machine lacks; ``option`` names the
setting at fault) is the engine's, found here too so that a caller need not
import the engine to catch it.
"""


class FibreError(Exception):
    """Base class: bad input or an impossible request. Exit code 2."""

    exit_code = 2


class ScenarioError(FibreError):
    """A scenario file or override that cannot be used.

    The message names the file, the field (dotted path) and the problem.
    """

    def __init__(self, source: str, field: str | None, problem: str):
        self.source, self.field, self.problem = source, field, problem
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {problem}")


class DivergedError(Exception):
    """A run whose numbers stopped making sense (NaN, infinities). Exit code 3."""

    exit_code = 3


class Interrupted(Exception):
    """Ctrl-C (or SIGTERM) during a batch or a study: the one kind of interruption.

    ``results`` holds each finished specimen's result, None for the others;
    ``partial`` what an interrupted study had finished, in the form it saves for
    --resume (a sweep: a SweepResult of the finished points; a calibration: the
    evaluated rows; a population: a Population whose unfinished fibres are None).
    Exit code 130; callers keep what was completed.
    """

    exit_code = 130

    def __init__(self, results=None, message: str = "interrupted", partial=None):
        super().__init__(message)
        self.results = results or []
        self.partial = partial


class WriteError(FibreError):
    """Results that could not be written (full disk, read-only folder). Exit code 4; older results are kept."""

    exit_code = 4


class Unfinished(FibreError):
    """A test that ended before its stop rule (the step cap). Exit code 4: its numbers are no result."""

    exit_code = 4


def __getattr__(name: str):
    if name == "BackendError":  # imported on demand: this module stays light
        from .engine.runtime import BackendError

        return BackendError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
