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

import ctypes
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

KERNELS = ("advance", "energies")
_SOURCES = ("solver.py", "laws.py", "layout.py", "runtime.py", "aot.py")  # kernels and compile settings
_ARCH_X64 = 4
_ARG_I32, _ARG_NDARRAY = 0, 2
_DTYPES = {"f64": (2, np.float64), "i32": (5, np.int32)}


class AotError(RuntimeError):
    """The AOT module could not be built or loaded."""


# --- C structures of taichi_core.h (1.7) ------------------------------------
class _NdShape(ctypes.Structure):
    _fields_ = [("dim_count", ctypes.c_uint32), ("dims", ctypes.c_uint32 * 16)]


class _NdArray(ctypes.Structure):
    _fields_ = [("memory", ctypes.c_void_p), ("shape", _NdShape), ("elem_shape", _NdShape),
                ("elem_type", ctypes.c_uint32)]


class _Tensor(ctypes.Structure):  # sizes the argument union like the C one
    _fields_ = [("type", ctypes.c_uint32), ("length", ctypes.c_uint32), ("data", ctypes.c_uint64 * 16)]


class _ArgValue(ctypes.Union):
    _fields_ = [("i32", ctypes.c_int32), ("ndarray", _NdArray), ("tensor", _Tensor)]


class _Arg(ctypes.Structure):
    _fields_ = [("type", ctypes.c_uint32), ("value", _ArgValue)]


def _taichi_dir() -> Path:
    spec = importlib.util.find_spec("taichi")  # finds the package without importing it
    if spec is None or not spec.submodule_search_locations:
        raise AotError("the taichi package is not installed")
    return Path(spec.submodule_search_locations[0])


def module_key() -> str:
    """Hash of the kernel sources and settings, the Taichi version and the machine."""
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    h.update(importlib.metadata.version("taichi").encode())
    h.update(f"{os.uname().machine} {os.cpu_count()}".encode())  # the thread count is compiled in
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where built modules are kept: $TAICHI_FIBRE_CACHE, else the user's cache folder."""
    root = os.environ.get("TAICHI_FIBRE_CACHE") or \
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "taichi-fibre"
    return Path(root) / "kernels"


def ensure_built() -> Path:
    """The module folder for this key, building it in a child process if missing."""
    final = cache_dir() / module_key()
    if (final / "signature.json").is_file():
        return final
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=final.parent))
    except OSError as exc:
        raise AotError(f"cannot write the kernel cache {final.parent}: {exc.strerror}") from None
    try:
        proc = subprocess.run([sys.executable, "-m", "taichi_fibre.engine.aot", str(tmp)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            raise AotError(f"building the engine's AOT module failed: {tail[0]}")
        try:
            os.replace(tmp, final)  # atomic: a reader sees no module or a whole one
        except OSError:
            if not (final / "signature.json").is_file():  # not another process's finished build
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def build(out: Path) -> None:
    """Compile the kernels into an AOT module in ``out`` (run in a child process)."""
    import taichi as ti

    from . import runtime, solver

    runtime.init(arch="cpu", backend="jit")
    mod = ti.aot.Module(arch=ti.x64)
    signature = {}
    for name in KERNELS:
        kernel = getattr(solver, name)
        mod.add_kernel(kernel)
        args = []
        for a in kernel._primal.arguments:
            ann = a.annotation
            if hasattr(ann, "ndim"):  # an ndarray; a vector element adds trailing dimensions
                elem = ann.dtype
                shape = list(elem.get_shape()) if hasattr(elem, "get_shape") else []
                dtype = str(elem.dtype if shape else elem)
                args.append({"name": a.name, "kind": "ndarray", "ndim": ann.ndim, "elem_shape": shape,
                             "dtype": dtype})
            else:
                args.append({"name": a.name, "kind": "scalar", "dtype": str(ann)})
        signature[name] = args
    mod.save(str(out))
    (out / "signature.json").write_text(json.dumps(signature, indent=1))


class Module:
    """A loaded AOT module: one C-API runtime on the CPU and its kernels."""

    def __init__(self, path: Path):
        lib_dir = _taichi_dir() / "_lib"
        os.environ.setdefault("TI_LIB_DIR", str(lib_dir / "runtime"))  # the runtime bitcode the C API links
        lib = ctypes.CDLL(str(lib_dir / "c_api" / "lib" / "libtaichi_c_api.so"))
        vp = ctypes.c_void_p
        for fn, res, argt in (
            ("ti_create_runtime", vp, [ctypes.c_uint32, ctypes.c_uint32]),
            ("ti_load_aot_module", vp, [vp, ctypes.c_char_p]),
            ("ti_get_aot_module_kernel", vp, [vp, ctypes.c_char_p]),
            ("ti_import_cpu_memory", vp, [vp, vp, ctypes.c_size_t]),
            ("ti_launch_kernel", None, [vp, vp, ctypes.c_uint32, vp]),
            ("ti_wait", None, [vp]),
            ("ti_get_last_error", ctypes.c_int, [ctypes.POINTER(ctypes.c_uint64), ctypes.c_char_p]),
        ):
            getattr(lib, fn).restype = res
            getattr(lib, fn).argtypes = argt
        self._lib = lib
        self._rt = self._checked(lib.ti_create_runtime(_ARCH_X64, 0), "creating the CPU runtime")
        self._mod = self._checked(lib.ti_load_aot_module(self._rt, str(path).encode()), f"loading {path}")
        self.signature = json.loads((path / "signature.json").read_text())
        self._kernels: dict[str, int] = {}

    def kernel(self, name: str):
        """Kernel ``name``, compiled from the module's LLVM IR on first use."""
        if name not in self._kernels:
            self._kernels[name] = self._checked(self._lib.ti_get_aot_module_kernel(self._mod, name.encode()), name)
        return self._kernels[name]

    def _checked(self, handle, what: str):
        size = ctypes.c_uint64(4096)
        msg = ctypes.create_string_buffer(4096)
        code = self._lib.ti_get_last_error(ctypes.byref(size), msg)
        if code != 0 or not handle:
            raise AotError(f"Taichi C API error {code} {what}: {msg.value.decode(errors='replace')}")
        return handle

    def bind(self, name: str, arrays: dict[str, np.ndarray]) -> "Launch":
        """Arguments for kernel ``name``, built once: ndarrays by name, scalars set per launch."""
        spec = self.signature[name]
        args = (_Arg * len(spec))()
        keep = []
        for k, a in enumerate(spec):
            if a["kind"] == "scalar":
                args[k].type = _ARG_I32
                continue
            arr = arrays[a["name"]]
            code, dtype = _DTYPES[a["dtype"]]
            n_elem = len(a["elem_shape"])
            if arr.dtype != dtype or not arr.flags.c_contiguous or arr.ndim != a["ndim"] + n_elem \
                    or list(arr.shape[arr.ndim - n_elem:]) != a["elem_shape"]:
                raise AotError(f"{name}: argument {a['name']} has shape {arr.shape} {arr.dtype}")
            buf = arr if arr.nbytes else np.zeros(1, dtype)  # an empty array still needs an address
            keep.append(buf)
            nd = args[k].value.ndarray
            nd.memory = self._checked(self._lib.ti_import_cpu_memory(self._rt, buf.ctypes.data, buf.nbytes),
                                      f"importing {a['name']}")
            nd.shape.dim_count = a["ndim"]
            for i, s in enumerate(arr.shape[:a["ndim"]]):
                nd.shape.dims[i] = s
            nd.elem_shape.dim_count = n_elem
            for i, s in enumerate(a["elem_shape"]):
                nd.elem_shape.dims[i] = s
            nd.elem_type = code
            args[k].type = _ARG_NDARRAY
        return Launch(self, self.kernel(name), args, keep)


class Launch:
    """One kernel with its arguments bound: call it with the scalar arguments."""

    def __init__(self, module: Module, kernel, args, keep):
        self._module, self._kernel, self._args, self._keep = module, kernel, args, keep
        self._scalars = [k for k in range(len(args)) if args[k].type == _ARG_I32]

    def __call__(self, *scalars: int) -> None:
        for k, v in zip(self._scalars, scalars, strict=True):
            self._args[k].value.i32 = int(v)
        lib, rt = self._module._lib, self._module._rt
        lib.ti_launch_kernel(rt, self._kernel, len(self._args), self._args)
        lib.ti_wait(rt)
        self._module._checked(1, "launching a kernel")


_LOADED: dict[str, Module] = {}
_PRELOAD: dict[str, object] = {}


def _load_now() -> Module:
    key = module_key()
    if key not in _LOADED:
        module = Module(ensure_built())
        module.kernel("advance")  # the one every run needs
        _LOADED[key] = module
    return _LOADED[key]


def preload() -> None:
    """Start ``load`` in a background thread, to overlap it with reading input.

    The C calls release the GIL. The thread is not a daemon, so a process
    that exits early still waits for it rather than unloading the library
    under it.
    """
    if _LOADED or "thread" in _PRELOAD:
        return

    def work():
        try:
            _load_now()
        except BaseException as exc:  # handed to the caller of load()
            _PRELOAD["error"] = exc

    _PRELOAD["thread"] = thread = threading.Thread(target=work, name="taichi-fibre-aot")
    thread.start()


def load() -> Module:
    """The process's one loaded module (built first if this key has none)."""
    thread = _PRELOAD.pop("thread", None)
    if thread is not None:
        thread.join()
        error = _PRELOAD.pop("error", None)
        if error is not None:
            raise error
    return _load_now()


if __name__ == "__main__":
    build(Path(sys.argv[1]))
