"""One straight unretted fibre's kernel throughput in two checkouts, paired runs taking turns.

python -m benchmarks.versus ROOT_A ROOT_B [--pairs 7] [--ball-steps 2e7]

Each run is a fresh process that imports taichi_fibre and benchmarks from its ROOT (a git
worktree of the commit to measure: ``git worktree add --detach /tmp/base <commit>``), builds
``engine_throughput.full_model_batch(1)`` (the unretted fibre, bonds unbreakable) and times
``advance`` in wall seconds and in the process's CPU seconds (``time.process_time``: on a shared
machine the wall time counts the waits for a core, the CPU time does not), on the front end
with one thread and on the default runtime (the AOT module, what ``fibre run`` uses). Prints
per mode the medians and the median of the pairwise ratios A / B, and one JSON line.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

WORKER = r"""
import json, sys, time
root, mode, ball_steps = sys.argv[1], sys.argv[2], float(sys.argv[3])
sys.path.insert(0, root)
import taichi_fibre
assert taichi_fibre.__file__.startswith(root), taichi_fibre.__file__
from taichi_fibre.engine import runtime
rt = runtime.init(threads=1, backend="jit") if mode == "jit1" else runtime.init()
from benchmarks.engine_throughput import full_model_batch
b, n = full_model_batch(1)
steps = int(ball_steps / n)
b.advance(10)
c0, w0 = time.process_time(), time.perf_counter()
b.advance(steps)
cpu, wall = time.process_time() - c0, time.perf_counter() - w0
print(json.dumps({"backend": rt.backend, "steps": steps, "balls": n, "cpu_s": cpu, "wall_s": wall,
                  "ball_steps_per_cpu_s": n * steps / cpu, "ball_steps_per_s": n * steps / wall}))
"""


def once(root: str, mode: str, ball_steps: float) -> dict:
    out = subprocess.run([sys.executable, "-c", WORKER, root, mode, str(ball_steps)], cwd="/",
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root_a")
    ap.add_argument("root_b")
    ap.add_argument("--pairs", type=int, default=7)
    ap.add_argument("--ball-steps", type=float, default=2e7)
    args = ap.parse_args()
    report = {}
    for mode in ("jit1", "aot"):
        once(args.root_a, mode, 1e5), once(args.root_b, mode, 1e5)  # warm the kernel caches
        a, b = [], []
        for _ in range(args.pairs):
            a.append(once(args.root_a, mode, args.ball_steps))
            b.append(once(args.root_b, mode, args.ball_steps))
        row = {}
        for key in ("ball_steps_per_cpu_s", "ball_steps_per_s"):
            ratios = [x[key] / y[key] for x, y in zip(a, b)]
            row[key] = {"median_a": statistics.median(x[key] for x in a), "median_b": statistics.median(y[key] for y in b),
                        "ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios)}
            print(f"{mode:5s} {key:22s} A {row[key]['median_a'] / 1e6:7.3f} M  B {row[key]['median_b'] / 1e6:7.3f} M  "
                  f"A/B median {row[key]['ratio_median']:.3f} ({row[key]['ratio_min']:.3f} to {row[key]['ratio_max']:.3f})")
        report[mode] = row
    print(json.dumps({"a": args.root_a, "b": args.root_b, "pairs": args.pairs, **report}))


if __name__ == "__main__":
    main()
