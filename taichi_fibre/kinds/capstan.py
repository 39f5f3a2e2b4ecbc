"""The capstan test: a fibre wrapped over a fixed drum, held by a dead weight, pulled until it slides.

The scenario's fibre is laid over a drum (a fixed row of three balls of
``test.drum_diameter`` along the drum's axis, the fibre around the middle
one's equator) through ``test.wrap_angle_deg``, its two ends straight tails
along the wrap's tangents, its bonds stress-free in that shape. Wraps up to
half a turn lie in one plane; a longer wrap lies as a helix whose turns, and
whose two tails, are ``TURN_CLEARANCE`` fibre diameters apart along the
drum's axis. A dead weight ``test.hold_force`` acts on the first ball along
its tail; the last ball is held by a grip and pulled along its tail at the
test speed (``test.pull_velocity`` times the speed-up) until it has travelled
``test.slide_distance`` (by default ``TRAVEL_OVER_ELASTIC`` times the travel
that stretches the fibre to its sliding tension, and at least
``MIN_TRAVEL_STICKS`` contact stick displacements).

Theory (the Euler-Eytelwein capstan law): a flexible fibre sliding over a
drum of friction mu through an angle theta needs T_pull = T_hold exp(mu theta).
A fibre of diameter D on a drum of diameter D_d is pressed by friction at the
drum's surface, its tension on its centre line: the moment balance about the
drum's axis makes the exponent mu theta D_d / (D_d + D) (``theory_tension_ratio``).
A fibre stiff against the drum also stores the bending energy EI / rho^2 per
length slid onto the drum and off it (rho = (D_d + D) / 2, the centre line's
radius): that share of the pull is reported (``bending_share``), and the fibre
called stiff against the drum above ``FLEXIBLE_SHARE`` (Jung et al. 2008 give
the capstan equation with bending rigidity).

Pace: local damping resists a ball whose net force fluctuates, so a wrap slid
too fast needs more pull than friction alone. With ``speedup: auto`` the grip
travels at most ``PACE_OF_STICK`` of the least-loaded contact's stick
displacement mu N / ks per step (and the test lasts at least
``quasi_static_ratio`` axial transits and ``min_steps`` steps);
``--check-convergence`` runs it again at half the pace.

Steady sliding is judged from the record, over the last ``STEADY_WINDOW`` of
the pulled end's travel: the pull within ``STEADY_SPREAD`` of its mean, the
fibre's kinetic energy within ``STEADY_KINETIC`` of (1/2) M v^2 (the whole
fibre moving at the grip's speed: a wrap that still sticks leaves the held
side at rest, one that slides in jerks carries more; a drum friction of 1.5
slid so, its ratio 4 % below the closed form), and the held end moved at
least as far as the grip over the window. A run that never slides steadily reports no ratio (status
``not_sliding``, exit 4).
"""
from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from ..engine.state import Control, Watch
from ..quantities import Force, Length, Number
from ..units import display
from .base import Loading, Outcome, Setup, TestKind
from ..engine.state import pair_contacts
from ..errors import ScenarioError
from .. import specimen

DRUM_BALLS = 3              # the drum: a fixed row of this many balls, laid before the fibre's
MAX_WRAP_DEG = 720.0        # two turns
PLANAR_UP_TO = math.pi      # a wrap up to half a turn lies in one plane; a longer one as a helix ...
TURN_CLEARANCE = 1.2        # ... its turns and its two tails this many fibre diameters apart along the drum's axis
MAX_TILT = 0.1              # the helix's ends at most this fraction of rho off the drum ball's equator
MIN_WRAP_BALLS = 5          # the wrap at least this many balls long: a capstan, not a fibre that grazes its drum
MIN_TAIL_BALLS = 3          # each tail (held end, pulled end) at least this many balls off the drum
TRAVEL_OVER_ELASTIC = 3.0   # the default travel: this many times the elastic travel to the sliding tension ...
MIN_TRAVEL_STICKS = 50.0    # ... and at least this many contact stick displacements mu N / ks
PACE_OF_STICK = 0.001       # auto speed-up: the grip's travel per step, at most this part of the least-loaded
                            # contact's stick displacement (the excess pull of local damping falls with the pace)
PACE_FRICTION = (0.1, 0.7)  # ... of a contact of friction mu held to this range (where the pace was measured)
TRAVEL_TIME_FACTOR = 3      # the step cap: this many times the expected steps
RECORDS = 400               # curve records over the expected steps
STEADY_WINDOW = 0.25        # sliding judged over the last this fraction of the pulled end's travel
STEADY_SPREAD = 0.02        # the pull within this fraction of its mean over the window
STEADY_KINETIC = (0.9, 1.3) # the kinetic energy in this range of (1/2) M v^2 over the window
MAX_OVERLAP = 0.05          # the fibre pressed into the drum at most this many diameters (a linear contact)
FLEXIBLE_SHARE = 0.01       # stiff against the drum: EI / rho^2 above this share of the pull


def drum_pair(scn, d: float) -> tuple[float, float, float]:
    """The fibre-on-drum contact's kn, ks [N/m] and friction (``engine.state.pair_contacts`` of a fibre
    ball and a drum ball)."""

    radius = np.array([d / 2.0, scn.test.drum_diameter / 2.0])
    pc = pair_contacts(contact_inputs(scn, radius, drum=1), radius, np.array([[0, 1]]))
    return float(pc["kn"][0]), float(pc["ks"][0]), float(pc["friction"][0])


def contact_inputs(scn, radius: np.ndarray, drum: int) -> dict[str, np.ndarray]:
    """The contact inputs of balls ``radius`` whose first ``drum`` are the drum's, all of the fibre's
    material (``specimen.contact_properties``); with ``test.drum_friction`` the drum's balls take it
    and the fibre's at least it (a pair's friction is its balls' smaller one: the fibre on the drum
    then has the drum's, the fibre on itself the larger of the two)."""

    prop = specimen.contact_properties(scn, radius)
    mu = scn.test.drum_friction
    if mu is not None:
        prop["friction"][:drum] = mu
        prop["friction"][drum:] = np.maximum(prop["friction"][drum:], mu)
    return prop


def geometry(scn, d: float) -> dict[str, float]:
    """The wrap's numbers: rho (the fibre's centre line from the drum's axis) [m], theta [rad], the
    wrap's length [m], the helix's span along the drum's axis [m] (0: planar)."""
    theta = math.radians(scn.test.wrap_angle_deg)
    rho = (scn.test.drum_diameter + d) / 2.0
    span = TURN_CLEARANCE * d * max(1.0, theta / (2.0 * math.pi)) if theta > PLANAR_UP_TO else 0.0
    return {"theta": theta, "rho": rho, "wrap_length": theta * rho, "span": span}


def bending_stiffness(spec) -> float:
    """The fibre's bending stiffness EI [N m^2]: a parallel bond's kn_bar I times the ball spacing."""
    return float(spec.bond_prop["kn_inertia"][0] * spec.bond_prop["length0"][0])


def theory(scn, spec, d: float) -> dict[str, float]:
    """The drum's friction mu, the capstan law exp(mu theta), the ratio of a fibre of finite thickness
    exp(mu theta D_d / (D_d + D)), the bending tension EI / rho^2 [N] and the pull they predict [N]."""
    g = geometry(scn, d)
    _, _, mu = drum_pair(scn, d)
    thick = math.exp(mu * g["theta"] * scn.test.drum_diameter / (scn.test.drum_diameter + d))
    bending = bending_stiffness(spec) / g["rho"] ** 2
    return {"friction": mu, "capstan_ratio": math.exp(mu * g["theta"]), "ratio": thick, "bending_tension": bending,
            "pull": float(scn.test.hold_force) * thick + bending}


def wrap_path(n: int, d: float, g: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 3) ball centres spaced d along the fibre, in the drum's frame (u: the pull's direction, w,
    z: the drum's axis; the drum's centre at the origin), and the unit tangents, away from the wrap,
    at the held end and the pulled end. The fibre runs clockwise (seen from +z): a straight held
    tail, the wrap on the circle of radius rho (a helix from z = span / 2 down to -span / 2), a
    straight pulled tail leaving at (0, rho) along +u."""
    theta, rho, wrap, span = g["theta"], g["rho"], g["wrap_length"], g["span"]
    s = np.arange(n) * d
    a = 0.5 * (s[-1] - wrap)  # the held tail's length
    on = np.clip(s - a, 0.0, wrap)  # arc length along the wrap
    z = 0.5 * span - span * on / wrap
    r = np.sqrt(rho**2 - z**2)  # on the drum ball's surface
    phi = 0.5 * math.pi + theta - on / rho
    pos = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    # the clockwise tangent where the wrap starts
    entry = np.array([math.sin(0.5 * math.pi + theta), -math.cos(0.5 * math.pi + theta), 0.0])
    before, after = s < a, s > a + wrap
    pos[before] += np.outer(s[before] - a, entry)
    pos[after] += np.outer(s[after] - a - wrap, [1.0, 0.0, 0.0])
    return pos, -entry, np.array([1.0, 0.0, 0.0])


class Capstan(TestKind):
    name = "capstan"
    title = "capstan test"
    fields = {
        "wrap_angle_deg": (Number | None, Field(
            None, description=f"capstan: the angle the fibre wraps over the drum, in degrees (above 0, at most "
                              f"{MAX_WRAP_DEG:g})")),
        "drum_diameter": (Length | None, Field(None, description="capstan: the drum's diameter [m] (at least the "
                                                                 "fibre's)")),
        "hold_force": (Force | None, Field(None, description="capstan: the dead weight on the held end [N]")),
        "drum_friction": (Number | None, Field(
            None, ge=0, le=100, description="capstan: the fibre-on-drum friction coefficient (default ball.friction)")),
    }
    uses = ("pull_velocity", "wrap_angle_deg", "drum_diameter", "hold_force", "drum_friction", "slide_distance")
    measures = ()  # a friction test: no tensile measures (its forces are in its own keys)
    extra_keys = ("tension_ratio", "log_tension_ratio", "friction_coefficient", "sliding", "capstan_ratio",
                  "theory_tension_ratio", "theory_friction_coefficient", "hold_force_N", "pull_force_N",
                  "pull_spread_percent", "sliding_kinetic_ratio", "held_end_travel_mm", "bending_tension_N",
                  "bending_share", "drum_contacts")
    plots_curve = True
    figure = "tension_ratio"
    paced = True
    whole = True  # the fibre laid over the drum

    # ---- scenario checks ----------------------------------------------
    def specimen_balls(self, fibre_balls: int) -> int:
        return fibre_balls + DRUM_BALLS

    def check(self, test) -> None:
        theta = test.wrap_angle_deg
        if theta is None:
            raise ValueError(f"a capstan test needs test.wrap_angle_deg, the angle the fibre wraps over the drum "
                             f"(above 0, at most {MAX_WRAP_DEG:g} degrees)")
        if not (math.isfinite(theta) and 0.0 < theta <= MAX_WRAP_DEG):
            raise ValueError(f"wrap_angle_deg must be above 0 and at most {MAX_WRAP_DEG:g} degrees (two turns), "
                             f"got {theta:.10g}")
        if test.drum_diameter is None or not test.drum_diameter > 0.0:
            raise ValueError("a capstan test needs a positive test.drum_diameter (e.g. '2.5 mm')")
        if test.hold_force is None or not test.hold_force > 0.0:
            raise ValueError("a capstan test needs a positive test.hold_force (e.g. '1 mN'), the dead weight on "
                             "the held end")
        if test.slide_distance is not None and not test.slide_distance > 0.0:
            raise ValueError("slide_distance must be positive")

    def _refuse_layout(self, scn, n: int, d: float) -> None:
        """ValueError, naming the field, for a fibre that cannot be laid over the drum."""
        if scn.fibre.crimp is not None:
            raise ValueError("fibre.crimp: a capstan test lays a straight fibre over its drum; remove the crimp")
        if scn.test.drum_diameter < d:
            raise ValueError(f"test.drum_diameter: {display(scn.test.drum_diameter, 'length'):.4g} mm is thinner "
                             f"than the fibre ({display(d, 'length'):.4g} mm); a drum is at least as thick")
        g = geometry(scn, d)
        if g["wrap_length"] < MIN_WRAP_BALLS * d:
            least = math.degrees(MIN_WRAP_BALLS * d / g["rho"])
            raise ValueError(f"test.wrap_angle_deg: {scn.test.wrap_angle_deg:.10g} degrees lays "
                             f"{g['wrap_length'] / d:.3g} balls on a {display(scn.test.drum_diameter, 'length'):.4g} mm "
                             f"drum; a capstan needs at least {MIN_WRAP_BALLS} ({least:.3g} degrees)")
        if 0.5 * g["span"] > MAX_TILT * g["rho"]:
            least = 2.0 * 0.5 * g["span"] / MAX_TILT - d
            raise ValueError(f"test.drum_diameter: a wrap of {scn.test.wrap_angle_deg:g} degrees lies as a helix "
                             f"{display(g['span'], 'length'):.4g} mm long along the drum's axis, too long for a drum "
                             f"of {display(scn.test.drum_diameter, 'length'):.4g} mm (its ends more than "
                             f"{MAX_TILT:g} of the radius off the drum's equator); use a drum of at least "
                             f"{display(least, 'length'):.4g} mm")
        kn, _, mu = drum_pair(scn, d)
        pressed = scn.test.hold_force * math.exp(mu * g["theta"]) * d / g["rho"] / kn  # the pulled side's overlap
        if pressed > MAX_OVERLAP * d:
            raise ValueError(f"test.hold_force: {scn.test.hold_force:.3g} N presses the fibre {pressed / d:.3g} "
                             f"diameters into the drum where it is pulled (kn {kn:.3g} N/m); a linear contact is for "
                             f"overlaps up to {MAX_OVERLAP:g} D")
        need = g["wrap_length"] + 2 * MIN_TAIL_BALLS * d
        if (n - 1) * d < need:
            raise ValueError(f"fibre.length: {display(scn.fibre.length, 'length'):.4g} mm is too short for a wrap of "
                             f"{scn.test.wrap_angle_deg:g} degrees over a {display(scn.test.drum_diameter, 'length'):.4g}"
                             f" mm drum ({display(g['wrap_length'], 'length'):.4g} mm) and {MIN_TAIL_BALLS} balls "
                             f"each side; use at least {display(need + d, 'length'):.4g} mm")

    # ---- loads -------------------------------------------------------
    def load(self, setup: Setup) -> Loading:
        scn, spec, d, dt = setup.scenario, setup.specimen, setup.diameter, setup.timestep
        n = spec.n_balls
        self._refuse_layout(scn, n, d)
        g = geometry(scn, d)
        local, hold_dir, pull_dir = wrap_path(n, d, g)
        axis, tdir = spec.axis, setup.tdir
        frame = np.stack([axis, tdir, np.cross(axis, tdir)])  # local (u, w, z) -> the specimen's axes
        rc = scn.test.drum_diameter / 2.0
        along = (np.arange(DRUM_BALLS) - (DRUM_BALLS - 1) / 2.0) * 2.0 * rc  # touching, the middle one at z = 0
        drum = np.column_stack([np.zeros(DRUM_BALLS), np.zeros(DRUM_BALLS), along]) @ frame
        _prepend_drum(scn, spec, local @ frame, drum, rc)
        spec.clamp(slice(0, DRUM_BALLS))
        hold = float(scn.test.hold_force)
        spec.force[DRUM_BALLS] = hold * (hold_dir @ frame)
        _, ks, mu = drum_pair(scn, d)
        # the grip's travel to the sliding tension profile (T_hold on the held tail, T_hold exp(mu phi) on
        # the wrap, the pull on the pulled tail; each bond stretched by its tension over its stiffness), and
        # a contact's stick displacement mu N / ks (N: the tension times the angle between two balls, d / rho)
        on = np.clip((np.arange(n - 1) + 0.5) * d - 0.5 * ((n - 1) * d - g["wrap_length"]), 0.0, g["wrap_length"])
        tension = hold * np.exp(mu * on / g["rho"])
        elastic = float((tension / spec.bond_prop["kn_area"]).sum())
        lo, hi = PACE_FRICTION
        stick = min(max(mu, lo), hi) * hold * d / g["rho"] / ks
        travel = float(scn.test.slide_distance) if scn.test.slide_distance is not None else \
            max(TRAVEL_OVER_ELASTIC * elastic, MIN_TRAVEL_STICKS * stick)
        solver, v_real = scn.solver, float(scn.test.pull_velocity)
        if solver.speedup == "auto":
            duration = max(solver.quasi_static_ratio * setup.transit, solver.min_steps * dt,
                           travel * dt / (PACE_OF_STICK * stick))
            speedup = max(1.0, travel / duration / v_real)
        else:
            speedup = float(solver.speedup)
        v_sim = v_real * speedup
        last = spec.n_balls - 1
        spec.fix_translation[last] = spec.fix_rotation[last] = True
        spec.velocity[last] = v_sim * (pull_dir @ frame)
        expected_steps = max(1, math.ceil(travel / (v_sim * dt)))
        record_every = max(1, expected_steps // RECORDS)
        max_steps = int(min(solver.max_steps, TRAVEL_TIME_FACTOR * expected_steps + 100))
        control = Control(dt=dt, damping=solver.damping, max_steps=max_steps, record_every=record_every,
                          tdir=tdir, energy_check=False, watch=Watch("extension", above=True, level=travel))
        return Loading(control, expected_steps, record_every, max_steps, v_real, v_sim, speedup, travel)

    def refuse(self, plan, scn, source: str) -> None:
        solver = scn.solver
        if plan.expected_steps < solver.min_steps and not solver.force_speedup:
            field, fix = ("solver.speedup", "lower it") if solver.speedup != "auto" else \
                ("test.pull_velocity", "at the real pull velocity already: lower it, or raise test.hold_force")
            raise ScenarioError(source, field,
                                f"the pulled end's travel of {display(plan.expected_extension_m, 'length'):.4g} mm takes "
                                f"{plan.expected_steps:,} steps, fewer than solver.min_steps ({solver.min_steps:,}): too "
                                f"fast to be quasi-static ({fix}), or pass --force-speedup to run it anyway")

    def slower(self, scn, plan):
        if plan.speedup <= 1.0:
            return None
        return scn.with_overrides({"solver.speedup": max(1.0, plan.speedup / 2.0)})

    def record_capacity(self, scn, plan) -> int:
        return int(min(plan.max_steps // plan.record_every + 2, 2 * RECORDS + 16))

    # ---- results -----------------------------------------------------
    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        scn, spec, plan = prepared.scenario, prepared.specimen, prepared.plan
        d = plan.diameter_m
        th = theory(scn, spec, d)
        hold = float(scn.test.hold_force)
        ext, force, kinetic = records["extension"], records["force"], records["kinetic"]
        travel = float(ext[-1]) if len(ext) else 0.0
        window = ext >= (1.0 - STEADY_WINDOW) * travel
        mass = float(spec.mass[DRUM_BALLS:].sum())
        v = plan.simulated_pull_velocity_m_per_s
        pull = spread = moving = None
        if reading.status == "done" and window.sum() >= 3 and travel > 0.0:
            pull = float(np.mean(force[window]))
            spread = float(np.ptp(force[window]) / pull) if pull > 0.0 else math.inf
            moving = float(np.mean(kinetic[window]) / (0.5 * mass * v * v))
        balls = batch.balls(f)
        held = float(np.linalg.norm(balls.pos[DRUM_BALLS] - spec.pos[DRUM_BALLS]))
        lo, hi = STEADY_KINETIC
        sliding = pull is not None and spread <= STEADY_SPREAD and lo <= moving <= hi and held >= STEADY_WINDOW * travel
        touching = batch.contacts(f)
        on_drum = int(((touching.pairs < DRUM_BALLS).sum(axis=1) == 1).sum())
        ratio = pull / hold if sliding else None
        theta = math.radians(scn.test.wrap_angle_deg)
        extra = {
            "tension_ratio": ratio, "log_tension_ratio": math.log(ratio) if ratio else None,
            "friction_coefficient": math.log(ratio) / theta if ratio else None, "sliding": bool(sliding),
            "capstan_ratio": th["capstan_ratio"], "theory_tension_ratio": th["ratio"],
            "theory_friction_coefficient": th["friction"], "hold_force_N": hold, "pull_force_N": pull,
            "pull_spread_percent": None if spread is None else 100.0 * spread, "sliding_kinetic_ratio": moving,
            "held_end_travel_mm": display(held, "length"), "bending_tension_N": th["bending_tension"],
            "bending_share": th["bending_tension"] / th["pull"], "drum_contacts": on_drum,
        }
        status = reading.status if reading.status != "done" or sliding else "not_sliding"
        return Outcome(status=status, elongation_m=reading.extension_m, extra=extra)

    def result_rows(self, r) -> list[tuple[str, object]]:
        g = r.extra.get
        return [("tension ratio T_pull / T_hold", g("tension_ratio")),
                ("  capstan law exp(mu theta)", g("capstan_ratio")),
                ("  of a fibre of finite thickness", g("theory_tension_ratio")),
                ("friction coefficient ln(ratio) / theta", g("friction_coefficient")),
                ("  the drum's friction", g("theory_friction_coefficient")),
                ("steady sliding", g("sliding")), ("hold force [N]", g("hold_force_N")),
                ("pull while sliding [N]", g("pull_force_N")), ("held end's travel [mm]", g("held_end_travel_mm")),
                ("bending's share of the pull", g("bending_share")),
                (f"  flexible (under {FLEXIBLE_SHARE:.0%}: the capstan law's fibre)", g("bending_share") < FLEXIBLE_SHARE),
                ("contacts on the drum", g("drum_contacts"))]

    def summary_lines(self, r) -> list[str]:
        g = r.extra.get
        if not g("sliding"):
            return ["  capstan: no steady sliding, so no tension ratio"]
        lines = [f"  capstan: T_pull / T_hold {g('tension_ratio'):.4g} (exp(mu theta) {g('capstan_ratio'):.4g}, "
                 f"finite thickness {g('theory_tension_ratio'):.4g}), friction coefficient "
                 f"{g('friction_coefficient'):.4g} (drum {g('theory_friction_coefficient'):.4g})"]
        if g("bending_share") > FLEXIBLE_SHARE:
            lines.append(f"  stiff against the drum: bending EI / rho^2 is {100 * g('bending_share'):.3g} % of the pull; "
                         "the capstan law is for a flexible fibre")
        return lines

    def sweep_theory(self, scn, path: str, output: str, values) -> list[tuple[str, np.ndarray, list[float]]]:
        """ln(T_pull / T_hold) against the wrap angle [deg]: the capstan law mu theta, and a fibre of finite
        thickness's mu theta D_d / (D_d + D)."""
        if path != "test.wrap_angle_deg" or output != "log_tension_ratio":
            return []
        x = np.linspace(0.0, max(float(v) for v in values), 50)
        mu = drum_pair(scn, scn.fibre.diameter)[2]
        thin = scn.test.drum_diameter / (scn.test.drum_diameter + scn.fibre.diameter)
        return [(f"capstan law: μθ, μ = {mu:.3g}", x, list(mu * np.radians(x))),
                (r"fibre of finite thickness: $\mu\theta D_d / (D_d + D)$", x, list(mu * thin * np.radians(x)))]


def _prepend_drum(scn, spec, rope: np.ndarray, drum: np.ndarray, rc: float) -> None:
    """Lay ``spec``'s balls at ``rope`` after the drum's balls at ``drum`` (radius rc, of the fibre's
    density), every ball free and unloaded: in place."""
    n, m = spec.n_balls, len(drum)
    mass = scn.fibre.density * 4.0 / 3.0 * math.pi * rc**3
    spec.pos = np.concatenate([drum, rope])
    spec.radius = np.concatenate([np.full(m, rc), spec.radius])
    spec.mass = np.concatenate([np.full(m, mass), spec.mass])
    spec.inertia = np.concatenate([np.full(m, 0.4 * mass * rc * rc), spec.inertia])
    spec.contact_prop = contact_inputs(scn, spec.radius, drum=m)
    spec.bonds = (spec.bonds + m).astype(np.int32)
    for name in ("fix_translation", "fix_rotation"):
        setattr(spec, name, np.zeros(n + m, dtype=bool))
    for name in ("velocity", "spin", "force", "moment", "force_rate", "moment_rate", "vel0", "spin0"):
        setattr(spec, name, np.zeros((n + m, 3)))
