"""The one explicit Taichi initialisation (never at import).

Style: GeoTaichi ``init()``, Genesis ``gs.init``: one call, f64 by default,
no silent fallback, and the arch actually obtained is reported.
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import tempfile
from dataclasses import dataclass

_STATE: dict[str, object] = {}


class BackendError(RuntimeError):
    """The requested Taichi backend is not available on this machine.

    ``option`` names the setting at fault ("--arch"), for a command line to show.
    """

    def __init__(self, message: str, option: str | None = None):
        super().__init__(message)
        self.option = option


@dataclass(frozen=True)
class Runtime:
    arch: str
    precision: str
    threads: int | None
    backend: str = "jit"  # "aot": kernels from the saved module via the C API; "jit": Taichi's Python front end


BACKENDS = ("auto", "aot", "jit")
ARCHS = ("cpu", "cuda", "vulkan", "metal", "gpu")


# Taichi's own IR optimisation passes are off: LLVM still optimises the kernels (when the C API
# loads the AOT module, or when the front end compiles them), the engine runs within a few per
# cent of the speed with them on, and compiling takes a third of the time (the AOT build of a
# first run about 1.3 s instead of 4 s). The front end and the AOT module are compiled alike, so
# they give bitwise the same numbers (tested).
COMPILE_OPTIONS = {"advanced_optimization": False}


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None, backend: str = "auto") -> Runtime:
    """Initialise Taichi once per process and return what was obtained.

    A second call with the same settings is a no-op; a call with other
    settings re-initialises Taichi (kernels then recompile or come from the
    offline cache). ``threads`` caps the CPU thread pool (None: all cores).

    ``backend`` "auto" takes the ahead-of-time module (``engine.aot``) on a
    CPU with all cores, since it starts in a fraction of the time, and
    Taichi's Python front end otherwise (GPU archs, a thread cap, which the C
    API cannot set). Both run the same kernel source, compiled alike (``COMPILE_OPTIONS``).
    Where "auto" finds no module for this version yet, it uses the front end and has
    the module built in the background (``aot.build_in_background``); "aot" builds it here.
    """
    wanted = (arch, precision, threads, backend)
    if _STATE.get("wanted") == wanted:
        return _STATE["runtime"]  # type: ignore[return-value]
    if precision != "f64":
        raise BackendError(f"precision {precision!r} is not supported; the engine is f64 only")
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if arch not in ARCHS:
        raise BackendError(f"unknown arch {arch!r}; choose one of {', '.join(ARCHS)}", option="--arch")
    if backend == "aot" and not _aot_runs(arch, threads):
        raise BackendError("the AOT backend runs on the CPU with all cores only (no arch other than cpu, no thread cap)")
    if _uses_aot(arch, threads, backend):
        from . import aot

        try:
            aot.load(background=backend == "auto")
            return _remember(wanted, Runtime(arch="x64", precision=precision, threads=None, backend="aot"))
        except aot.Building as exc:  # a fresh install's first run: the front end, the module built after it
            print(f"taichi-fibre: {exc}", file=sys.stderr)
        except aot.AotError as exc:
            if backend == "aot":
                raise BackendError(str(exc)) from None
            print(f"taichi-fibre: {exc}; using Taichi's Python front end", file=sys.stderr)
    import taichi as ti

    # "gpu" is the first of these that works. Not Taichi's own list: it goes on to OpenGL,
    # whose probe crashes the process on a machine without a display.
    archs = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal,
             "gpu": [ti.cuda, ti.metal, ti.vulkan]}
    kwargs: dict[str, object] = dict(COMPILE_OPTIONS)
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    log = _Log()
    try:
        with _taichi_log(log), contextlib.redirect_stdout(io.StringIO()) as banner:  # "[Taichi] Starting on arch=..."
            ti.init(
                arch=archs[arch],
                default_fp=ti.f64,
                default_ip=ti.i32,
                enable_fallback=False,
                offline_cache=True,
                log_level=ti.WARN,
                # Taichi would cut the loop over fibres into one chunk per thread of at least
                # 512 fibres, so a batch of up to 1024 fibres ran on one core: off, the loop
                # is scheduled in blocks of the kernel's block_dim over all threads.
                make_cpu_multithreading_loop=False,
                **kwargs,
            )
    except Exception as exc:  # Taichi raises a plain RuntimeError when the arch is missing
        why = _last_log_line(log.text) or ("" if str(exc).startswith("Arch=") else str(exc))
        if arch == "gpu":
            why = "none of cuda, metal, vulkan works"
        raise BackendError(f"Taichi backend {arch!r} is not available on this machine" + (f" ({why})" if why else ""),
                           option="--arch") from None
    log.text += banner.getvalue()
    log.replay()
    got = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if arch != "gpu" and got != ("x64" if arch == "cpu" else arch) and not (arch == "cpu" and got == "arm64"):
        raise BackendError(f"asked for Taichi backend {arch!r} but got {got!r}", option="--arch")
    return _remember(wanted, Runtime(arch=got, precision=precision, threads=threads, backend="jit"))


class _Log:
    """What Taichi logged while held: ``text``, and ``replay`` to show it after all."""

    text = ""

    def replay(self) -> None:
        """Each line Taichi logged as one line of the tool's (``warning: Taichi: ...``), without its
        banners ("[Taichi] Starting on arch=x64"), which say nothing the run's output does not."""
        lines = [_LOG_PREFIX.sub("", ln).strip() for ln in self.text.splitlines()
                 if ln.strip() and not ln.startswith("[Taichi] ")]
        for line in lines:
            print(f"warning: Taichi: {line}", file=sys.stderr)


@contextlib.contextmanager
def _taichi_log(log: _Log):
    """Hold what is written to file descriptor 2 (Taichi's C++ log, and Python's stderr) meanwhile.

    A failed ``ti.init`` then makes one line, not a log line and an error.
    """
    with contextlib.suppress(ValueError, OSError):
        sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2: nothing to hold
        yield log
        return
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield log
        finally:
            with contextlib.suppress(ValueError, OSError):
                sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            log.text = held.read().decode(errors="replace")


_LOG_PREFIX = re.compile(r"^\[[A-Z] [^\]]*\] (\[[^\]]*\] )?")


def _last_log_line(text: str) -> str:
    """The last of Taichi's log lines, without its level, time and source location."""
    lines = [_LOG_PREFIX.sub("", ln).strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1].rstrip(".") if lines else ""


def _aot_runs(arch: str, threads: int | None) -> bool:
    """The one rule of where the AOT module runs: the CPU with all cores (the C API cannot cap threads)."""
    return arch == "cpu" and threads is None


def _uses_aot(arch: str, threads: int | None, backend: str) -> bool:
    import platform

    x64 = platform.machine().lower() in ("x86_64", "amd64")
    return backend == "aot" or (backend == "auto" and _aot_runs(arch, threads) and x64)


def preload(arch: str = "cpu", threads: int | None = None, backend: str = "auto") -> None:
    """Start loading what ``init`` with these settings will need, in the background (AOT only)."""
    if _STATE.get("runtime") is None and _uses_aot(arch, threads, backend):
        from . import aot

        aot.preload(background=backend == "auto")


def _remember(wanted: tuple, runtime: Runtime) -> Runtime:
    _STATE["wanted"] = wanted
    _STATE["runtime"] = runtime
    return runtime


def current() -> Runtime | None:
    """The runtime obtained by the last ``init``, or None before any."""
    return _STATE.get("runtime")  # type: ignore[return-value]
