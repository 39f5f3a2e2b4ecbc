"""The paper's tables as packaged data (Sadek et al. 2014), for comparison only."""
from __future__ import annotations

from functools import lru_cache
from importlib import resources
from typing import Any

import yaml

from .units import from_display


@lru_cache(maxsize=1)
def sadek2014() -> dict[str, Any]:
    text = resources.files("taichi_fibre").joinpath("data/sadek2014.yaml").read_text(encoding="utf-8")
    return yaml.safe_load(text)


def paper_inputs(fibre: str) -> dict[str, Any]:
    """A raw scenario dict of Table 2 (model inputs) for 'unretted' or 'retted', SI strings with units.

    Only the inputs come from here; the bond modulus is the one to calibrate
    and is set by the caller.
    """
    ref = sadek2014()
    t2 = ref["table2_model_inputs"][fibre]
    return {
        "name": f"paper-{fibre}",
        "fibre": {"length": f"{t2['length_mm']} mm", "diameter": f"{t2['diameter_mm']} mm",
                  "density": f"{ref['table1_measured']['fibre_particle_density_kg_per_m3']} kg/m^3"},
        "ball": {"modulus": f"{t2['ball_modulus_Pa']} Pa", "stiffness_ratio": t2["ball_stiffness_ratio_kn_ks"],
                 "friction": t2["ball_friction"]},
        "bond": {"modulus": "1e10 Pa", "stiffness_ratio": 1.0,
                 "tensile_strength": f"{t2['bond_normal_strength_Pa']} Pa",
                 "shear_strength": f"{t2['bond_shear_strength_Pa']} Pa",
                 "radius_multiplier": t2["bond_radius_multiplier"]},
        "test": {"kind": "tensile", "pull_velocity": f"{ref['table2_model_inputs']['pull_velocity_mm_per_min']} mm/min"},
    }


def measured(fibre: str) -> dict[str, float]:
    """Table 1 means in SI: max_stress [Pa], elongation [m], max_load [N], diameter [m]."""
    t1 = sadek2014()["table1_measured"][fibre]
    return {"max_stress": from_display(t1["max_stress_MPa"]["mean"], "pressure"),
            "elongation": from_display(t1["elongation_mm"]["mean"], "length"),
            "max_load": t1["max_load_N"]["mean"], "diameter": from_display(t1["diameter_mm"]["mean"], "length")}


def figure8_points(scn, path: str, output: str) -> list[tuple[str, list[float], list[float]]]:
    """The paper's points of a sweep that is one of its Figure 8 sweeps, for its figure: (label, x [SI],
    y [the output's display unit]); none for any other. Figure 8a: elongation against length, the
    unretted inputs of Table 2 with E_bar = 1.02e10 Pa and D = 0.30 mm; the paper gives its elongation
    at the shortest and the longest fibre (its R^2 = 0.99 line runs between them)."""
    ref = sadek2014()
    t2, sweep = ref["table2_model_inputs"]["unretted"], ref["figure8_sweeps"]["length_sweep"]

    def near(a, b) -> bool:
        return isinstance(a, (int, float)) and abs(a - b) <= 1e-9 * abs(b)

    modulus = ref["table3_calibration"]["unretted"]["selected_E_bar_Pa"]  # the sweeps' E_bar, Table 3's choice
    inputs = (near(scn.bond.modulus, modulus) and near(scn.bond.tensile_strength, t2["bond_normal_strength_Pa"])
              and near(scn.test.pull_velocity, from_display(ref["table2_model_inputs"]["pull_velocity_mm_per_min"],
                                                            "velocity")) and scn.fibre.strands == 1
              and scn.fibre.crimp is None and scn.fibre.twist is None and not scn.bond.weibull_modulus)
    if not (inputs and path == "fibre.length" and output == "elongation_mm"
            and near(scn.fibre.diameter, from_display(sweep["diameter_mm"], "length"))):
        return []
    lengths = [from_display(v, "length") for v in (sweep["lengths_mm"][0], sweep["lengths_mm"][-1])]
    return [(f"Sadek et al. (2014), Figure 8a: {sweep['elongation_range_mm'][0]:g} and "
             f"{sweep['elongation_range_mm'][1]:g} mm at {sweep['lengths_mm'][0]:g} and {sweep['lengths_mm'][-1]:g} mm",
             lengths, list(sweep["elongation_range_mm"]))]
