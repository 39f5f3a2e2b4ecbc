"""`python -m benchmarks`: taichi-fibre against LAMMPS BPM and this machine's limit.

Prints a table and writes benchmarks/results/latest.json. Every figure is
measured in this run on this machine; LAMMPS parts are skipped with a note
when `lmp` is not installed (pip install -e ".[bench]").
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results") / "latest.json"


def throughput(fibres: int, threads: int, ball_steps: float, minimal: bool = False, scenario: Path | None = None) -> dict:
    cmd = [sys.executable, "-m", "benchmarks.engine_throughput", "--fibres", str(fibres), "--threads",
           str(threads), "--ball-steps", str(ball_steps)] + (["--minimal"] if minimal else []) \
        + (["--scenario", str(scenario)] if scenario else [])
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def fibre_run_wall(scenario: Path, cache_dir: str) -> float:
    """Wall time of `fibre run SCENARIO --json` as a whole process."""
    exe = Path(sys.executable).with_name("fibre")
    exe = str(exe) if exe.exists() else shutil.which("fibre")
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=f"{cache_dir}/taichi", TAICHI_FIBRE_CACHE=f"{cache_dir}/fibre")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([exe, "run", str(scenario), "--json", "--out", f"{tmp}/o", "--no-plot"], env=env,
                       capture_output=True, check=True)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run of the harness)")
    ap.add_argument("--yarn", type=int, metavar="ROUNDS", default=0,
                    help="only the yarn against LAMMPS, ROUNDS rounds taking turns (prints; writes results/yarn.json)")
    args = ap.parse_args()
    scale = 0.1 if args.quick else 1.0
    cores = os.cpu_count() or 1
    if args.yarn:
        from rich.console import Console

        from . import lammps

        notes: list = []
        rows = yarn_rows(scale, cores, lammps.find_lmp(), notes, repeats=args.yarn)
        path = OUT.with_name("yarn.json")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"machine": {"cores": cores}, "yarn": rows, "notes": notes}, indent=2) + "\n")
        Console().print(yarn_table(rows))
        for n in notes:
            print(f"note: {n}")
        print(f"\nwrote {path.relative_to(ROOT)}")
        return

    from taichi_fibre.engine import runtime

    runtime.init()
    from taichi_fibre.runner import prepare_all, run_batch
    from taichi_fibre.scenario import load_scenario

    from . import lammps

    unretted = ROOT / "scenarios" / "unretted.yaml"
    scn = load_scenario(unretted)
    plan = prepare_all([scn])[0].plan
    report: dict = {"machine": {"cores": cores}, "engine": [], "minimal": [], "lammps": [], "notes": []}

    # 1. engine throughput, full model
    for fibres in (1, 64, 1024):
        for threads in (1, cores):
            report["engine"].append(throughput(fibres, threads, 2e7 * scale))
    # 3a. minimal kernel (axial springs only)
    for fibres, threads in ((1, 1), (1024, 1), (1024, cores)):
        report["minimal"].append(throughput(fibres, threads, 5e7 * scale, minimal=True))

    # 3b. the full model in plain NumPy, vectorised over fibres
    from taichi_fibre.runner import build_batch

    from taichi_fibre.engine.numpy_model import NumpyChains

    for fibres in (1, 1024):
        ref = NumpyChains(build_batch(prepare_all([scn]) * fibres))
        ref.step()
        steps = max(5, int(2e6 * scale / (fibres * plan.n_balls)))
        t0 = time.perf_counter()
        for _ in range(steps):
            ref.step()
        wall = time.perf_counter() - t0
        report.setdefault("numpy", []).append({"fibres": fibres, "threads": "numpy", "steps": steps, "wall_s": wall,
                                               "ball_steps_per_s": fibres * plan.n_balls * steps / wall})

    # 2. LAMMPS BPM, same fibre, same step
    lmp = lammps.find_lmp()
    if lmp is None:
        report["notes"].append("LAMMPS not installed: pip install -e '.[bench]' (lammps[mpi]); peer rows skipped")
    else:
        for side, ranks in ((1, 1), (1, 2), (32, 1), (32, 2)):
            steps = max(100, int(2e7 * scale / (side * side * plan.n_balls)))
            try:
                report["lammps"].append(lammps.run(scn, plan, side, ranks, velocity=1.0, steps=steps, halt=False, lmp=lmp))
            except Exception as exc:  # report, do not hide
                report["notes"].append(f"LAMMPS {side * side} fibres on {ranks} ranks failed: {exc}")

    # 2b. the 7-strand twisted yarn held by friction (contacts on), against LAMMPS on the same balls and bonds
    report["yarn"] = yarn_rows(scale, cores, lmp, report["notes"])

    # 4. time to an answer
    closed = plan.gauge_length_m * scn.bond.tensile_strength / scn.bond.modulus
    run_batch([scn])  # warm the kernels
    t0 = time.perf_counter()
    r = run_batch([scn])[0]
    wall = time.perf_counter() - t0
    answer = {"ours": {"elongation_mm": r.elongation_mm, "closed_form_mm": closed * 1e3,
                       "error_percent": (r.elongation_mm / (closed * 1e3) - 1) * 100,
                       "steps_to_break": int(r.steps), "wall_s_in_process": wall}}
    if lmp is not None:
        for v, label in ((1.0, "lammps_1m_per_s"), (plan.simulated_pull_velocity_m_per_s, "lammps_our_speed")):
            t0 = time.perf_counter()
            lr = lammps.run(scn, plan, 1, 1, velocity=v, steps=10**6, halt=True, lmp=lmp)
            lr["whole_process_wall_s"] = time.perf_counter() - t0
            lr["error_percent"] = (lr["extension_m"] / closed - 1) * 100
            answer[label] = lr
    with tempfile.TemporaryDirectory() as cache:
        answer["fibre_run_json_first_s"] = fibre_run_wall(unretted, cache)   # empty kernel cache
        answer["fibre_run_json_second_s"] = fibre_run_wall(unretted, cache)  # cache filled by the first
    report["time_to_answer"] = answer

    # 5. growth with fibre length
    growth = []
    for length in ("25 mm", "50 mm", "100 mm"):
        s = scn.with_overrides({"fibre.length": length})
        t0 = time.perf_counter()
        g = run_batch([s])[0]
        growth.append({"length": length, "n_balls": g.n_balls, "steps": g.steps, "wall_s": time.perf_counter() - t0,
                       "ball_steps": g.steps * g.n_balls, "ball_steps_per_n2": g.steps / g.n_balls})
    report["growth"] = growth

    # memory of the batch arrays per fibre (engine state, not the Python process)
    p = prepare_all([scn])[0]
    b = build_batch([p] * 100)
    per_fibre = sum(a.nbytes for a in vars(b).values() if hasattr(a, "nbytes")) / 100
    curve = b.curve_records.nbytes / 100
    report["memory"] = {"bytes_per_fibre": per_fibre, "of_which_curve_records": curve,
                        "estimate_100000_fibres_GiB": per_fibre * 1e5 / 2**30}

    report["targets"] = targets(report)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(report, indent=2) + "\n")
    print_table(report)
    print(f"\nwrote {OUT.relative_to(ROOT)}")


YARN = ROOT / "benchmarks" / "yarn_7_friction.yaml"


def yarn_rows(scale: float, cores: int, lmp: str | None, notes: list, repeats: int = 1) -> list[dict]:
    """The 7-strand yarn held by friction (contacts on): taichi-fibre on 1 thread and all cores, LAMMPS
    (benchmarks/yarn_bpm.lmp on the same balls, bonds and start, written from our specimen) on 1 and 2
    ranks, the same steps; ``repeats`` rounds, the codes taking turns (a shared machine drifts)."""
    import numpy as np

    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario

    from . import lammps

    scn = load_scenario(YARN)
    yp = prepare_all([scn])[0]
    for name in ("tensile_strength", "shear_strength"):  # unbreakable, as engine_throughput makes them
        yp.specimen.bond_prop[name][:] = np.inf
    rows = []
    for _ in range(repeats):
        for n in (1, 2):
            ours = dict(throughput(1, cores if n == 2 else 1, 2e7 * scale, scenario=YARN), code="taichi-fibre")
            rows.append(ours)
            if lmp is None:
                continue
            try:  # the same steps as timed in ours
                rows.append(dict(lammps.run_yarn(yp.specimen, scn, yp.plan.timestep_s, ours["steps"], n, lmp=lmp),
                                 code="LAMMPS"))
            except Exception as exc:  # report, do not hide
                notes.append(f"LAMMPS yarn on {n} ranks failed: {exc}")
    return rows


def yarn_table(rows: list[dict]):
    from rich.table import Table

    ty = Table(title="7-strand twisted yarn held by friction, contacts on (benchmarks/yarn_7_friction.yaml)")
    for col in ("code", "threads/ranks", "balls", "steps", "contacts at the end", "M ball-steps/s",
                "M ball-steps per CPU-s"):
        ty.add_column(col, justify="right")
    for e in rows:
        contacts = e.get("contacts_unbonded", e.get("contacts"))
        per_cpu = e.get("ball_steps_per_cpu_s")
        ty.add_row(e["code"] if e["code"] == "LAMMPS" else f"taichi-fibre ({e.get('backend', 'jit')})",
                   str(e.get("threads", e.get("ranks"))), str(e.get("balls", e.get("atoms"))), str(e["steps"]),
                   "-" if contacts is None else f"{contacts:g}", f"{e['ball_steps_per_s'] / 1e6:.3f}",
                   "-" if per_cpu is None else f"{per_cpu / 1e6:.3f}")
    return ty


def targets(report: dict) -> list[dict]:
    """The issue's targets as ratios from this run (None where a peer figure is missing)."""
    import math

    def eng(fibres, threads):
        return next((e["ball_steps_per_s"] for e in report["engine"] if e["fibres"] == fibres and e["threads"] == threads), None)

    def lmp(fibres, ranks):
        return next((e["ball_steps_per_s"] for e in report["lammps"] if e["fibres"] == fibres and e["ranks"] == ranks), None)

    cores = report["machine"]["cores"]
    mini = next(e["ball_steps_per_s"] for e in report["minimal"] if e["fibres"] == 1024 and e["threads"] == cores)
    a = report["time_to_answer"]
    g = report["growth"]
    exponent = math.log(g[-1]["ball_steps"] / g[0]["ball_steps"]) / math.log(g[-1]["n_balls"] / g[0]["n_balls"])

    def ratio(x, y):
        return x / y if x is not None and y else None

    rows = [
        ("full model, 1024 fibres, all cores / LAMMPS 1024 fibres, 2 ranks", ratio(eng(1024, cores), lmp(1024, 2)), ">= 3"),
        ("one fibre, 1 thread / LAMMPS one fibre, 1 rank", ratio(eng(1, 1), lmp(1, 1)), ">= 2"),
        ("steps for one unretted test within 0.2 % of the closed form", float(a["ours"]["steps_to_break"]), "<= 4000"),
        ("fibre run --json second run / LAMMPS whole run at 1 m/s",
         ratio(a["fibre_run_json_second_s"], a.get("lammps_1m_per_s", {}).get("whole_process_wall_s")), "<= 1"),
        ("full model / minimal kernel, 1024 fibres, all cores", ratio(eng(1024, cores), mini), ">= 0.3"),
        ("all cores / one thread, 1024 fibres", ratio(eng(1024, cores), eng(1024, 1)), ">= 1.7"),
        ("growth exponent of work per test with ball count", exponent, "<= 2"),
        ("memory of 100 000 fibres of 74 balls (GiB)", report["memory"]["estimate_100000_fibres_GiB"], "<= 2"),
    ]
    out = []
    for name, value, target in rows:
        op, bound = target.split()
        ok = None if value is None else (value >= float(bound) if op == ">=" else value <= float(bound) + 1e-9)
        out.append({"target": name, "value": value, "bound": target, "met": ok})
    return out


def print_table(report: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    c = Console()
    t = Table(title="throughput (million ball-steps per second), unretted fibre (74 balls)")
    for col in ("code", "fibres", "threads/ranks", "M ball-steps/s"):
        t.add_column(col, justify="right")
    for e in report["engine"]:
        t.add_row(f"taichi-fibre full model ({e.get('backend', 'jit')})", str(e["fibres"]), str(e["threads"]),
                  f"{e['ball_steps_per_s'] / 1e6:.2f}")
    for e in report["minimal"]:
        t.add_row("minimal axial-spring kernel", str(e["fibres"]), str(e["threads"]), f"{e['ball_steps_per_s'] / 1e6:.2f}")
    for e in report.get("numpy", []):
        t.add_row("full model in NumPy", str(e["fibres"]), "numpy", f"{e['ball_steps_per_s'] / 1e6:.2f}")
    for e in report["lammps"]:
        t.add_row("LAMMPS BPM", str(e["fibres"]), str(e["ranks"]), f"{e['ball_steps_per_s'] / 1e6:.2f}")
    c.print(t)
    c.print(yarn_table(report.get("yarn", [])))
    a = report["time_to_answer"]
    t2 = Table(title="time to an answer: one unretted test to the closed-form elongation")
    for col in ("run", "steps", "error (%)", "wall (s)"):
        t2.add_column(col, justify="right")
    o = a["ours"]
    t2.add_row("taichi-fibre (in process, kernels warm)", str(o["steps_to_break"]),
               f"{o['error_percent']:.4f}", f"{o['wall_s_in_process']:.4f}")
    for key in ("lammps_1m_per_s", "lammps_our_speed"):
        if key in a:
            lr = a[key]
            t2.add_row(f"LAMMPS ({key.removeprefix('lammps_')}), whole process", str(lr["steps"]),
                       f"{lr['error_percent']:.4f}", f"{lr['whole_process_wall_s']:.3f}")
    t2.add_row("fibre run --json, first run (empty kernel cache)", "", "", f"{a['fibre_run_json_first_s']:.3f}")
    t2.add_row("fibre run --json, second run", "", "", f"{a['fibre_run_json_second_s']:.3f}")
    c.print(t2)
    t3 = Table(title="growth with fibre length")
    for col in ("length", "balls", "steps", "ball-steps", "wall (s)"):
        t3.add_column(col, justify="right")
    for g in report["growth"]:
        t3.add_row(g["length"], str(g["n_balls"]), str(g["steps"]), str(g["ball_steps"]), f"{g['wall_s']:.3f}")
    c.print(t3)
    t4 = Table(title="targets (ratios from this run)")
    for col in ("target", "value", "bound", "met"):
        t4.add_column(col, justify="right")
    for row in report["targets"]:
        value = "-" if row["value"] is None else f"{row['value']:.3g}"
        t4.add_row(row["target"], value, row["bound"], {True: "yes", False: "NO", None: "-"}[row["met"]])
    c.print(t4)
    m = report["memory"]
    c.print(f"engine arrays: {m['bytes_per_fibre'] / 1024:.1f} KiB per fibre "
            f"({m['of_which_curve_records'] / 1024:.1f} KiB of them curve records); 100 000 fibres ~ "
            f"{m['estimate_100000_fibres_GiB']:.2f} GiB")
    for n in report["notes"]:
        c.print(f"note: {n}")


if __name__ == "__main__":
    main()
