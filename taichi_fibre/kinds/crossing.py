"""Crossing fibres: a second fibre pressed across the scenario's fibre, then pulled along it.

The scenario's fibre A lies as in every test and is held (every ball, in
translation and rotation): the fixed fibre. Fibre B, of the same balls and
length, crosses it at ``test.crossing_angle_deg`` (measured from A's axis, in
the plane of A's axis and the transverse direction), its middle ball on A's
middle ball, one contact distance less ``normal_load`` / kn above it (kn: the
pair's contact stiffness, the two balls' in series), so that B starts at rest
under its load. The load ``test.normal_load`` presses B's middle ball onto A
from the first step; B's balls are kept from spinning (a fibre pulled at its
centre across another would roll like a log rather than slide). A pull along
A's axis on the same ball rises from zero, over ``solver.ramp_periods``
periods of B on the contact spring, to ``PULL_OVER_FRICTION`` times
mu N (at least ``MIN_PULL`` N), mu the pair's friction, then holds; B sticks
until the pull reaches mu N, then slides. The test ends when B's middle ball
has slid ``test.slide_distance`` along A (by default ``DEFAULT_SLIDE_STICKS``
times the stick displacement mu N / ks): a short slide, so that B does not
ride down A's round middle ball (its drop s^2 / (4 R) is kept under
``MAX_DROP`` of the overlap, a longer slide is refused), the ball-on-ball
geometry of two crossing strings of balls.

Measured at the end (sliding): the contact's normal force and overlap (the
closed forms: the load N and N / kn), and its shear force, the sliding
friction, with its ratio to the normal force (closed form: mu). The curve's
extension is the slide of B's middle ball (the engine's last ball) along A's
axis, its force the pull the rest of the specimen resists it with.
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

ANGLE_RANGE_DEG = (10.0, 170.0)  # a crossing: the neighbours of the two middle balls keep clear of each other
PULL_OVER_FRICTION = 2.0         # the pull rises to this many times the friction limit mu N ...
MIN_PULL = 0.1                   # ... and to at least this fraction of N (a frictionless pair)
SLIDE_TIME_FACTOR = 10           # the step cap: this many times the expected steps
RECORDS = 400                    # curve records over the expected steps
MIN_SLIDE_STICKS = 3.0           # a slide must be at least this many stick displacements, or B never slides
MIN_STICK_OF_LENGTH = 1e-12      # the stick displacement must be at least this fraction of the fibre length
DEFAULT_SLIDE_STICKS = 20.0      # test.slide_distance's default: this many times the stick displacement mu N / ks
MAX_DROP = 0.01                  # a slide s lowers B over A's round ball by s^2 / (4 R): at most this part of the overlap


def pair_stiffness(scn, r: float) -> tuple[float, float, float]:
    """The A-B contact's kn, ks [N/m] and friction (``engine.state.pair_contacts`` of two scenario balls)."""

    radius = np.array([r, r])
    pc = pair_contacts(specimen.contact_properties(scn, radius), radius, np.array([[0, 1]]))
    return float(pc["kn"][0]), float(pc["ks"][0]), float(pc["friction"][0])


class Crossing(TestKind):
    name = "crossing"
    title = "crossing fibres test"
    fields = {
        "crossing_angle_deg": (Number | None, Field(
            None, description="crossing: the angle between the two fibres' axes, in degrees (10 to 170)")),
        "normal_load": (Force | None, Field(None, description="crossing: the force pressing fibre B onto A [N]")),
        "slide_distance": (Length | None, Field(
            None, description="crossing: how far B's middle ball slides along A before the test ends [m] "
                              f"(default {DEFAULT_SLIDE_STICKS:g} times the stick displacement mu N / ks); "
                              "capstan: how far the pulled end travels [m]")),
    }
    uses = ("crossing_angle_deg", "normal_load", "slide_distance")
    plots_curve = True
    figure = "friction"  # the pull against the slide, with mu N
    measures = ()  # a friction test: no tensile measures (its forces are in its own keys)
    extra_keys = ("normal_force_N", "theory_normal_force_N", "overlap_mm", "theory_overlap_mm", "friction_force_N",
                  "friction_coefficient", "theory_friction_coefficient", "crossing_contacts")

    # ---- scenario checks ----------------------------------------------
    def specimen_balls(self, fibre_balls: int) -> int:
        """Fibre A and fibre B, of the same balls (``load`` appends B)."""
        return 2 * fibre_balls

    def check(self, test) -> None:
        lo, hi = ANGLE_RANGE_DEG
        angle = test.crossing_angle_deg
        if angle is None:
            raise ValueError("a crossing test needs test.crossing_angle_deg, the angle between the fibres "
                             f"({lo:g} to {hi:g} degrees)")
        if not (math.isfinite(angle) and lo <= angle <= hi):
            raise ValueError(f"crossing_angle_deg must be from {lo:g} to {hi:g} degrees (two fibres that cross), "
                             f"got {angle:g}")
        if test.normal_load is None or not test.normal_load > 0.0:
            raise ValueError("a crossing test needs a positive test.normal_load (e.g. '1e-4 N'), the force "
                             "pressing one fibre onto the other")
        if test.slide_distance is not None and not test.slide_distance > 0.0:
            raise ValueError("slide_distance must be positive")

    def refuse(self, plan, scn, source: str) -> None:
        d = plan.diameter_m
        if scn.fibre.strands != 1:
            raise ScenarioError(source, "fibre.strands", "a crossing test is of two single-strand fibres")
        if scn.fibre.crimp is not None:
            raise ScenarioError(source, "fibre.crimp", "a crossing test lays two straight fibres; remove the crimp")
        if plan.n_balls // 2 < 3:  # the plan counts both fibres
            raise ScenarioError(source, "fibre.length", "a crossing test needs fibres of at least three balls")
        kn, _, _ = pair_stiffness(scn, d / 2.0)
        if scn.test.normal_load / kn > 0.05 * d:
            raise ScenarioError(source, "test.normal_load",
                                f"{scn.test.normal_load:.3g} N presses the balls {scn.test.normal_load / kn / d:.3g} "
                                f"diameters into each other (kn {kn:.3g} N/m); a linear contact is for overlaps "
                                "up to 0.05 D")
        overlap = scn.test.normal_load / kn
        _, ks, mu = pair_stiffness(scn, d / 2.0)
        stick = max(mu, MIN_PULL) * float(scn.test.normal_load) / ks  # B's elastic travel before it slides
        if stick < MIN_STICK_OF_LENGTH * scn.fibre.length:
            raise ScenarioError(source, "test.normal_load",
                                f"{scn.test.normal_load:.3g} N moves B by {stick:.3g} m before it slides, too little "
                                f"for the balls' positions to resolve (at least {MIN_STICK_OF_LENGTH:g} of "
                                f"fibre.length); press harder")
        if self.slide(scn, d) < MIN_SLIDE_STICKS * stick:
            raise ScenarioError(source, "test.slide_distance",
                                f"{self.slide(scn, d):.3g} m is less than {MIN_SLIDE_STICKS:g} times B's elastic "
                                f"travel before it slides (mu N / ks = {stick:.3g} m): the test would end before "
                                "B slides and report a friction coefficient below mu")
        longest = 2.0 * math.sqrt(MAX_DROP * overlap * d / 2.0)
        if self.slide(scn, d) > longest:
            raise ScenarioError(source, "test.slide_distance",
                                f"{self.slide(scn, d):.3g} m is more than {longest:.3g} m: B would ride down A's "
                                f"middle ball by over {MAX_DROP:g} of the overlap N / kn ({overlap:.3g} m)")

    def slide(self, scn, d: float) -> float:
        if scn.test.slide_distance is not None:
            return float(scn.test.slide_distance)
        _, ks, mu = pair_stiffness(scn, d / 2.0)
        return DEFAULT_SLIDE_STICKS * max(mu, MIN_PULL) * float(scn.test.normal_load) / ks

    # ---- loads -------------------------------------------------------
    def load(self, setup: Setup) -> Loading:
        scn, spec, d, dt = setup.scenario, setup.specimen, setup.diameter, setup.timestep
        r = d / 2.0
        n = spec.n_balls
        kn, ks, mu = pair_stiffness(scn, r)
        load = float(scn.test.normal_load)
        angle = math.radians(scn.test.crossing_angle_deg)
        axis, tdir = spec.axis, setup.tdir
        up = np.cross(axis, tdir)
        mid = n // 2
        u_b = math.cos(angle) * axis + math.sin(angle) * tdir
        centre = spec.pos[mid] + (d - load / kn) * up
        # B's balls ordered so that its middle one, which the loads act on, is the specimen's last
        offsets = [k for k in range(n) if k != mid] + [mid]
        pos_b = centre + np.outer((np.array(offsets) - mid) * d, u_b)
        slot = {k: i for i, k in enumerate(offsets)}
        bonds_b = np.array([[slot[k] + n, slot[k + 1] + n] for k in range(n - 1)], dtype=np.int32)
        _append(spec, pos_b, bonds_b)
        spec.clamp(slice(0, n))  # A, the fixed fibre
        spec.fix_rotation[n:] = True  # B slides, it does not roll
        last = spec.n_balls - 1
        spec.force[last] = -load * up
        mass_b = float(spec.mass[n:].sum())
        period = 2.0 * math.pi * math.sqrt(mass_b / kn)
        ramp_steps = max(1, math.ceil(scn.solver.ramp_periods * period / dt))
        pull = max(PULL_OVER_FRICTION * mu, MIN_PULL) * load
        spec.force_rate[last] = pull / (ramp_steps * dt) * axis
        # (the step: loading.prepare takes that of the two fibres in contact, B appended here)
        slide = self.slide(scn, d)
        # after the pull passes mu N (half the ramp when it rises to twice that): sliding under the
        # excess pull, at most pull - mu N, on B's mass
        onset = ramp_steps * min(1.0, mu * load / pull)
        excess = max(pull - mu * load, 1e-12 * load)
        expected_steps = int(onset + math.sqrt(2.0 * slide * mass_b / excess) / dt + ramp_steps * 0.5) + 1
        max_steps = int(min(scn.solver.max_steps, SLIDE_TIME_FACTOR * expected_steps))
        record_every = max(1, expected_steps // RECORDS)
        control = Control(dt=dt, damping=scn.solver.damping, max_steps=max_steps, record_every=record_every,
                          tdir=tdir, energy_check=False, ramp_steps=ramp_steps,
                          watch=Watch("extension", above=True, level=slide))
        return Loading(control, expected_steps, record_every, max_steps)

    def theory(self, scn, plan) -> dict[str, float]:
        """The contact's closed forms: normal force N, overlap N / kn, friction coefficient mu."""
        kn, _, mu = pair_stiffness(scn, plan.diameter_m / 2.0)
        return {"normal_force": float(scn.test.normal_load), "overlap": float(scn.test.normal_load) / kn,
                "friction": mu}

    # ---- results -----------------------------------------------------
    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        theory = prepared.theory
        n_a = prepared.specimen.n_balls // 2
        touching = batch.contacts(f)
        across = (touching.pairs[:, 0] < n_a) != (touching.pairs[:, 1] < n_a)
        normal = float(touching.normal_force[across].sum())
        shear = np.linalg.norm(touching.shear_force[across].sum(axis=0)) if across.any() else 0.0
        overlap = float(touching.overlap[across].max()) if across.any() else 0.0
        extra = {
            "normal_force_N": normal, "theory_normal_force_N": theory["normal_force"],
            "overlap_mm": display(overlap, "length"), "theory_overlap_mm": display(theory["overlap"], "length"),
            "friction_force_N": float(shear), "friction_coefficient": float(shear / normal) if normal > 0 else None,
            "theory_friction_coefficient": theory["friction"], "crossing_contacts": int(across.sum()),
        }
        status = reading.status
        return Outcome(status=status, elongation_m=reading.extension_m, extra=extra)

    def record_capacity(self, scn, plan) -> int:
        return int(min(plan.max_steps // plan.record_every + 2, 2 * RECORDS + 16))

    def result_rows(self, r) -> list[tuple[str, object]]:
        g = r.extra.get
        return [("contact normal force [N]", g("normal_force_N")), ("  closed form: the load [N]", g("theory_normal_force_N")),
                ("overlap [mm]", g("overlap_mm")), ("  closed form N / kn [mm]", g("theory_overlap_mm")),
                ("sliding friction [N]", g("friction_force_N")), ("friction coefficient", g("friction_coefficient")),
                ("  the pair's friction", g("theory_friction_coefficient")),
                ("contacts between the fibres", g("crossing_contacts"))]

    def summary_lines(self, r) -> list[str]:
        g = r.extra.get
        return [f"  contact: normal force {g('normal_force_N'):.4g} N (load {g('theory_normal_force_N'):.4g} N), "
                f"friction {g('friction_force_N'):.4g} N, coefficient {g('friction_coefficient')}"]


def _append(spec, pos_b: np.ndarray, bonds_b: np.ndarray) -> None:
    """Add fibre B (balls like A's first, bonded like A's first bond) to ``spec`` in place."""
    n, m = spec.n_balls, len(pos_b)
    rep = lambda a: np.concatenate([a, np.repeat(a[:1], m, axis=0)])  # noqa: E731
    spec.pos = np.concatenate([spec.pos, pos_b])
    spec.radius, spec.mass, spec.inertia = rep(spec.radius), rep(spec.mass), rep(spec.inertia)
    spec.contact_prop = {k: rep(v) for k, v in spec.contact_prop.items()}
    spec.bond_prop = {k: np.concatenate([v, np.repeat(v[:1], len(bonds_b))]) for k, v in spec.bond_prop.items()}
    spec.bonds = np.concatenate([spec.bonds, bonds_b]).astype(np.int32)
    for name in ("fix_translation", "fix_rotation"):
        setattr(spec, name, np.concatenate([getattr(spec, name), np.zeros(m, dtype=bool)]))
    for name in ("velocity", "spin", "force", "moment", "force_rate", "moment_rate", "vel0", "spin0"):
        setattr(spec, name, np.concatenate([getattr(spec, name), np.zeros((m, 3))]))
    assert spec.n_balls == n + m
