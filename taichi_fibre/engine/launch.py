"""One argument table per kernel, and the one binding of a batch's arrays to it (JIT and AOT).

A kernel's table lists its arguments in order: an ndarray by its name in
the batch (``Batch`` attributes, plus ``rec`` and ``out``), its dtype, its
dimensions and the shape of its elements; a scalar by its name and dtype.
The table is read from the kernel's annotations (``table``); the AOT build
saves it with the module, so both backends bind by the same names and
checks, and a scalar keeps the type its kernel declares.
"""
from __future__ import annotations

import numpy as np

KERNELS = ("advance", "energies", "echo_scalars")
NDARRAY_DTYPES = {"f64": np.float64, "i32": np.int32}
# Scalar types a kernel may take. Taichi 1.7's C API (the AOT backend) passes 32-bit scalars only
# (a 64-bit one is refused at launch), so the table refuses the others rather than convert them.
SCALAR_DTYPES = {"i32": int, "f32": float}
_INT_RANGE = {"i32": 2**31}


def table(kernel) -> list[dict]:
    """The argument table of a Taichi kernel, from its annotations."""
    args = []
    for a in kernel._primal.arguments:
        ann = a.annotation
        if hasattr(ann, "ndim"):  # an ndarray; a vector element adds trailing dimensions
            elem = ann.dtype
            shape = list(elem.get_shape()) if hasattr(elem, "get_shape") else []
            dtype = str(elem.dtype if shape else elem)
            args.append({"name": a.name, "kind": "ndarray", "ndim": ann.ndim, "elem_shape": shape, "dtype": dtype})
        else:
            args.append({"name": a.name, "kind": "scalar", "dtype": str(ann)})
    check(args, kernel.__name__ if hasattr(kernel, "__name__") else "kernel")
    return args


def check(args, name: str) -> None:
    """Raise ValueError unless ``args`` is a well-formed argument table."""
    if not isinstance(args, list):
        raise ValueError(f"{name}: no argument list")
    for a in args:
        if not isinstance(a, dict) or not isinstance(a.get("name"), str):
            raise ValueError(f"{name}: an argument without a name")
        if a.get("kind") == "scalar":
            if a.get("dtype") not in SCALAR_DTYPES:
                raise ValueError(f"{name}: scalar {a['name']} has type {a.get('dtype')!r}, not one of "
                                 f"{', '.join(SCALAR_DTYPES)} (what both backends pass; a 64-bit value goes in an ndarray)")
            continue
        shape, ndim = a.get("elem_shape"), a.get("ndim")
        if a.get("kind") != "ndarray" or a.get("dtype") not in NDARRAY_DTYPES or type(ndim) is not int \
                or not 0 <= ndim <= 16 or not isinstance(shape, list) or len(shape) > 16 \
                or not all(type(d) is int and d >= 0 for d in shape):
            raise ValueError(f"{name}: argument {a['name']} is malformed")


def ndarrays(args: list[dict], arrays: dict[str, np.ndarray], name: str):
    """(index, table entry, array) of each ndarray argument, the array checked against its entry."""
    for k, a in enumerate(args):
        if a["kind"] != "ndarray":
            continue
        arr = arrays[a["name"]]
        n_elem = len(a["elem_shape"])
        if arr.dtype != NDARRAY_DTYPES[a["dtype"]] or not arr.flags.c_contiguous or arr.ndim != a["ndim"] + n_elem \
                or list(arr.shape[arr.ndim - n_elem:]) != a["elem_shape"]:
            raise ValueError(f"{name}: argument {a['name']} has shape {arr.shape} {arr.dtype}")
        yield k, a, arr


def scalars(args: list[dict], values: dict, name: str):
    """(index, table entry, value) of each scalar argument, ``values[name]`` of its declared type."""
    wanted = [a["name"] for a in args if a["kind"] == "scalar"]
    if sorted(values) != sorted(wanted):
        raise TypeError(f"{name} takes the scalars {', '.join(wanted) or 'none'}, got {', '.join(values) or 'none'}")
    for k, a in enumerate(args):
        if a["kind"] != "scalar":
            continue
        kind, v = SCALAR_DTYPES[a["dtype"]], values[a["name"]]
        if kind is int and (isinstance(v, (bool, float)) or not -_INT_RANGE[a["dtype"]] <= int(v) < _INT_RANGE[a["dtype"]]):
            raise TypeError(f"{name}: scalar {a['name']} is {a['dtype']}, got {v!r}")
        yield k, a, kind(v)


def jit_call(kernel, args: list[dict], arrays: dict[str, np.ndarray], values: dict, name: str) -> None:
    """Launch ``kernel`` through Taichi's Python front end, arguments bound by the table."""
    bound: list = [None] * len(args)
    for k, _, arr in ndarrays(args, arrays, name):
        bound[k] = arr
    for k, _, v in scalars(args, values, name):
        bound[k] = v
    kernel(*bound)


def run(name: str, arrays: dict[str, np.ndarray], bound: dict, **values) -> None:
    """Launch kernel ``name`` of ``solver`` by the backend ``runtime`` set up; ``bound`` keeps what
    binding ``arrays`` made (the caller's, one per set of arrays)."""
    from . import runtime

    backend = (runtime.current() or runtime.init()).backend
    key = (backend, name)
    if backend == "aot":
        if key not in bound:
            from . import aot

            bound[key] = aot.load().bind(name, arrays)
        bound[key](**values)
    else:
        from . import solver

        kernel = getattr(solver, name)
        if key not in bound:
            bound[key] = table(kernel)
        jit_call(kernel, bound[key], arrays, values, name)


def echo(a: int, b: float) -> np.ndarray:
    """``solver.echo_scalars`` on the current backend: [a, b] as the kernel received them."""
    out = np.zeros(2)
    run("echo_scalars", {"out": out}, {}, a=a, b=b)
    return out
