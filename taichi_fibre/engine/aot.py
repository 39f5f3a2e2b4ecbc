"""The engine's kernels compiled ahead of time, launched through Taichi's C API.

Taichi's Python front end rebuilds a kernel's IR from its Python source in
every process, even when the compiled code comes from the offline cache: for
the engine's one large kernel that is most of a short run's wall time. So on
the CPU the kernels are saved once as a Taichi AOT module (``ti.aot.Module``,
built by ``python -m taichi_fibre.engine.aot DIR`` in a child process) and
every later process loads that module with the C API shipped in the taichi
wheel, without importing taichi at all. The module is the same LLVM code the
Python front end makes, keyed by the kernel sources and the Taichi version.

The NumPy arrays are handed over in place (``ti_import_cpu_memory``), so the
kernels read and write them exactly as with the Python front end.
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes
import fcntl
import hashlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from .. import signals

# NumPy and the kernels' argument tables (``launch``) are imported where used: loading the
# module in the background (``preload``) starts its C work without waiting for them.
_ARCH_X64 = 4
_ARG_I32, _ARG_F32, _ARG_NDARRAY = 0, 1, 2
_DATA_TYPES = {"f64": 2, "i32": 5}  # TiDataType of the ndarrays' elements
BUILD_TIMEOUT_S = 900.0


class AotError(RuntimeError):
    """The AOT module could not be built or loaded."""


class Building(AotError):
    """This key has no module yet and it is being built in the background: use the front end meanwhile."""


# --- C structures of taichi_core.h (1.7) ------------------------------------
class _NdShape(ctypes.Structure):
    _fields_ = [("dim_count", ctypes.c_uint32), ("dims", ctypes.c_uint32 * 16)]


class _NdArray(ctypes.Structure):
    _fields_ = [("memory", ctypes.c_void_p), ("shape", _NdShape), ("elem_shape", _NdShape),
                ("elem_type", ctypes.c_uint32)]


class _Tensor(ctypes.Structure):  # sizes the argument union like the C one
    _fields_ = [("type", ctypes.c_uint32), ("length", ctypes.c_uint32), ("data", ctypes.c_uint64 * 16)]


class _ArgValue(ctypes.Union):
    _fields_ = [("i32", ctypes.c_int32), ("f32", ctypes.c_float), ("ndarray", _NdArray), ("tensor", _Tensor)]


class _Arg(ctypes.Structure):
    _fields_ = [("type", ctypes.c_uint32), ("value", _ArgValue)]


def _taichi_dir() -> Path:
    spec = importlib.util.find_spec("taichi")  # finds the package without importing it
    if spec is None or not spec.submodule_search_locations:
        raise AotError("the taichi package is not installed")
    return Path(spec.submodule_search_locations[0])


def sources() -> list[Path]:
    """Every Python source of the engine package: what the kernels and their compile settings may depend on."""
    return sorted(Path(__file__).parent.glob("*.py"))


def module_key() -> str:
    """Hash of every engine source (``sources()``), the Taichi version and the machine."""
    import importlib.metadata

    h = hashlib.sha256()
    for path in sources():
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    try:
        h.update(importlib.metadata.version("taichi").encode())
    except importlib.metadata.PackageNotFoundError:
        raise AotError("the taichi package is not installed") from None
    h.update(f"{os.uname().machine} {os.cpu_count()}".encode())  # the thread count is compiled in
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where built modules are kept: $TAICHI_FIBRE_CACHE, else the user's cache folder."""
    root = os.environ.get("TAICHI_FIBRE_CACHE") or \
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "taichi-fibre"
    return Path(root) / "kernels"


MANIFEST = "manifest.json"  # written last by ``build``: every other file's size and sha256
BUILD_PREFIX = ".build-"     # temporary folders of builds in progress, beside the modules
_BUILD_NAME = re.compile(r"\.build-[0-9a-f]{16}-.+")  # the names this module gives them: .build-<key>-...
STALE_BUILD_S = 3600.0       # a build folder this old is a killed build's, whatever its key
_MISSING = "missing"


def _notice(message: str) -> None:
    print(f"taichi-fibre: {message}", file=sys.stderr, flush=True)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _manifest_digest(files: dict) -> str:
    return _sha256(json.dumps(files, sort_keys=True).encode())


def _check_signature(sig) -> None:
    """Raise ValueError unless ``sig`` is what ``build`` writes: each kernel's argument table (``launch``)."""
    from . import launch
    from .launch import KERNELS

    if not isinstance(sig, dict) or not all(isinstance(sig.get(k), list) for k in KERNELS):
        raise ValueError("no argument list for every kernel")
    for name in KERNELS:
        launch.check(sig[name], name)


def _write_manifest(out: Path, key: str) -> None:
    """Size and sha256 of every file in ``out``, written last (atomically within the folder)."""
    files = {}
    for f in sorted(out.rglob("*")):
        if f.is_file() and f.name != MANIFEST:
            data = f.read_bytes()
            files[f.relative_to(out).as_posix()] = {"bytes": len(data), "sha256": _sha256(data)}
    doc = {"format": 1, "key": key, "files": files, "digest": _manifest_digest(files)}
    part = out / f"{MANIFEST}.part"
    part.write_text(json.dumps(doc, indent=1))
    os.replace(part, out / MANIFEST)


def verify(folder: Path, key: str | None = None) -> tuple[str | None, dict | None]:
    """(None, signature) if ``folder`` is a whole module of this key, else (why not, None).

    Reads every file and checks it against the manifest, so nothing corrupt
    ever reaches the C API (which may crash on it rather than fail).
    """
    key = key or module_key()
    try:
        if not folder.exists():
            return _MISSING, None
        if not folder.is_dir():
            return "not a folder", None
        if not any(folder.iterdir()):
            return "empty folder", None
        try:
            doc = json.loads((folder / MANIFEST).read_bytes())
        except FileNotFoundError:
            return f"no {MANIFEST}", None
        except ValueError:
            return f"{MANIFEST} is garbage", None
        files = doc.get("files") if isinstance(doc, dict) else None
        if not isinstance(files, dict) or doc.get("format") != 1 or doc.get("digest") != _manifest_digest(files):
            return f"{MANIFEST} is garbage", None
        if doc.get("key") != key:
            return f"{MANIFEST} is of another module ({doc.get('key')!r})", None
        if "signature.json" not in files:
            return f"{MANIFEST} lists no signature.json", None
        for name, want in files.items():
            parts = Path(name).parts
            if not parts or Path(name).is_absolute() or ".." in parts or not isinstance(want, dict):
                return f"{MANIFEST} is garbage", None
            f = folder / name
            if not f.is_file():
                return f"{name} is missing", None
            data = f.read_bytes()
            if len(data) != want.get("bytes"):
                what = "truncated" if isinstance(want.get("bytes"), int) and len(data) < want["bytes"] else "the wrong size"
                return f"{name} is {what}: {len(data)} bytes, not {want.get('bytes')}", None
            if _sha256(data) != want.get("sha256"):
                return f"{name} fails its checksum", None
            if name == "signature.json":
                try:
                    signature = json.loads(data)
                    _check_signature(signature)
                except ValueError as exc:
                    return f"signature.json is garbage: {exc}", None
        return None, signature
    except OSError as exc:
        return f"unreadable: {exc.strerror or exc}", None


def _remove(path: Path) -> None:
    """Delete a file or folder tree, whatever is left of it."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


@contextlib.contextmanager
def _locked(parent: Path, key: str):
    """An exclusive lock on this key's builds; yields False where the file system has no locks."""
    try:
        fd = os.open(parent / f".lock-{key}", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            held = True
        except OSError:
            held = False
        yield held
    finally:
        os.close(fd)  # releases the lock


def _sweep(parent: Path, key: str, own_are_dead: bool) -> list[str]:
    """Remove build folders of killed builds: any over STALE_BUILD_S old, and this key's when it holds the lock.

    Only folders named ``BUILD_PREFIX...`` directly in ``parent`` (the tool's own cache folder);
    returns the names removed.
    """
    removed = []
    now = time.time()
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    for e in entries:
        if not _BUILD_NAME.fullmatch(e.name) or not e.is_dir(follow_symlinks=False):
            continue
        try:
            stale = now - e.stat(follow_symlinks=False).st_mtime > STALE_BUILD_S
        except OSError:
            continue
        if stale or (own_are_dead and e.name.startswith(f"{BUILD_PREFIX}{key}-")):
            shutil.rmtree(e.path, ignore_errors=True)
            removed.append(e.name)
    return removed


def _identity(folder: Path) -> tuple[int, int] | None:
    try:
        st = folder.stat()
    except OSError:
        return None
    return st.st_dev, st.st_ino


def ensure_built() -> Path:
    """The module folder for this key, verified; built in a child process if missing or corrupt."""
    return _ensure()[0]


FAILED_PREFIX = ".failed-"  # beside the modules: why this key's last background build failed


def _ensure(broken: tuple[tuple[int, int] | None, str] | None = None,
            background: bool = False) -> tuple[Path, dict, bool]:
    """(folder, signature, whether it was built now) of a verified module of this key.

    ``broken``: the identity of a folder that verified but would not load, and why; it
    is rebuilt unless another process replaced it meanwhile. ``background``: a key that
    has no module yet (a fresh install, an upgrade) is built by a detached process
    (``build_in_background``) and ``Building`` raised, unless its last background build
    failed (then it is built here, so that the failure is said); a corrupt one is
    rebuilt here, as without.
    """
    key = module_key()
    parent = cache_dir()
    final = parent / key
    if broken is None:
        why, sig = verify(final, key)
        if why is None:
            _sweep(parent, key, own_are_dead=False)
            return final, sig, False
        if background and why == _MISSING and not (parent / f"{FAILED_PREFIX}{key}").exists():
            build_in_background(key)
            raise Building("no kernel module for this version yet: this run compiles its kernels with Taichi's "
                           "Python front end, and the module is built in the background when it ends")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AotError(f"cannot write the kernel cache {parent}: {exc.strerror}") from None
    with _locked(parent, key) as held:
        why, sig = verify(final, key)  # again: another process may have built it meanwhile
        if broken is not None and _identity(final) == broken[0]:
            why = broken[1]  # the folder that would not load, whatever the C API left of it
        elif why is None:
            return final, sig, False
        strays = _sweep(parent, key, own_are_dead=held)  # holding the lock, this key's builds are dead
        own = sorted(x for x in strays if x.startswith(f"{BUILD_PREFIX}{key}-"))  # an old one of another key is no cause
        if why == _MISSING and own:
            why = f"an interrupted build left {own[0]}"
        tmp = None  # the build's folder, known as soon as it is made (a signal waits for that, and for its removal)
        try:
            with signals.deferred():
                try:
                    tmp = Path(tempfile.mkdtemp(prefix=f"{BUILD_PREFIX}{key}-", dir=parent))
                except OSError as exc:
                    raise AotError(f"cannot write the kernel cache {parent}: {exc.strerror}") from None
                _FOLDERS.add(tmp)
            _build_in(tmp, key)
            with signals.deferred():
                sig = _install(tmp, final, key)
        finally:
            if tmp is not None:
                with signals.deferred():
                    _remove(tmp)
                    _FOLDERS.discard(tmp)
        with contextlib.suppress(OSError):
            (parent / f"{FAILED_PREFIX}{key}").unlink()  # built after all: background builds again
    if why != _MISSING:
        _notice(f"kernel cache {final} was corrupt ({why}); rebuilt")
    return final, sig, True


def _busy(parent: Path, key: str) -> bool:
    """Whether a process holds this key's build lock now (a build is running)."""
    try:
        fd = os.open(parent / f".lock-{key}", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)


AFTER_PARENT_S = 30.0  # a background build waits this long at most for the run that started it to end


def build_in_background(key: str | None = None, after: int | None = -1) -> "subprocess.Popen | None":
    """Start a detached process that builds this key's module (``ensure_built``), unless one is building it.

    It runs at the lowest priority, in its own session (a Ctrl-C of the command does not
    reach it), with this process's import path; the build itself is the usual one (the
    lock, a temporary folder renamed into place whole, never half-written). It first waits
    for process ``after`` (-1: this one) to end, AFTER_PARENT_S at most: the run then has
    the cores to itself, and the build finds the kernels that run compiled in Taichi's
    offline cache (written at its exit), which takes about 40 % off the build; None: at
    once. A failure is kept in ``.failed-<key>`` beside the modules, so the next run builds
    in the foreground and says why. The process started, or None (one is building it, or
    none could start).
    """
    key = key or module_key()
    after = os.getpid() if after == -1 else after
    parent = cache_dir()
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    if _busy(parent, key):
        return None
    code = (f"import os, sys; os.nice(19); sys.path[:] = {list(sys.path)!r}; "
            f"from taichi_fibre.engine import aot; aot._background_build({key!r}, {after!r})")
    try:
        return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True, close_fds=True)
    except OSError:
        return None


def _background_build(key: str, after: int | None = None) -> None:
    """The detached builder's work: this key's module, or why not in ``.failed-<key>``; first, the end of
    its parent ``after`` (it is then no longer this process's parent), AFTER_PARENT_S at most. SIGTERM or
    SIGINT stops it as they stop a command (``signals``): its compiler is stopped and its build folder
    removed, and no failure is kept (it was stopped, not failed)."""
    signals.install()
    end = time.monotonic() + AFTER_PARENT_S
    while after is not None and os.getppid() == after and time.monotonic() < end:
        time.sleep(0.05)
    failed = cache_dir() / f"{FAILED_PREFIX}{key}"
    try:
        if module_key() != key:  # the sources changed since the parent looked: theirs is not this module
            return
        ensure_built()
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        with contextlib.suppress(OSError):
            failed.write_text(f"{exc}\n")
        raise
    with contextlib.suppress(OSError):
        failed.unlink()


# Builds in progress in this process: their children and folders. A build in the preload thread is not
# waited for when the command is interrupted: at exit its child is stopped and its folder removed.
_CHILDREN: set = set()
_FOLDERS: set = set()


@atexit.register
def _abandon() -> None:
    for proc in list(_CHILDREN):
        with contextlib.suppress(OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait(timeout=10)
    for tmp in list(_FOLDERS):
        _remove(tmp)


def _build_in(tmp: Path, key: str) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "taichi_fibre.engine.aot", str(tmp)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _CHILDREN.add(proc)
    try:
        stdout, stderr = proc.communicate(timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise AotError(f"building the engine's AOT module took over {BUILD_TIMEOUT_S:.0f} s") from None
    finally:
        if proc.returncode is None:  # interrupted, or timed out: the child goes with it
            proc.kill()
            proc.wait()
        _CHILDREN.discard(proc)
    if proc.returncode != 0:
        tail = (stderr or stdout).strip().splitlines()[-1:] or [f"exit status {proc.returncode}"]
        raise AotError(f"building the engine's AOT module failed: {tail[0]}")
    why, _ = verify(tmp, key)
    if why is not None:
        raise AotError(f"building the engine's AOT module failed: the new module's {why}")


def _install(tmp: Path, final: Path, key: str) -> dict:
    """Put the verified build ``tmp`` in place of whatever ``final`` is; its signature."""
    if os.path.lexists(final):  # corrupt (checked under the lock): out of the way first
        aside = Path(tempfile.mkdtemp(prefix=f"{BUILD_PREFIX}{key}-old-", dir=final.parent))
        try:
            os.replace(final, aside / "module")
        except OSError as exc:
            _remove(aside)
            raise AotError(f"cannot replace the corrupt kernel cache {final}: {exc.strerror}") from None
        _remove(aside)
    try:
        os.replace(tmp, final)  # atomic: a reader sees no module or a whole one
    except OSError as exc:
        why, sig = verify(final, key)  # another process's finished build (no lock on this file system)
        if why is not None:
            raise AotError(f"cannot write the kernel cache {final}: {exc.strerror}") from None
        return sig
    why, sig = verify(final, key)
    if why is not None:
        raise AotError(f"the kernel cache {final} is corrupt right after its build ({why})")
    return sig


def _discard(final: Path, identity: tuple[int, int] | None) -> None:
    """Remove a module that verified but does not load, so the next run builds it again."""
    key = final.name
    with contextlib.suppress(OSError), _locked(final.parent, key):
        if identity is not None and _identity(final) == identity:
            with signals.deferred():
                aside = Path(tempfile.mkdtemp(prefix=f"{BUILD_PREFIX}{key}-old-", dir=final.parent))
                os.replace(final, aside / "module")
                _remove(aside)


def build(out: Path) -> None:
    """Compile the kernels into an AOT module in ``out`` (run in a child process); the manifest last."""
    import taichi as ti

    from . import launch, runtime, solver
    from .launch import KERNELS

    runtime.init(arch="cpu", backend="jit")
    mod = ti.aot.Module(arch=ti.x64)
    signature = {}
    for name in KERNELS:
        kernel = getattr(solver, name)
        mod.add_kernel(kernel)
        signature[name] = launch.table(kernel)
    _check_signature(signature)
    mod.save(str(out))
    (out / "signature.json").write_text(json.dumps(signature, indent=1))
    _write_manifest(out, module_key())


class _LoadError(AotError):
    """The C API would not load a module that verified (rebuilt once, then given up)."""


_LIB: list = []


def _c_api():
    """The C API library, loaded once, its functions typed."""
    if _LIB:
        return _LIB[0]
    lib_dir = _taichi_dir() / "_lib"
    os.environ.setdefault("TI_LIB_DIR", str(lib_dir / "runtime"))  # the runtime bitcode the C API links
    try:
        lib = ctypes.CDLL(str(lib_dir / "c_api" / "lib" / "libtaichi_c_api.so"))
    except OSError as exc:
        raise AotError(f"cannot load Taichi's C API: {exc}") from None
    vp = ctypes.c_void_p
    for fn, res, argt in (
        ("ti_create_runtime", vp, [ctypes.c_uint32, ctypes.c_uint32]),
        ("ti_destroy_runtime", None, [vp]),
        ("ti_load_aot_module", vp, [vp, ctypes.c_char_p]),
        ("ti_get_aot_module_kernel", vp, [vp, ctypes.c_char_p]),
        ("ti_import_cpu_memory", vp, [vp, vp, ctypes.c_size_t]),
        ("ti_launch_kernel", None, [vp, vp, ctypes.c_uint32, vp]),
        ("ti_wait", None, [vp]),
        ("ti_get_last_error", ctypes.c_int, [ctypes.POINTER(ctypes.c_uint64), ctypes.c_char_p]),
        ("ti_set_last_error", None, [ctypes.c_int, ctypes.c_char_p]),
    ):
        getattr(lib, fn).restype = res
        getattr(lib, fn).argtypes = argt
    _LIB.append(lib)
    return lib


class Module:
    """A loaded AOT module: one C-API runtime on the CPU and its kernels.

    ``path`` must have passed ``verify`` (which gives ``signature``): the C API
    may crash, rather than fail, on a corrupt module.
    """

    def __init__(self, path: Path, signature: dict):
        lib = self._lib = _c_api()
        self._rt = _SPARE.pop() if _SPARE else self._checked(lib.ti_create_runtime(_ARCH_X64, 0),
                                                              "creating the CPU runtime")
        try:
            self._mod = self._checked(lib.ti_load_aot_module(self._rt, str(path).encode()), f"loading {path}",
                                      _LoadError)
            self.signature = signature
            self._kernels: dict[str, int] = {}
            self.kernel("advance")  # the one every run needs: compiled now, so a bad module fails here
        except AotError:
            lib.ti_destroy_runtime(self._rt)
            raise

    def kernel(self, name: str):
        """Kernel ``name``, compiled from the module's LLVM IR on first use."""
        if name not in self._kernels:
            self._kernels[name] = self._checked(self._lib.ti_get_aot_module_kernel(self._mod, name.encode()),
                                                f"loading kernel {name}", _LoadError)
        return self._kernels[name]

    def _checked(self, handle, what: str, error: type[AotError] = AotError):
        size = ctypes.c_uint64(4096)
        msg = ctypes.create_string_buffer(4096)
        code = self._lib.ti_get_last_error(ctypes.byref(size), msg)
        if code != 0 or not handle:
            self._lib.ti_set_last_error(0, None)  # the error stays set otherwise, and a retry would report it
            raise error(f"Taichi C API error {code} {what}: {msg.value.decode(errors='replace')}")
        return handle

    def bind(self, name: str, arrays: dict[str, np.ndarray]) -> "Launch":
        """Arguments for kernel ``name``, built once by its table: ndarrays by name, scalars set per launch."""
        import numpy as np

        from . import launch

        spec = self.signature[name]
        args = (_Arg * len(spec))()
        keep = []
        for k, a, arr in launch.ndarrays(spec, arrays, name):
            buf = arr if arr.nbytes else np.zeros(1, arr.dtype)  # an empty array still needs an address
            keep.append(buf)
            nd = args[k].value.ndarray
            nd.memory = self._checked(self._lib.ti_import_cpu_memory(self._rt, buf.ctypes.data, buf.nbytes),
                                      f"importing {a['name']}")
            nd.shape.dim_count = a["ndim"]
            for i, s in enumerate(arr.shape[:a["ndim"]]):
                nd.shape.dims[i] = s
            n_elem = len(a["elem_shape"])
            nd.elem_shape.dim_count = n_elem
            for i, s in enumerate(a["elem_shape"]):
                nd.elem_shape.dims[i] = s
            nd.elem_type = _DATA_TYPES[a["dtype"]]
            args[k].type = _ARG_NDARRAY
        return Launch(self, self.kernel(name), args, keep, spec, name)


class Launch:
    """One kernel with its arrays bound: call it with its scalar arguments by name."""

    def __init__(self, module: Module, kernel, args, keep, spec: list[dict], name: str):
        self._module, self._kernel, self._args, self._keep = module, kernel, args, keep
        self._spec, self._name = spec, name

    def __call__(self, **values) -> None:
        from . import launch

        for k, a, v in launch.scalars(self._spec, values, self._name):
            arg = self._args[k]
            if a["dtype"] == "i32":
                arg.type, arg.value.i32 = _ARG_I32, v
            else:
                arg.type, arg.value.f32 = _ARG_F32, v
        lib, rt = self._module._lib, self._module._rt
        lib.ti_launch_kernel(rt, self._kernel, len(self._args), self._args)
        lib.ti_wait(rt)
        self._module._checked(1, "launching a kernel")


_LOADED: dict[str, Module] = {}
_PRELOAD: dict[str, object] = {}
_SPARE: list = []  # a C runtime created ahead by ``preload``, taken by the next Module


def _spare_runtime() -> None:
    """Create the C runtime now (a quarter of a second, needing no module), for the next Module.

    One that cannot be created is left for Module to create again and report."""
    lib = _c_api()
    rt = lib.ti_create_runtime(_ARCH_X64, 0)
    size = ctypes.c_uint64(4096)
    code = lib.ti_get_last_error(ctypes.byref(size), ctypes.create_string_buffer(4096))
    if code != 0 or not rt:
        lib.ti_set_last_error(0, None)
        return
    _SPARE.append(rt)


def _drop_spare() -> None:
    while _SPARE:
        _c_api().ti_destroy_runtime(_SPARE.pop())


def _load_now(background: bool = False) -> Module:
    if _LOADED:  # the process's one module, keyed when it loaded (hashing the sources again costs 2 ms a run)
        return next(iter(_LOADED.values()))
    key = module_key()
    if key not in _LOADED:
        path, signature, fresh = _ensure(background=background)
        try:
            module = Module(path, signature)
        except _LoadError as exc:
            if not fresh:  # it verified, yet the C API refuses it: build it again, once
                identity = _identity(path)
                path, signature, fresh = _ensure(broken=(identity, f"the C API could not load it: {exc}"))
                try:
                    module = Module(path, signature)
                except _LoadError as again:
                    exc = again
                else:
                    _LOADED[key] = module
                    return module
            _discard(path, _identity(path))
            raise AotError(f"the kernel cache {path} does not load even freshly built ({exc}); "
                           f"removed it, so the next run builds it again") from None
        _LOADED[key] = module
    return _LOADED[key]


def preload(background: bool = False) -> None:
    """Start ``load(background)`` in a background thread, to overlap it with reading input.

    The C calls release the GIL. The thread is not a daemon, so a process
    that exits early still waits for it rather than unloading the library
    under it.
    """
    if _LOADED or "thread" in _PRELOAD:
        return

    def work():
        try:
            if not _SPARE:
                with contextlib.suppress(AotError):
                    _spare_runtime()  # first: the C runtime starts while the module is found and verified
            _load_now(background)
        except BaseException as exc:  # handed to the caller of load()
            _PRELOAD["error"] = exc
            _drop_spare()  # a module that will not load (or is being built) needs no runtime

    _PRELOAD["thread"] = thread = threading.Thread(target=work, name="taichi-fibre-aot")
    thread.start()


def load(background: bool = False) -> Module:
    """The process's one loaded module (built first if this key has none).

    ``background``: a key without a module is built by a detached process and
    ``Building`` is raised (``_ensure``), for the caller to use the front end meanwhile.
    """
    thread = _PRELOAD.pop("thread", None)
    if thread is not None:
        thread.join()
        error = _PRELOAD.pop("error", None)
        if error is not None and not (isinstance(error, Building) and not background):
            raise error
    return _load_now(background)


if __name__ == "__main__":
    build(Path(sys.argv[1]))
