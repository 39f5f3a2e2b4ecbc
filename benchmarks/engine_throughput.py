"""One throughput measurement in a fresh process (the thread count is fixed at init).

python -m benchmarks.engine_throughput --fibres N --threads T --ball-steps S [--minimal]
prints one JSON line: balls x steps / wall time of the kernel launches alone.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


UNRETTED = ROOT / "scenarios" / "unretted.yaml"
YARN = ROOT / "benchmarks" / "yarn_7_friction.yaml"


def full_model_batch(n_fibres: int, scenario: Path = UNRETTED):
    """The unretted fibre (or ``scenario``'s specimen, e.g. the 7-strand yarn), n_fibres copies,
    bonds made unbreakable so every fibre runs all steps, pulled at one speed (a scheduled pull
    pauses at its switch: the kernel would stop advancing it)."""
    import dataclasses

    from taichi_fibre.engine.state import Batch
    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario

    scn = load_scenario(scenario).with_overrides({"solver.grip_schedule": False})
    p = prepare_all([scn])[0]
    for name in ("tensile_strength", "shear_strength"):
        p.specimen.bond_prop[name][:] = np.inf
    control = dataclasses.replace(p.loading.control, max_steps=2**31 - 1, record_every=2**31 - 1)
    return Batch([p.specimen] * n_fibres, [control] * n_fibres, record_capacity=4), p.plan.n_balls


def minimal_kernel():
    """Axial springs only: the same chain, same loop structure, nothing else."""
    import taichi as ti

    @ti.kernel
    def axial(x: ti.types.ndarray(dtype=ti.f64, ndim=2), v: ti.types.ndarray(dtype=ti.f64, ndim=2),
              f: ti.types.ndarray(dtype=ti.f64, ndim=2), k: ti.f64, m: ti.f64, l0: ti.f64, dt: ti.f64,
              n_steps: ti.i32):
        ti.loop_config(block_dim=1)
        for fib in range(x.shape[0]):
            nb = x.shape[1]
            for _ in range(n_steps):
                for i in range(nb):
                    f[fib, i] = 0.0
                for i in range(nb - 1):
                    t = k * (x[fib, i + 1] - x[fib, i] - l0)
                    f[fib, i] = f[fib, i] + t
                    f[fib, i + 1] = f[fib, i + 1] - t
                for i in range(1, nb):
                    v[fib, i] = v[fib, i] + f[fib, i] / m * dt
                    x[fib, i] = x[fib, i] + v[fib, i] * dt

    return axial


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fibres", type=int, required=True)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--ball-steps", type=float, default=2e7)
    ap.add_argument("--minimal", action="store_true")
    ap.add_argument("--scenario", type=Path, default=UNRETTED, help="the specimen (default the unretted fibre)")
    args = ap.parse_args()

    import os

    from taichi_fibre.engine import runtime

    # All cores: what a user gets (the AOT module through the C API); a thread cap
    # or the minimal kernel (written here, so compiled here): Taichi's front end.
    all_cores = args.threads is None or args.threads == os.cpu_count()
    if args.minimal or not all_cores:
        rt = runtime.init(threads=args.threads, backend="jit")
    else:
        rt = runtime.init()
    b, n_balls = full_model_batch(args.fibres, args.scenario)
    steps = max(50, int(args.ball_steps / (args.fibres * n_balls)))
    if args.minimal:
        kernel = minimal_kernel()
        x = np.tile(np.arange(n_balls) * 0.34e-3, (args.fibres, 1)) * 1.001
        v = np.zeros_like(x)
        f = np.zeros_like(x)
        k, m, dt = 2.72e6, 3.05e-8, 3.38e-8
        kernel(x, v, f, k, m, 0.34e-3, dt, 10)
        t0 = time.perf_counter()
        kernel(x, v, f, k, m, 0.34e-3, dt, steps)
        wall = time.perf_counter() - t0
    else:
        b.advance(10)
        c0, t0 = time.process_time(), time.perf_counter()
        b.advance(steps)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if not (b.steps == 10 + steps).all():  # a fibre that stopped early did not do the work counted
            raise SystemExit(f"a fibre stopped before {10 + steps} steps (at {int(b.steps.min())}): no throughput")
    out = {"fibres": args.fibres, "threads": args.threads, "steps": steps, "balls": n_balls,
           "wall_s": wall, "ball_steps_per_s": args.fibres * n_balls * steps / wall,
           "model": "minimal" if args.minimal else "full", "backend": rt.backend}
    if args.scenario != UNRETTED:
        out["scenario"] = args.scenario.name
    if not args.minimal:  # the CPU seconds of the process over the timed steps (a shared machine's wall
        # time counts the waits for a core); the pairs touching at the end, not bonded (the yarn's strand on strand)
        out["cpu_s"] = cpu
        out["ball_steps_per_cpu_s"] = args.fibres * n_balls * steps / cpu
        touching = b.contacts(0)
        out["contacts_unbonded"] = int((~touching.bonded).sum())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
