"""`python -m benchmarks`: taichi-fibre against LAMMPS BPM and this machine's limit, every target
of the performance targets measured in one run.

Prints the tables, writes benchmarks/results/latest.json and, with ``--docs``, the targets'
table into docs/benchmarks.md between ``<!-- benchmarks:begin -->`` and ``<!-- benchmarks:end -->``
(``--docs-only``: from the last latest.json, measuring nothing). Every figure is measured in
this run on this machine; LAMMPS parts are skipped with a note when `lmp` is not installed
(pip install -e ".[bench]"), and their targets show "-". Step counts, stages and speeds are
read from the code's own plans and results, never assumed.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from . import table

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results") / "latest.json"
PAGE = ROOT / "docs" / "benchmarks.md"  # the targets' table, between its markers
UNRETTED = ROOT / "scenarios" / "unretted.yaml"
POPULATION = ROOT / "scenarios" / "population_unretted.yaml"
POPULATION_COUNT = 100_000


def throughput(fibres: int, threads: int, ball_steps: float, minimal: bool = False, scenario: Path | None = None) -> dict:
    cmd = [sys.executable, "-m", "benchmarks.engine_throughput", "--fibres", str(fibres), "--threads",
           str(threads), "--ball-steps", str(ball_steps)] + (["--minimal"] if minimal else []) \
        + (["--scenario", str(scenario)] if scenario else [])
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


# ---- the whole `fibre` command, as a user runs it ---------------------------------------------
SHIM = ("import importlib.util, sys; root = sys.argv.pop(1); "
        "spec = importlib.util.spec_from_file_location('taichi_fibre_cli', root + '/cli/__init__.py', "
        "submodule_search_locations=[root + '/cli']); m = importlib.util.module_from_spec(spec); "
        "sys.modules['taichi_fibre_cli'] = m; spec.loader.exec_module(m); sys.argv[0] = 'fibre'; sys.exit(m.main())")


def fibre_command() -> tuple[list[str], str]:
    """The `fibre` entry point of this tree: the installed script when it runs this tree's cli/, else
    the same entry point (taichi_fibre_cli.main) loaded from ROOT/cli (an editable install of another
    checkout maps taichi_fibre_cli to its own cli/ whatever PYTHONPATH says)."""
    import importlib.util

    spec = importlib.util.find_spec("taichi_fibre_cli")
    script = Path(sys.executable).with_name("fibre")
    if spec is not None and spec.origin and Path(spec.origin).resolve() == (ROOT / "cli" / "__init__.py").resolve() \
            and script.exists():
        return [str(script)], "the installed fibre script"
    return [sys.executable, "-c", SHIM, str(ROOT)], f"taichi_fibre_cli.main loaded from {ROOT / 'cli'}"


def fibre_env(cache: str | None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    if cache is not None:
        env.update(TI_OFFLINE_CACHE_FILE_PATH=f"{cache}/taichi", TAICHI_FIBRE_CACHE=f"{cache}/fibre")
    return env


def wall_of(cmd: list[str], env: dict, cwd: str | Path = ROOT, cpu: list | None = None) -> float:
    """Wall time of a whole process (it must succeed; exit 4, a result outside validity, counts as a
    run to its end). ``cpu``: gets the process's CPU seconds (user + system, its children included
    where they were waited for), which a shared machine's waits for a core do not inflate."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as log:
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=log, stderr=subprocess.STDOUT, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode not in (0, 4):
            log.seek(0)
            tail = "\n".join(log.read().splitlines()[-6:])
            raise RuntimeError(f"{' '.join(cmd[-6:])} failed (exit {proc.returncode}):\n{tail}")
    if cpu is not None:
        cpu.append(usage.ru_utime + usage.ru_stime)
    return wall


def fibre_run(fibre: list[str], env: dict, tmp: str, cpu: list | None = None) -> float:
    """`fibre run scenarios/unretted.yaml --json` (figure and files written, as a user runs it)."""
    out = tempfile.mkdtemp(dir=tmp)
    return wall_of(fibre + ["run", str(UNRETTED), "--json", "--out", f"{out}/o"], env, cpu=cpu)


def median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


# ---- one test to its answer, with its grip stages read from the run ---------------------------
def staged_run(scn) -> tuple[list[dict], object]:
    """Run one scenario as run_batch does (the kind's own controller at each pause) and read the
    grip's stages from the run itself: each stage's motions, the grip's velocity over it (the last
    ball's velocity when it ends) and the velocities the controller set on the balls as it began
    (None where it left them). Returns (stages, Result)."""
    import numpy as np

    from taichi_fibre.results import extract
    from taichi_fibre.runner import build_batch, prepare_all

    prepared = prepare_all([scn])
    p = prepared[0]
    batch = build_batch(prepared)
    k = p.plan.strands
    stages: list[dict] = []
    state = {"start": 0, "reset": None}

    def close_stage(step):
        stages.append({"steps": step - state["start"], "grip_velocity": batch.balls(0).vel[-1].copy(),
                       "velocities": state["reset"]})
        state["start"] = step

    def on_pause(b, f):
        close_stage(int(b.steps[f]))
        before = b.balls(f).vel.copy()
        p.kind.on_pause(b, f, p)
        after = b.balls(f).vel.copy()
        state["reset"] = after if not np.array_equal(after[k:-k], before[k:-k]) else None

    t0 = time.perf_counter()
    batch.run(chunk_steps=20_000, on_pause=on_pause)
    close_stage(int(batch.steps[0]))
    result = extract(batch, 0, p, time.perf_counter() - t0)
    # a stage of no motion (two pauses at one step) carries its reset to the next
    merged: list[dict] = []
    for st in stages:
        if merged and merged[-1]["steps"] == 0:
            st = {**st, "velocities": st["velocities"] if st["velocities"] is not None else merged[-1]["velocities"]}
            merged.pop()
        merged.append(st)
    return merged, result


def answers_of(r) -> dict:
    return {"max_force_N": r.max_force_N, "elongation_m": r.elongation_mm * 1e-3,
            "extension_at_break_m": None if r.extension_at_break_mm is None else r.extension_at_break_mm * 1e-3,
            "steps": int(r.steps)}


def differences(a: dict, b: dict) -> dict:
    """Relative differences of a's answers from b's [%]."""
    out = {}
    for key in ("max_force_N", "elongation_m", "extension_at_break_m"):
        x, y = a.get(key), b.get(key)
        out[key] = None if x is None or not y else 100.0 * (x - y) / y
    finite = [abs(v) for v in out.values() if v is not None]
    out["largest_percent"] = max(finite) if len(finite) == 3 else None
    return out


def slower_pull(scn, plan, factor: float = 10.0):
    """The same test at a constant grip speed ``factor`` times slower than its (first) speed: an
    explicit speed-up (which runs at one speed: the grip schedule is for speed-up auto only)."""
    return scn.with_overrides({"solver.speedup": max(1.0, plan.speedup / factor)})


def load() -> dict:
    up = Path("/proc/loadavg")
    return {"loadavg": up.read_text().split()[:3] if up.exists() else None, "at": time.strftime("%H:%M:%S")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: a tenth of the throughput steps, a smaller population scaled up (about 2 min)")
    ap.add_argument("--count", type=int, default=None,
                    help=f"fibres of the population target (default {POPULATION_COUNT:,}; --quick 2 048; below "
                         f"{POPULATION_COUNT:,} a quarter as many too, its time at {POPULATION_COUNT:,} from the "
                         f"line through the two)")
    ap.add_argument("--pairs", type=int, default=7, help="paired runs of the whole-process comparisons (at least 5)")
    ap.add_argument("--docs", action="store_true", help="write the targets' table into docs/benchmarks.md between its markers")
    ap.add_argument("--docs-only", action="store_true",
                    help="only write the table of results/latest.json into docs/benchmarks.md (measures nothing)")
    ap.add_argument("--yarn", type=int, metavar="ROUNDS", default=0,
                    help="only the yarn against LAMMPS, ROUNDS rounds taking turns (prints; writes results/yarn.json)")
    args = ap.parse_args()
    if args.docs_only:
        report = json.loads(OUT.read_text())
        table.write_between(PAGE, table_body(report))
        print(f"wrote the targets of {OUT.relative_to(ROOT)} into {PAGE.relative_to(ROOT)}")
        return
    if args.pairs < 5:
        ap.error("--pairs must be at least 5")
    scale = 0.1 if args.quick else 1.0
    count = args.count or (2_048 if args.quick else POPULATION_COUNT)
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
    # the docs table is written at the end: refuse now, not after a quarter of an hour, if it cannot be
    if args.docs:
        table.replace_between(PAGE.read_text(), "", PAGE.name)

    t_run = time.perf_counter()
    report: dict = {"machine": machine(cores), "quick": args.quick, "load": [load()], "engine": [], "minimal": [],
                    "lammps": [], "notes": []}
    notes = report["notes"]

    def part(name, fn, *a, **kw):
        """Run one part; a failure is noted (its targets then show "-"), never hidden, and the rest goes on."""
        try:
            return fn(*a, **kw)
        except Exception as exc:  # noqa: BLE001 - reported in the notes and the table
            notes.append(f"{name} failed: {type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}")
            return None

    from taichi_fibre.engine import runtime

    runtime.init()
    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario

    from . import lammps

    lmp = lammps.find_lmp()
    if lmp is None:
        notes.append("LAMMPS not installed: pip install -e '.[bench]' (lammps[mpi]); peer rows skipped")
    scn = load_scenario(UNRETTED)
    prepared = prepare_all([scn])[0]
    plan = prepared.plan
    report["plan"] = plan.as_dict()  # whatever the plan holds (its fields change with the pacing)

    # ---- 1. one test to its answer: ours in process against LAMMPS's loop, same start and speeds ----
    report["answer"] = part("one test to its answer", one_answer, scn, prepared, lmp, args.pairs)
    # ---- steps and accuracy: against a 10x slower pull and the closed form ----
    report["accuracy"] = part("accuracy against a 10x slower pull", accuracy, scn, plan)
    # ---- 1024 tests to their answers, in process ----
    report["batch_answers"] = part("1024 tests to their answers", batch_answers, scn, 1024)

    # ---- throughput rows (fresh processes) ----
    for fibres in (1, 64, 1024):
        for threads in (1, cores):
            r = part(f"throughput {fibres} fibres {threads} threads", throughput, fibres, threads, 2e7 * scale)
            if r:
                report["engine"].append(r)
    for fibres, threads in ((1, 1), (1024, 1), (1024, cores)):
        r = part(f"minimal kernel {fibres} fibres", throughput, fibres, threads, 5e7 * scale, minimal=True)
        if r:
            report["minimal"].append(r)
    report["numpy"] = part("NumPy model", numpy_rows, scn, plan, scale) or []
    if lmp is not None:
        for side, ranks in ((1, 1), (1, 2), (32, 1), (32, 2)):
            steps = max(100, int(2e7 * scale / (side * side * plan.n_balls)))
            r = part(f"LAMMPS {side * side} fibres on {ranks} ranks", lammps.run, scn, plan, side, ranks,
                     velocity=1.0, steps=steps, halt=False, lmp=lmp)
            if r:
                report["lammps"].append(r)
    report["yarn"] = part("yarn", yarn_rows, scale, cores, lmp, notes) or []
    report["load"].append(load())

    # ---- the whole command: cold start, --help, show, fibre run against LAMMPS's whole run ----
    report["whole"] = part("whole processes", whole_processes, scn, report.get("answer"), lmp, args.pairs)
    # ---- the old time-to-answer rows: LAMMPS at 1 m/s and at our first speed, affine start (tensile_bpm.lmp) ----
    if lmp is not None:
        report["lammps_constant_speed"] = part("LAMMPS at constant speeds", lammps_constant, scn, plan, lmp)
    report["growth"] = part("growth", growth_rows, scn)
    report["memory"] = part("memory", memory_of, prepared)
    report["load"].append(load())

    # ---- a population, whole process ----
    report["population"] = part("population", population, count, count // 4 if count != POPULATION_COUNT else None)
    report["load"].append(load())
    report["duration_s"] = time.perf_counter() - t_run

    report["targets"] = targets(report)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(report, indent=2, default=float) + "\n")
    print_tables(report)
    print(f"\nwrote {OUT.relative_to(ROOT)} ({report['duration_s']:.0f} s)")
    if args.docs:
        table.write_between(PAGE, table_body(report))
        print(f"wrote the targets into {PAGE.relative_to(ROOT)}")


def machine(cores: int) -> dict:
    import platform

    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else None
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True).stdout.strip())
    except OSError:
        commit, dirty = None, None
    return {"cores": cores, "cpu": cpu, "commit": commit, "dirty": dirty, "date": time.strftime("%Y-%m-%d %H:%M %Z")}


def one_answer(scn, prepared, lmp, pairs: int) -> dict:
    """One unretted test to its answer: ours in process (run_batch, kernels warm) against LAMMPS's
    loop on our specimen with our start and our grip stages (read from our run), paired, taking
    turns; both codes' answers compared."""
    from taichi_fibre.runner import run_batch

    from . import lammps

    stages, staged = staged_run(scn)
    run_batch([scn])  # warm
    out: dict = {"stages": [{"steps": s["steps"], "grip_velocity_m_per_s": float(s["grip_velocity"] @ prepared.specimen.axis),
                             "velocities_set": s["velocities"] is not None} for s in stages]}
    ours, peer, bare = [], [], []
    cap = 3 * staged.steps + 1000
    for _ in range(pairs):
        t0 = time.perf_counter()
        r = run_batch([scn])[0]
        ours.append(time.perf_counter() - t0)
        if lmp is not None:
            lr = lammps.run_staged(prepared.specimen, scn, prepared.plan.timestep_s, stages, lmp=lmp, cap_steps=cap)
            peer.append(lr["loop_time_s"])
            # the same steps with no check for a broken bond: what that check costs LAMMPS (for the record)
            last = stages[:-1] + [{**stages[-1], "steps": lr["steps"] - sum(s["steps"] for s in stages[:-1])}]
            bare.append(lammps.run_staged(prepared.specimen, scn, prepared.plan.timestep_s, last, lmp=lmp,
                                          cap_steps=last[-1]["steps"], halt=False)["loop_time_s"])
    out["ours"] = {**answers_of(r), "wall_s": ours, "median_wall_s": median(ours),
                   "closed_form_elongation_m": (r.extra.get("theory_elongation_mm") or float("nan")) * 1e-3}
    if answers_of(staged) != answers_of(r):
        out["note"] = "the harness's staged run and run_batch differ in their answers"
    if lmp is not None:
        rec = lammps.run_staged(prepared.specimen, scn, prepared.plan.timestep_s, stages, lmp=lmp, record=True,
                                cap_steps=cap)
        answers = {"max_force_N": rec.get("max_force_N"), "elongation_m": rec.get("extension_at_peak_m"),
                   "extension_at_break_m": rec["extension_at_break_m"] if rec["bonds_broken"] else None,
                   "steps": rec["steps"]}
        out["lammps"] = {**answers, "loop_time_s": peer, "median_loop_time_s": median(peer),
                         "median_loop_time_no_halt_s": median(bare),
                         "stage_steps": rec["stage_steps"], "bonds_broken": rec["bonds_broken"]}
        out["difference_percent"] = differences(answers, answers_of(r))
        out["ratio_median"] = median([p / o for p, o in zip(peer, ours)])
    return out


def accuracy(scn, plan) -> dict:
    """Our answer against the same test pulled 10x slower at a constant speed, and the closed form."""
    from taichi_fibre.runner import run_batch

    slow_scn = slower_pull(scn, plan)
    r, slow = run_batch([scn, slow_scn])
    closed = r.extra.get("theory_elongation_mm")
    return {"ours": answers_of(r), "slower": answers_of(slow), "slower_speedup": slow.speedup,
            "difference_percent": differences(answers_of(r), answers_of(slow)),
            "closed_form_elongation_mm": closed,
            "closed_form_error_percent": None if not closed else 100.0 * (r.elongation_mm / closed - 1.0),
            "quasi_static": r.extra.get("quasi_static")}


def batch_answers(scn, n: int) -> dict:
    """n unretted tests to their answers: run_batch in process (kernels warm), set-up and read-out included."""
    from taichi_fibre.runner import run_batch

    run_batch([scn])
    t0 = time.perf_counter()
    rs = run_batch([scn] * n)
    wall = time.perf_counter() - t0
    steps = [int(r.steps) for r in rs]
    balls = rs[0].n_balls
    return {"fibres": n, "wall_s": wall, "steps_max": max(steps), "steps_mean": sum(steps) / n,
            "ball_steps_per_s": balls * sum(steps) / wall, "all_done": all(r.status == "done" for r in rs)}


def numpy_rows(scn, plan, scale: float) -> list[dict]:
    from taichi_fibre.engine.numpy_model import NumpyChains
    from taichi_fibre.runner import build_batch, prepare_all

    rows = []
    for fibres in (1, 1024):
        ref = NumpyChains(build_batch(prepare_all([scn]) * fibres))
        ref.step()
        steps = max(5, int(2e6 * scale / (fibres * plan.n_balls)))
        t0 = time.perf_counter()
        for _ in range(steps):
            ref.step()
        wall = time.perf_counter() - t0
        rows.append({"fibres": fibres, "threads": "numpy", "steps": steps, "wall_s": wall,
                     "ball_steps_per_s": fibres * plan.n_balls * steps / wall})
    return rows


def whole_processes(scn, answer: dict | None, lmp: str | None, pairs: int) -> dict:
    """Cold start (fresh kernel caches), `fibre --help`, `fibre show`, and `fibre run ... --json` against
    LAMMPS's whole run of the same test (our specimen, start and stages), paired, taking turns."""
    from taichi_fibre.runner import prepare_all

    from . import lammps

    fibre, how = fibre_command()
    out: dict = {"entry_point": how}
    with tempfile.TemporaryDirectory() as tmp:
        cache = f"{tmp}/cache"
        env = fibre_env(cache)
        out["cold_first_s"] = fibre_run(fibre, env, tmp)   # empty kernel caches
        out["cold_second_s"] = fibre_run(fibre, env, tmp)  # filled by the first (or by its background build)
        out["cold_third_s"] = fibre_run(fibre, env, tmp)
        for name, argv in (("help", ["--help"]), ("show", ["show", str(UNRETTED)])):
            wall_of(fibre + argv, env)  # byte-code written
            cpu: list = []
            out[f"{name}_s"] = [wall_of(fibre + argv, env, cpu=cpu) for _ in range(pairs)]
            out[f"{name}_median_s"] = median(out[f"{name}_s"])
            out[f"{name}_median_cpu_s"] = median(cpu)
        stages = None
        if lmp is not None:
            p = prepare_all([scn])[0]
            stages, _ = staged_run(scn)
        ours, peer, cpu = [], [], []
        for _ in range(pairs):
            ours.append(fibre_run(fibre, env, tmp, cpu))
            if stages is not None:
                peer.append(lammps.run_staged(p.specimen, scn, p.plan.timestep_s, stages, lmp=lmp,
                                              cap_steps=10**7)["whole_process_wall_s"])
        out["fibre_run_s"] = ours
        out["fibre_run_median_s"] = median(ours)
        out["fibre_run_median_cpu_s"] = median(cpu)
        if peer:
            out["lammps_whole_s"] = peer
            out["lammps_whole_median_s"] = median(peer)
            out["ratio_median"] = median([o / q for o, q in zip(ours, peer)])
    return out


def lammps_constant(scn, plan, lmp) -> dict:
    """LAMMPS's whole run of the unretted test on tensile_bpm.lmp (affine start, a constant speed)
    at 1 m/s (the comparison's first figure) and at our plan's pull speed."""
    from . import lammps

    out = {}
    closed = plan.gauge_length_m * scn.bond.tensile_strength / scn.bond.modulus
    for v, label in ((1.0, "1_m_per_s"), (plan.simulated_pull_velocity_m_per_s, "our_speed")):
        t0 = time.perf_counter()
        lr = lammps.run(scn, plan, 1, 1, velocity=v, steps=10**7, halt=True, lmp=lmp)
        lr["whole_process_wall_s"] = time.perf_counter() - t0
        lr["velocity_m_per_s"] = v
        lr["error_percent"] = (lr["extension_m"] / closed - 1) * 100
        out[label] = lr
    return out


def growth_rows(scn) -> list[dict]:
    from taichi_fibre.runner import run_batch

    rows = []
    for length in ("25 mm", "50 mm", "100 mm"):
        s = scn.with_overrides({"fibre.length": length})
        t0 = time.perf_counter()
        g = run_batch([s])[0]
        rows.append({"length": length, "n_balls": g.n_balls, "steps": g.steps, "wall_s": time.perf_counter() - t0,
                     "ball_steps": g.steps * g.n_balls, "ball_steps_per_n2": g.steps / g.n_balls})
    return rows


def memory_of(prepared) -> dict:
    """The batch arrays per fibre (engine state, not the Python process)."""
    from taichi_fibre.runner import build_batch

    b = build_batch([prepared] * 100)
    per_fibre = sum(a.nbytes for a in vars(b).values() if hasattr(a, "nbytes")) / 100
    return {"bytes_per_fibre": per_fibre, "of_which_curve_records": b.curve_records.nbytes / 100,
            "estimate_100000_fibres_GiB": per_fibre * 1e5 / 2**30}


def population(count: int, smaller: int | None = None) -> dict:
    """`fibre population scenarios/population_unretted.yaml --count COUNT --json` as a whole process.
    Below 100 000, its time at 100 000 from a line through this count and a ``smaller`` one (the
    start-up and the description, once per run, out of the slope), or without one linearly (an
    upper bound)."""
    fibre, _ = fibre_command()

    def once(n):
        with tempfile.TemporaryDirectory() as tmp:
            return wall_of(fibre + ["population", str(POPULATION), "--count", str(n), "--json", "--quiet",
                                    "--out", f"{tmp}/o"], fibre_env(None))

    wall = once(count)
    out = {"count": count, "wall_s": wall, "scaled_to": POPULATION_COUNT, "scaled": count != POPULATION_COUNT,
           "wall_s_scaled": wall}
    if count != POPULATION_COUNT:
        if smaller:
            small = once(smaller)
            per_fibre = max(wall - small, 0.0) / (count - smaller)
            out.update(smaller_count=smaller, smaller_wall_s=small, per_fibre_s=per_fibre,
                       wall_s_scaled=wall + per_fibre * (POPULATION_COUNT - count))
        else:
            out["wall_s_scaled"] = wall * POPULATION_COUNT / count
    return out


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
    """The performance targets from this run's figures (a figure missing: its row's met is "-")."""
    import math

    T, ratio = table.target, table.ratio
    cores = report["machine"]["cores"]

    def eng(fibres, threads):
        return next((e["ball_steps_per_s"] for e in report["engine"] if e["fibres"] == fibres and e["threads"] == threads), None)

    def lmp_row(fibres, ranks):
        return next((e for e in report["lammps"] if e["fibres"] == fibres and e["ranks"] == ranks), None)

    def get(d, *keys):
        for k in keys:
            if not isinstance(d, dict) or d.get(k) is None:
                return None
            d = d[k]
        return d

    w, a, acc, b = (report.get(k) or {} for k in ("whole", "answer", "accuracy", "batch_answers"))
    rows = []
    # 1. the whole command against LAMMPS's whole run of the same test
    rows.append(T("run", "`fibre run scenarios/unretted.yaml --json` whole process (figure included, kernels cached) / "
                  "LAMMPS's whole run of the same test (`lmp -in tensile_stages.lmp`: our specimen, start, speeds)",
                  get(w, "fibre_run_median_s"), "s", "<= 1", peer=get(w, "lammps_whole_median_s"),
                  ratio_value=get(w, "ratio_median"), on="ratio",
                  note=f"medians of {len(w.get('fibre_run_s', []))} pairs taking turns; ratio: the median of the pairs' ratios"))
    # 2. --help and show
    rows.append(T("help", "`fibre --help` whole process", get(w, "help_median_s"), "s", "< 0.3"))
    rows.append(T("show", "`fibre show scenarios/unretted.yaml` whole process", get(w, "show_median_s"), "s", "< 0.3"))
    # 3. cold start
    second = get(w, "cold_second_s")
    rows.append(T("cold", "first `fibre run` with empty caches (fresh TI_OFFLINE_CACHE_FILE_PATH, TAICHI_FIBRE_CACHE)",
                  get(w, "cold_first_s"), "s", "< 2",
                  note=("" if second is None else f"second run {second:.3g} s, third {get(w, 'cold_third_s'):.3g} s; ")
                  + "the first run compiles on Taichi's front end and the kernel module is built in the background "
                    "after it (docs/guide/kernel-cache.md)"))
    # 4. 1024 tests to their answers against LAMMPS 1024 fibres on 2 ranks
    l1024 = lmp_row(1024, 2)
    lsteps = get(a, "lammps", "steps")
    lammps_1024 = None if l1024 is None or lsteps is None else lsteps * l1024["loop_time_s"] / l1024["steps"]
    rows.append(T("batch", f"1024 unretted tests to their answers, all cores ({cores}): LAMMPS 1024 fibres on 2 ranks / ours",
                  get(b, "wall_s"), "s", ">= 4", peer=lammps_1024, ratio_value=ratio(lammps_1024, get(b, "wall_s")),
                  on="ratio",
                  note="ours: run_batch in process, set-up and read-out included"
                       + (f", {b['ball_steps_per_s'] / 1e6:.3g} M ball-steps/s, {b['steps_max']} steps" if b else "")
                       + "; LAMMPS estimated: its steps to the same answer (our start and speeds) x its time per step "
                         "in its own 1024-fibre run on 2 ranks"
                       + (f" ({lsteps} x {l1024['loop_time_s'] / l1024['steps'] * 1e3:.3g} ms)" if lammps_1024 else "")))
    # 5. one test to its answer against LAMMPS's loop
    diff = get(a, "difference_percent", "largest_percent")
    rows.append(T("answer", "one unretted test to its answer: LAMMPS's loop (our start and speeds) / ours in process",
                  get(a, "ours", "median_wall_s"), "s", ">= 2", peer=get(a, "lammps", "median_loop_time_s"),
                  ratio_value=get(a, "ratio_median"), on="ratio",
                  note=f"{len(get(a, 'ours', 'wall_s') or [])} pairs; ours {get(a, 'ours', 'steps')} steps, LAMMPS "
                       f"{get(a, 'lammps', 'steps')} in {len(a.get('stages', []))} stage(s), its loop checking every "
                       f"step for a broken bond (fix halt), as ours does; without that check "
                       f"{table.fmt(get(a, 'lammps', 'median_loop_time_no_halt_s'), 's')}"))
    rows.append(T("agree", "the two codes' answers differ by (largest of peak force, elongation, extension at break)",
                  diff, "%", "<= 0.05"))
    # 6. population
    pop = report.get("population") or {}
    rows.append(T("population", "100 000-fibre population, `fibre population ... --count 100000` whole process",
                  get(pop, "wall_s_scaled"), "s", "<= 300",
                  note=None if not pop.get("scaled") else
                  (f"measured {pop['count']} fibres in {pop['wall_s']:.3g} s"
                   + (f" and {pop['smaller_count']} in {pop['smaller_wall_s']:.3g} s, extrapolated along the line "
                      f"through them" if "smaller_count" in pop else ", scaled linearly"))))
    # 7. not built
    rows.append(T("yarn_threads", "one 100 000-ball yarn on all cores (split by ball ranges) / one thread", None, "",
                  ">= 1.5", on="ratio", note="not built: one fibre runs on one thread"))
    # 8. steps and accuracy, and the throughput rows
    steps = get(acc, "ours", "steps")
    rows.append(T("steps", "steps for one unretted test to its answer", None if steps is None else float(steps), "",
                  "<= 1000"))
    rows.append(T("slower", "answer against a 10x slower constant pull (largest of the three differences)",
                  get(acc, "difference_percent", "largest_percent"), "%", "<= 0.05"))
    err = get(acc, "closed_form_error_percent")
    rows.append(T("closed", "elongation against the closed form", None if err is None else abs(err), "%", "<= 0.05"))
    l2 = lmp_row(1024, 2)
    rows.append(T("tp1024", "ball-steps/s, 1024 fibres, all cores / LAMMPS 1024 fibres, 2 ranks", eng(1024, cores),
                  "ball-steps/s", ">= 3", peer=None if l2 is None else l2["ball_steps_per_s"],
                  ratio_value=ratio(eng(1024, cores), None if l2 is None else l2["ball_steps_per_s"]), on="ratio"))
    l1 = lmp_row(1, 1)
    rows.append(T("tp1", "ball-steps/s, one fibre, 1 thread / LAMMPS one fibre, 1 rank", eng(1, 1), "ball-steps/s",
                  ">= 2", peer=None if l1 is None else l1["ball_steps_per_s"],
                  ratio_value=ratio(eng(1, 1), None if l1 is None else l1["ball_steps_per_s"]), on="ratio"))
    mini = next((e["ball_steps_per_s"] for e in report["minimal"] if e["fibres"] == 1024 and e["threads"] == cores), None)
    rows.append(T("minimal", "full model / minimal axial-spring kernel, 1024 fibres, all cores", eng(1024, cores),
                  "ball-steps/s", ">= 0.3", peer=mini, ratio_value=ratio(eng(1024, cores), mini), on="ratio"))
    rows.append(T("threads", "all cores / one thread, 1024 fibres", eng(1024, cores), "ball-steps/s", ">= 1.7",
                  peer=eng(1024, 1), ratio_value=ratio(eng(1024, cores), eng(1024, 1)), on="ratio"))
    g = report.get("growth") or []
    exponent = math.log(g[-1]["ball_steps"] / g[0]["ball_steps"]) / math.log(g[-1]["n_balls"] / g[0]["n_balls"]) \
        if len(g) > 1 else None
    rows.append(T("growth", "growth exponent of the work per test with the ball count (25 to 100 mm)", exponent, "", "<= 2"))
    m = report.get("memory") or {}
    rows.append(T("memory", "engine arrays of 100 000 fibres of 74 balls advancing together",
                  m.get("estimate_100000_fibres_GiB"), "GiB", "<= 2",
                  note="a population runs in batches (--batch-size), so its memory does not grow with the count"))
    return rows


def table_body(report: dict) -> str:
    m = report["machine"]
    loads = [" ".join(x["loadavg"] or []) for x in report.get("load", [])]
    header = (f"Generated by `python -m benchmarks{' --quick' if report.get('quick') else ''}` on {m.get('date')} "
              f"at commit {m.get('commit')}{' (with local changes)' if m.get('dirty') else ''}, "
              f"{m.get('cores')} cores ({m.get('cpu')}), in {report.get('duration_s', 0) / 60:.1f} min; load average "
              f"(1, 5, 15 min) through the run: {'; '.join(loads)}. Ratios are this run's, both codes measured in it.")
    return table.markdown(report["targets"], header)


def print_tables(report: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    c = Console()
    t = Table(title="throughput (million ball-steps per second), unretted fibre")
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
    a = report.get("answer") or {}
    if a:
        t2 = Table(title="one unretted test to its answer: same specimen, start and grip stages")
        for col in ("code", "steps", "peak force (N)", "elongation (mm)", "extension at break (mm)", "median (s)"):
            t2.add_column(col, justify="right")
        for key, label, wall in (("ours", "taichi-fibre, in process", "median_wall_s"),
                                 ("lammps", "LAMMPS, its loop", "median_loop_time_s")):
            if key in a:
                x = a[key]
                t2.add_row(label, str(x["steps"]), table.fmt(x["max_force_N"]),
                           table.fmt(None if x["elongation_m"] is None else x["elongation_m"] * 1e3),
                           table.fmt(None if x["extension_at_break_m"] is None else x["extension_at_break_m"] * 1e3),
                           table.fmt(x[wall]))
        c.print(t2)
        c.print("stages: " + "; ".join(f"{s['steps']} steps at {s['grip_velocity_m_per_s']:.4g} m/s"
                                       + (" (velocities set)" if s["velocities_set"] else "") for s in a["stages"]))
        if "difference_percent" in a:
            c.print("LAMMPS - ours (%): " + ", ".join(f"{k} {table.fmt(v)}" for k, v in a["difference_percent"].items()))
    lc = report.get("lammps_constant") or {}
    for label, lr in lc.items():
        c.print(f"LAMMPS tensile_bpm.lmp at {lr['velocity_m_per_s']:.4g} m/s (affine start): {lr['steps']} steps, "
                f"whole run {lr['whole_process_wall_s']:.3f} s, loop {lr['loop_time_s']:.3f} s, "
                f"elongation {lr['error_percent']:+.3f} % from the closed form")
    if report.get("growth"):
        t3 = Table(title="growth with fibre length")
        for col in ("length", "balls", "steps", "ball-steps", "wall (s)"):
            t3.add_column(col, justify="right")
        for g in report["growth"]:
            t3.add_row(g["length"], str(g["n_balls"]), str(g["steps"]), str(g["ball_steps"]), f"{g['wall_s']:.3f}")
        c.print(t3)
    print("\nperformance targets (this run)\n")
    print(table.markdown(report["targets"]))
    for n in report["notes"]:
        c.print(f"note: {n}")
    c.print("load average: " + "; ".join(f"{x['at']} {' '.join(x['loadavg'] or [])}" for x in report.get("load", [])))



if __name__ == "__main__":
    main()
