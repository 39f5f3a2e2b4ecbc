"""``fibre``: virtual tensile tests of natural fibres (Typer front end).

Each command parses options, calls one taichi_fibre function and renders
the answer; nothing here computes physics.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from . import render

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Virtual tensile tests of natural fibres with the discrete element method.")

ScenarioArg = Annotated[Path, typer.Argument(help="scenario YAML file", show_default=False)]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="override a value: PATH=VALUE, e.g. bond.modulus='1.05e10 Pa'")]
OutOpt = Annotated[Optional[Path], typer.Option("--out", help="results folder [default: results/<name>/]")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print only JSON on stdout")]
ForceOpt = Annotated[bool, typer.Option("--force", help="overwrite an existing results folder")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="no progress display")]
ArchOpt = Annotated[str, typer.Option("--arch", help="Taichi backend: cpu, cuda, vulkan, metal, gpu")]
ThreadsOpt = Annotated[Optional[int], typer.Option("--threads", min=1, help="CPU threads [default: all cores]")]


def _fail(message: str, code: int) -> None:
    render.err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def guarded(fn):
    """Turn library errors into one line and an exit code; no traceback."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from taichi_fibre.engine.runtime import BackendError
        from taichi_fibre.errors import DivergedError, FibreError

        try:
            return fn(*args, **kwargs)
        except FibreError as exc:
            _fail(str(exc), exc.exit_code)
        except BackendError as exc:
            _fail(str(exc), 2)
        except DivergedError as exc:
            _fail(str(exc), 3)
        except KeyboardInterrupt:
            _fail("interrupted", 130)

    return wrapper


def _init(arch: str, threads: int | None, quiet: bool, as_json: bool):
    from taichi_fibre.engine import runtime

    rt = runtime.init(arch=arch, threads=threads)
    return rt


def _emit_json(doc) -> None:
    from taichi_fibre.results import to_json

    sys.stdout.write(to_json(doc))


@app.command()
@guarded
def run(
    scenario: ScenarioArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="write curve.png")] = True,
):
    """Run one virtual test and write result.json, curve.csv, curve.png, scenario.resolved.yaml."""
    from taichi_fibre import output
    from taichi_fibre.runner import prepare_all, run_batch
    from taichi_fibre.scenario import load_scenario

    scn = load_scenario(scenario, set_ or [])
    out_dir = output.check_out_dir(out or Path("results") / scn.name, force)
    plan = prepare_all([scn], [str(scenario)])[0].plan  # validates time step and the like before any work
    _init(arch, threads, quiet, as_json)
    with render.progress(not (quiet or as_json), 1, scn.name) as update:
        result = run_batch([scn], [str(scenario)], progress=update)[0]
    output.write_run(out_dir, result, scn, plan, plot=plot)
    if as_json:
        _emit_json(result.as_dict())
    else:
        render.console.print(render.result_table(result))
        render.console.print(f"wrote {out_dir}/ (result.json, curve.csv, scenario.resolved.yaml"
                             f"{', curve.png' if plot and result.kind == 'tensile' else ''})", highlight=False)


@app.command()
@guarded
def show(scenario: ScenarioArg, set_: SetOpt = None, as_json: JsonOpt = False):
    """Print the resolved scenario and the quantities derived from it (no run)."""
    import yaml

    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario, resolved

    scn = load_scenario(scenario, set_ or [])
    plan = prepare_all([scn], [str(scenario)])[0].plan
    if as_json:
        _emit_json({"scenario": resolved(scn), "derived": plan.as_dict()})
        return
    render.console.print(yaml.safe_dump(resolved(scn), sort_keys=False), highlight=False)
    p = plan
    rows = [
        ("balls n = floor(l/D) + 1", p.n_balls),
        ("gauge length (n-1)D [mm]", p.gauge_length_m * 1e3),
        ("ball mass [kg]", p.ball_mass_kg),
        ("bond kn_bar [Pa/m]", p.bond_kn_bar_Pa_per_m),
        ("bond ks_bar [Pa/m]", p.bond_ks_bar_Pa_per_m),
        ("bond axial stiffness kn_bar A [N/m]", p.bond_axial_stiffness_N_per_m),
        ("critical time step [s]", p.critical_timestep_s),
        ("time step used [s]", p.timestep_s),
        ("axial wave transit time [s]", p.wave_transit_time_s),
    ]
    if p.kind == "tensile":
        rows += [
            ("pull velocity [mm/min]", p.pull_velocity_m_per_s * 6e4),
            ("quasi-static speed-up", p.speedup),
            ("simulated pull velocity [m/s]", p.simulated_pull_velocity_m_per_s),
            ("expected extension at the end [mm]", p.expected_extension_m * 1e3),
        ]
    rows += [("expected steps", p.expected_steps), ("record every [steps]", p.record_every)]
    render.console.print(render.key_value_table(f"{scn.name}: derived quantities", rows))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
