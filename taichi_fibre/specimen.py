"""Scenario -> specimen: NumPy arrays of balls, bonds and contact pairs.

Geometry (Sadek et al. 2014, section 3.1.1): a straight string of n equal
balls of diameter D along the fibre axis, first centre at the origin,
neighbours touching, n = floor(l/D) + 1 (Eq. 2). Materials: ball stiffness
kn = 4 R E_c (Eq. 3a), bond stiffness per area kn_bar = E_bar / L (Eq. 3b).
Beyond the paper, ``fibre.diameter_profile`` lays one strand of touching balls
whose diameters follow a measured profile (``build_profile``).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from .quantities import typical
from .units import display

if TYPE_CHECKING:
    from .scenario import Scenario


@dataclass
class Specimen:
    """One fibre, engine-agnostic. Indices are local to the specimen; SI units."""

    pos: np.ndarray          # (n, 3) ball centres [m]
    radius: np.ndarray       # (n,) [m]
    mass: np.ndarray         # (n,) [kg]
    inertia: np.ndarray      # (n,) [kg m^2]
    bonds: np.ndarray        # (m, 2) ball pairs
    bond_prop: dict          # name -> (m,) array, the names of engine.state.BOND_INPUTS
    contact_prop: dict       # name -> (n,) array per ball, the names of engine.state.CONTACT_INPUTS
    axis: np.ndarray         # (3,) unit fibre axis
    strands: int = 1         # the first and the last ``strands`` balls are the two ends
    strand_sizes: tuple | None = None  # balls per strand where they differ (a twisted yarn), else None
    # boundary conditions and loads, set by the test kind (kinds/)
    fix_translation: np.ndarray = field(default=None)  # (n,) bool: velocity prescribed
    fix_rotation: np.ndarray = field(default=None)     # (n,) bool: spin prescribed
    velocity: np.ndarray = field(default=None)  # (n, 3) prescribed velocity [m/s]
    spin: np.ndarray = field(default=None)      # (n, 3) prescribed spin [rad/s]
    force: np.ndarray = field(default=None)     # (n, 3) external force [N]
    moment: np.ndarray = field(default=None)    # (n, 3) external moment [N m]
    force_rate: np.ndarray = field(default=None)   # (n, 3) rate at which the external force rises [N/s]
    moment_rate: np.ndarray = field(default=None)  # (n, 3) rate at which the external moment rises [N m/s]
    vel0: np.ndarray = field(default=None)      # (n, 3) initial velocity [m/s]
    spin0: np.ndarray = field(default=None)     # (n, 3) initial spin [rad/s]

    def __post_init__(self):
        n = len(self.radius)
        for name in ("fix_translation", "fix_rotation"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n, dtype=bool))
        for name in ("velocity", "spin", "force", "moment", "force_rate", "moment_rate", "vel0", "spin0"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((n, 3)))

    @property
    def n_balls(self) -> int:
        return len(self.radius)

    def axial_strengths(self) -> np.ndarray:
        """(strands, bonds per strand) tensile strengths of the bonds along each strand [Pa]
        (``build_chain`` lays them first, strand by strand; strands of a yarn with fewer bonds
        are padded with inf)."""
        if self.strand_sizes is not None:
            counts = [n - 1 for n in self.strand_sizes]
            out = np.full((self.strands, max(counts)), np.inf)
            for s, chunk in enumerate(np.split(self.bond_prop["tensile_strength"][: sum(counts)], np.cumsum(counts)[:-1])):
                out[s, : len(chunk)] = chunk
            return out
        per_strand = self.n_balls // self.strands - 1
        return self.bond_prop["tensile_strength"][: self.strands * per_strand].reshape(self.strands, per_strand)

    def clamp(self, balls) -> None:
        """Fix ``balls`` (an index or slice) in translation and rotation, at rest."""
        self.fix_translation[balls] = True
        self.fix_rotation[balls] = True


# ---- the one home of each section and stiffness formula ------------------
def fibre_area(diameter: float, strands: int = 1) -> float:
    """Cross-section of a fibre of ``strands`` strands of this diameter, which all carry the load [m^2]."""
    return strands * math.pi * diameter**2 / 4.0


@dataclass(frozen=True)
class BondSection:
    """The section of a parallel bond of radius ``radius`` = lambda min(Ra, Rb) (P&C 2004)."""

    radius: float
    area: float      # pi R^2
    inertia: float   # pi R^4 / 4
    polar: float     # pi R^4 / 2


def bond_section(radius_multiplier: float, radius_a: float, radius_b: float) -> BondSection:
    rb = radius_multiplier * min(radius_a, radius_b)
    return BondSection(radius=rb, area=math.pi * rb**2, inertia=math.pi * rb**4 / 4.0, polar=math.pi * rb**4 / 2.0)


def bond_stiffness(modulus: float, length0: float, stiffness_ratio: float) -> tuple[float, float]:
    """(kn_bar, ks_bar) per area [Pa/m]: kn_bar = E_bar / L (paper Eq. 3b), ks_bar = kn_bar / ratio."""
    kn_bar = modulus / length0
    return kn_bar, kn_bar / stiffness_ratio


def ball_contact_stiffness(radius, modulus: float):
    """A ball's contact stiffness kn = 4 R E_c (paper Eq. 3a) [N/m]."""
    return 4.0 * radius * modulus


def ball_count(length: float, diameter: float) -> int:
    """Paper Eq. 2, n = floor(l / D) + 1, robust to l/D landing a hair under an integer."""
    ratio = length / diameter
    return int(math.floor(ratio + 1e-9 * max(1.0, ratio))) + 1


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors: ``np.cross``'s arithmetic (each component a product minus a product),
    without its cost on one pair (tens of microseconds, paid per fibre of a population)."""
    a0, a1, a2 = (float(x) for x in a)
    b0, b1, b2 = (float(x) for x in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def perpendicular(axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``axis`` (deterministic choice)."""
    helper = (0.0, 0.0, 1.0) if abs(axis[2]) < 0.9 else (0.0, 1.0, 0.0)
    t = cross(helper, axis)
    return t / np.linalg.norm(t)


def bond_properties(bond, radius_a: float, radius_b: float, length0: float) -> dict[str, float]:
    """One bond's parallel-bond inputs (P&C 2004; paper Eq. 3b) for a ``Bond`` or ``Interface`` spec."""
    sec = bond_section(bond.radius_multiplier, radius_a, radius_b)
    kn_bar, ks_bar = bond_stiffness(bond.modulus, length0, bond.stiffness_ratio)
    return {"kn_area": kn_bar * sec.area, "ks_area": ks_bar * sec.area, "ks_polar": ks_bar * sec.polar,
            "kn_inertia": kn_bar * sec.inertia, "area": sec.area, "inertia": sec.inertia, "polar": sec.polar,
            "radius": sec.radius, "length0": length0, "tensile_strength": bond.tensile_strength,
            "shear_strength": bond.shear_strength}


def _tile(row: dict[str, float], m: int) -> dict[str, np.ndarray]:
    return {k: np.full(m, v, dtype=np.float64) for k, v in row.items()}


def contact_properties(scn: Scenario, radius: np.ndarray) -> dict[str, np.ndarray]:
    """PFC 4.0 linear contact, per ball: kn = 4 R E_c, ks = kn / ratio, the friction; a pair's are
    its balls' in series (``engine.state.pair_contacts``), any two balls of a specimen may touch."""
    k_ball = ball_contact_stiffness(radius, scn.ball.modulus)
    return {"kn": k_ball, "ks": k_ball / scn.ball.stiffness_ratio,
            "friction": np.full(len(radius), float(scn.ball.friction))}


@functools.cache
def _hexagonal_lattice() -> tuple[tuple[float, float], ...]:
    """The unit hexagonal lattice's points around the origin, nearest first, then by angle."""
    pts = [(a + b / 2.0, b * math.sqrt(3) / 2.0) for a in range(-4, 5) for b in range(-4, 5)]
    return tuple(sorted(pts, key=lambda p: (round(p[0] ** 2 + p[1] ** 2, 9), math.atan2(p[1], p[0]))))


def strand_offsets(k: int, spacing: float) -> np.ndarray:
    """Cross-section positions (u, v) of k touching strands: the k hexagonal-lattice points
    nearest the origin, centred."""
    uv = np.array(_hexagonal_lattice()[:k]) * spacing
    return uv - uv.mean(axis=0)


def axial_positions(scn: Scenario, d: float) -> np.ndarray:
    """(n, 2) ball centres along the axis and across it (in the crimp plane), each d from the next:
    neighbours touch, on the axis or on the crimp's curve (``crimp_centres``)."""
    if scn.fibre.crimp is None:
        n = ball_count(scn.fibre.length, d)
        return np.column_stack([np.arange(n) * d, np.zeros(n)])
    return crimp_centres(scn, d)


CHORD_TOLERANCE = 1e-10  # the centres' distance d to this fraction of d (beside the positions' rounding)
CHORD_ITERATIONS = 50


def crimp_centres(scn: Scenario, d: float) -> np.ndarray:
    """(n, 2) ball centres on the crimp's curve (``crimp_curve``), each at distance d from the next, as
    many as the curve holds: neighbours touch without overlapping, as a straight fibre's do, so the
    crimped chain starts at rest, its bonds stress-free and no contact pressed. The arc between
    neighbours is a little longer than d on a bend; it is found for all balls at once by the fixed
    point s <- s d / chord(s), from s = d, which converges where the crimp turns little within a
    ball; else (a crimp about as tight as a ball) ball by ball along the curve (``_walk``)."""
    x, y, arc = crimp_curve(scn)
    n = ball_count(arc[-1], d)  # the most the arc can hold (a chord is no longer than its arc)
    step = np.full(n - 1, d)
    for _ in range(CHORD_ITERATIONS):
        a = np.concatenate([[0.0], np.cumsum(step)])
        beyond = np.maximum(a - arc[-1], 0.0)  # past its end the curve runs on along the axis
        line = np.column_stack([np.interp(a, arc, x) + beyond, np.interp(a, arc, y)])
        chord = np.linalg.norm(np.diff(line, axis=0), axis=1)
        if np.abs(chord - d).max() <= CHORD_TOLERANCE * d + 8.0 * np.finfo(float).eps * x[-1]:  # and the rounding
            return line[a <= arc[-1] * (1.0 + 1e-12)]
        step = step * (d / chord)
    return _walk(np.column_stack([x, y]), d)


def _walk(curve: np.ndarray, d: float) -> np.ndarray:
    """(n, 2) points on the polyline ``curve`` (m, 2), each the first along it at distance d from the one
    before, from its first vertex to its end."""
    out = [curve[0]]
    centre, j, m = curve[0], 0, len(curve)
    while True:
        width, i = 64, None
        while i is None and j + 1 < m:  # the first vertex after j at least d from the centre
            ahead = curve[j + 1:j + 1 + width]
            far = np.flatnonzero(np.einsum("ij,ij->i", ahead - centre, ahead - centre) >= d * d)
            if len(far):
                i = j + 1 + int(far[0])
            elif j + 1 + width >= m:
                break
            else:
                j, width = j + width, 2 * width
        if i is None:
            return np.array(out)
        p, e = curve[i - 1], curve[i] - curve[i - 1]  # |p + t e - centre| = d, p within d: the root in (0, 1]
        f = p - centre
        a, b, c = e @ e, 2.0 * (f @ e), f @ f - d * d
        centre = p + (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a) * e
        out.append(centre)
        j = i - 1


def crimp_fold(scn: Scenario) -> str | None:
    """Why a crimp cannot be laid with balls of its fibre's diameter, or None: two balls that are not
    neighbours would overlap (a crimp tighter than its balls, folding the fibre onto itself)."""
    from .engine.state import pairs_within

    d = typical(scn.fibre.diameter)
    line = crimp_centres(scn, d)
    pos = np.column_stack([line, np.zeros(len(line))])
    pairs = pairs_within(pos, d)
    pairs = pairs[pairs[:, 1] - pairs[:, 0] >= 2]
    dist = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
    if not len(pairs) or dist.min() >= d * (1.0 - 1e-6):
        return None
    worst = int(np.argmin(dist))
    a, b = pairs[worst]
    return (f"too tight for balls of {display(d, 'length'):g} mm: balls {a} and {b} (not neighbours) would lie "
            f"{display(dist[worst], 'length'):.3g} mm apart, overlapping; use a longer wavelength or a smaller "
            f"amplitude")


# The crimp at the grips: the fibre runs straight along the axis for this many ball diameters
# from each grip, then its crimp rises over at most one wavelength (CRIMP_RAMP_WAVELENGTHS).
CRIMP_LEAD_IN_DIAMETERS = 2.0
CRIMP_RAMP_WAVELENGTHS = 1.0
CRIMP_SAMPLES = 20_001


def _smootherstep(t: np.ndarray) -> np.ndarray:
    """0 below 0, 1 above 1, and 6t^5 - 15t^4 + 10t^3 between: value, slope and curvature continuous."""
    t = np.clip(t, 0.0, 1.0)
    return t**3 * (10.0 + t * (6.0 * t - 15.0))


def crimp_curve(scn: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The crimp's centre line sampled along the axis: x, y and the arc length at each sample [m].

    The slope is the sine's, y' = A k sin(k (x - l/2)) with k = 2 pi / wavelength, times a
    window W that is 0 over a straight lead-in of ``CRIMP_LEAD_IN_DIAMETERS`` D at each grip,
    rises smoothly (smootherstep) over at most ``CRIMP_RAMP_WAVELENGTHS`` wavelengths and is 1
    in between; W is symmetric about the middle and the sine odd about it, so the fibre leaves
    both grips on the axis, along it, without curvature (y = y' = y'' = 0 there), and the grips
    hold it as a tester's jaws do: pulled straight, nothing bends it at a grip. Every full crest
    has the sine's curvature A k^2 (the one in the middle always does); nowhere is it larger.
    """
    crimp, length = scn.fibre.crimp, scn.fibre.length
    x = np.linspace(0.0, length, CRIMP_SAMPLES)
    k = 2.0 * math.pi / crimp.wavelength
    lead = CRIMP_LEAD_IN_DIAMETERS * typical(scn.fibre.diameter)
    ramp = min(CRIMP_RAMP_WAVELENGTHS * crimp.wavelength, 0.5 * length - lead)
    if ramp > 0.0:
        window = _smootherstep((x - lead) / ramp) * _smootherstep((length - lead - x) / ramp)
    else:  # too short for a crimp beside its lead-ins: straight
        window = np.zeros_like(x)
    slope = crimp.amplitude * k * np.sin(k * (x - 0.5 * length)) * window
    y = np.concatenate([[0.0], np.cumsum(0.5 * (slope[1:] + slope[:-1]) * np.diff(x))])
    y -= np.linspace(0.0, y[-1], len(y))  # rounding: both grips exactly on the axis
    return x, y, np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])


def weibull_size_factor(bond, diameter: float) -> float:
    """The Weibull size effect on a bond's strength scale: (V / V_0)^(-1/m) = (d / d_ref)^(-3/m), V ~ d^3
    the volume of a bond of diameter d (it spans one ball diameter), V_0 that at
    ``bond.weibull_reference_diameter``; 1 without one. A strand of N = l / d such bonds then has the
    weakest-link scale sigma_c (d_ref^3 / (d^2 l))^(1/m): its volume's, whatever the discretisation."""
    if bond.weibull_reference_diameter is None:
        return 1.0
    return (diameter / bond.weibull_reference_diameter) ** (-3.0 / bond.weibull_modulus)


def draw_strengths(scn: Scenario, bond_prop: dict[str, np.ndarray]) -> None:
    """With ``bond.weibull_modulus: m``, each axial bond's tensile strength (``bond_prop``, axial
    bonds only) drawn from a Weibull distribution of modulus m and scale bond.tensile_strength
    (times ``weibull_size_factor`` with a reference diameter), the shear strength in the same
    proportion, from the scenario's seed; nothing without."""
    if scn.bond.weibull_modulus:
        rng = np.random.default_rng(scn.seed)
        w = rng.weibull(scn.bond.weibull_modulus, size=len(bond_prop["tensile_strength"]))
        if scn.bond.weibull_reference_diameter is not None:  # the size effect (off: w as drawn, bitwise)
            w = w * weibull_size_factor(scn.bond, scn.fibre.diameter)
        bond_prop["tensile_strength"] = scn.bond.tensile_strength * w
        bond_prop["shear_strength"] = scn.bond.shear_strength * w


def weakest_links(scn: Scenario, spec: Specimen, balls_per_strand: int) -> np.ndarray:
    """(strands,) the tensile strength of each strand's weakest bond [Pa]: a strand pulled straight
    first breaks there. With Weibull strengths and ``spec`` a short section of the fibre (a plan
    derived without laying it out), the expected weakest of the whole strand's draws instead,
    scale Gamma(1 + 1/m) N^(-1/m) for N bonds."""
    weakest = spec.axial_strengths().min(axis=1)
    m = scn.bond.weibull_modulus
    if m and spec.n_balls // spec.strands < balls_per_strand:
        links = balls_per_strand - 1
        weakest = np.full(spec.strands, scn.bond.tensile_strength * weibull_size_factor(scn.bond, scn.fibre.diameter)
                          * math.gamma(1.0 + 1.0 / m) * links ** (-1.0 / m))
    return weakest


def crimp_peak_curvature(scn: Scenario) -> float:
    """kappa_0, the largest initial curvature of the crimp [1/m] (A k^2 at a full crest; 0 without crimp)."""
    if scn.fibre.crimp is None:
        return 0.0
    x, y, _ = crimp_curve(scn)
    dy = np.gradient(y, x)
    curvature = np.gradient(dy, x) / (1.0 + dy**2) ** 1.5
    return float(np.max(np.abs(curvature)))


def strand_extent(scn: Scenario, d: float) -> tuple[int, float]:
    """Balls per strand and the last centre's distance along the axis, without laying the balls."""
    if scn.fibre.crimp is None:
        n = ball_count(scn.fibre.length, d)
        return n, (n - 1) * d
    line = crimp_centres(scn, d)
    return len(line), float(line[-1, 0])


def frame(scn: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fibre's axis and two unit vectors across it (right-handed)."""
    axis = unit(scn.fibre.direction)
    t1 = perpendicular(axis)
    return axis, t1, cross(axis, t1)


def equal_balls(scn: Scenario, total: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(radius [m], mass [kg], moment of inertia [kg m^2]) of ``total`` solid balls of the fibre's
    diameter and density."""
    r = scn.fibre.diameter / 2.0
    mass = np.full(total, scn.fibre.density * 4.0 / 3.0 * math.pi * r**3)
    return np.full(total, r), mass, 0.4 * mass * r**2


# ---- a diameter that varies along the fibre (fibre.diameter_profile) -----
def profile_points(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(positions along the axis, diameters) of the profile's points [m]: equally spaced from the fixed
    grip (0) to the pulled grip (the fibre's length)."""
    d = np.asarray(scn.fibre.diameter_profile, dtype=float)
    return np.linspace(0.0, scn.fibre.length, len(d)), d


def profile_line(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(centres along the axis, diameters) of the balls of a diameter profile [m].

    Ball 0 is centred on the fixed grip with the profile's first diameter; each next ball touches
    the one before (centres r_i + r_{i+1} apart) and has the profile's diameter, interpolated
    linearly, at its own centre: x_{i+1} - x_i = r_i + D(x_{i+1}) / 2, solved exactly on the
    profile's segment that holds x_{i+1} (a unique root: the validator keeps |dD/dx| < 1). Balls
    are added while their centre is within the length (Eq. 2's tolerance, ``ball_count``); the last
    centre is the gauge. A constant profile is Eq. 2's layout, centres i D (the running sum would
    differ from it by rounding)."""
    xs, ds = profile_points(scn)
    length = scn.fibre.length
    if np.all(ds == ds[0]):
        n = ball_count(length, float(ds[0]))
        return np.arange(n) * float(ds[0]), np.full(n, float(ds[0]))
    limit = length + 1e-9 * length
    xs_, ds_ = xs.tolist(), ds.tolist()
    centres, diameters = [0.0], [ds_[0]]
    j, last = 0, len(xs_) - 2
    while True:
        x0, r0 = centres[-1], 0.5 * diameters[-1]
        while j < last and xs_[j + 1] - x0 - r0 - 0.5 * ds_[j + 1] < 0.0:  # the root lies past this segment
            j += 1
        half_slope = 0.5 * (ds_[j + 1] - ds_[j]) / (xs_[j + 1] - xs_[j])
        x = (x0 + r0 + 0.5 * ds_[j] - half_slope * xs_[j]) / (1.0 - half_slope)
        if x > limit:
            break
        centres.append(x)
        diameters.append(ds_[j] + 2.0 * half_slope * (min(x, xs_[j + 1]) - xs_[j]))
    return np.array(centres), np.array(diameters)


def profile_ball_estimate(scn: Scenario) -> int:
    """An upper estimate of a diameter profile's ball count without laying the balls: the integral of
    dx / D(x) over the length (the balls are about their own diameter apart), plus 1 %, plus 2."""
    xs, ds = profile_points(scn)
    dx, d0, d1 = np.diff(xs), ds[:-1], ds[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        per = np.where(d1 == d0, dx / d0, dx * np.log(d1 / d0) / (d1 - d0))
    return int(math.ceil(1.01 * float(per.sum()))) + 2


def balls_of(scn: Scenario, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(radius [m], mass [kg], moment of inertia [kg m^2]) of solid balls of these radii and the
    fibre's density, each its own (the formula of ``equal_balls``, ball by ball)."""
    rho = scn.fibre.density
    mass = np.array([rho * 4.0 / 3.0 * math.pi * r**3 for r in radius.tolist()])
    return radius, mass, 0.4 * mass * radius**2


def bond_rows(bond, radius_a: np.ndarray, radius_b: np.ndarray, length0: np.ndarray) -> dict[str, np.ndarray]:
    """``bond_properties`` bond by bond, for bonds of their own radii and rest lengths."""
    rows = [bond_properties(bond, a, b, L) for a, b, L in zip(radius_a.tolist(), radius_b.tolist(), length0.tolist())]
    return {k: np.array([row[k] for row in rows], dtype=np.float64) for k in rows[0]}


def build_profile(scn: Scenario) -> Specimen:
    """One straight strand of balls along ``fibre.diameter_profile`` (``profile_line``): bond i joins
    balls i and i + 1, its radius lambda min(r_i, r_{i+1}) (PFC), its rest length r_i + r_{i+1}
    (kn_bar = E_bar / L_i), each ball its own mass, inertia and contact stiffness 4 R_i E_c."""
    axis, _, _ = frame(scn)
    x, d = profile_line(scn)
    n = len(x)
    radius, mass, inertia = balls_of(scn, d / 2.0)
    pos = np.outer(x, axis)
    axial = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    bond_prop = bond_rows(scn.bond, radius[:-1], radius[1:], radius[:-1] + radius[1:])
    draw_strengths(scn, bond_prop)
    return Specimen(pos=pos, radius=radius, mass=mass, inertia=inertia, bonds=axial.astype(np.int32),
                    bond_prop=bond_prop, contact_prop=contact_properties(scn, radius), axis=axis, strands=1)


def build_chain(scn: Scenario) -> Specimen:
    """The paper's virtual fibre, and beyond: strands of equal balls, bonded neighbours.

    - A strand is n balls of diameter D, n = floor(l/D) + 1 (Eq. 2), along the
      axis, or along a sine when ``fibre.crimp`` is set (neighbours D apart on
      the curve, bonds stress-free in the crimped shape).
    - ``fibre.strands: k`` lays k touching strands side by side; balls facing
      each other across neighbouring strands are joined by interface bonds.
      Ball index = i k + s, so the first k balls are the fixed end and the
      last k the pulled end.
    - ``bond.weibull_modulus: m`` draws each axial bond's tensile strength
      from a Weibull distribution of modulus m and scale bond.tensile_strength
      (shear strength in the same proportion), from ``seed``; with
      ``bond.weibull_reference_diameter`` that scale is the reference
      diameter's, times ``weibull_size_factor`` (thinner bonds are stronger).

    Contacts: any two balls may touch (the engine's broad phase finds them);
    the specimen gives each ball's contact stiffness and friction.

    ``fibre.twist`` lays the strands on helices instead (a twisted yarn: ``yarn.build_yarn``);
    ``fibre.diameter_profile`` one strand of balls of varying diameter (``build_profile``).
    """
    if scn.fibre.diameter_profile is not None:
        return build_profile(scn)
    if scn.fibre.twist is not None:
        from .yarn import build_yarn

        return build_yarn(scn)
    d, k = scn.fibre.diameter, scn.fibre.strands
    r = d / 2.0
    axis, t1, t2 = frame(scn)
    line = axial_positions(scn, d)
    n = len(line)
    uv = strand_offsets(k, d)
    idx = lambda i, s: i * k + s  # noqa: E731
    centre = np.outer(line[:, 0], axis) + np.outer(line[:, 1], t1)
    pos = (centre[:, None, :] + uv[None, :, 0, None] * t1 + uv[None, :, 1, None] * t2).reshape(n * k, 3)
    total = n * k
    radius, mass, inertia = equal_balls(scn, total)

    i = np.arange(n - 1)
    axial = np.concatenate([np.stack([idx(i, s), idx(i + 1, s)], axis=1) for s in range(k)])
    rest = np.linalg.norm(pos[axial[:, 1]] - pos[axial[:, 0]], axis=1)
    bond_prop = _tile(bond_properties(scn.bond, r, r, d), len(axial))
    if scn.fibre.crimp is not None:  # rest lengths of the crimped shape: kn_bar = E_bar / L0
        for name in ("kn_area", "ks_area", "ks_polar", "kn_inertia"):
            bond_prop[name] *= d / rest
        bond_prop["length0"] = rest
    draw_strengths(scn, bond_prop)
    neighbours = [(s, t) for s in range(k) for t in range(s + 1, k)
                  if abs(np.linalg.norm(uv[s] - uv[t]) - d) < 1e-9 * d]
    bonds, props = [axial], [bond_prop]
    for s, t in neighbours:
        across = np.stack([idx(np.arange(n), s), idx(np.arange(n), t)], axis=1)
        if scn.interface != "none":  # interface: none, strands held by their contacts only
            bonds.append(across)
            props.append(_tile(bond_properties(scn.interface, r, r, d), n))
    return Specimen(
        pos=pos, radius=radius, mass=mass, inertia=inertia,
        bonds=np.concatenate(bonds).astype(np.int32), bond_prop={k: np.concatenate([p[k] for p in props]) for k in props[0]},
        contact_prop=contact_properties(scn, radius),
        axis=axis, strands=k,
    )


def critical_timestep(spec: Specimen, damping: float = 1.0, contacts: bool = True) -> float:
    """The central-difference stability limit of the specimen, 2 / (omega_max sqrt(1 + alpha)) [s].

    omega_max^2 = lambda_max(M^-1/2 K M^-1/2), K the linearised stiffness of everything that
    can act, on every ball's translation and rotation (``stiffness_bound``: a Gershgorin
    bound, so the step is never above the true limit and is the exact limit of a uniform
    chain's axial modes). ``contacts``: count the contacts (each bonded pair's and those of the
    unbonded pairs within twice their contact distance, ``contact_neighbours``) or the bonds
    only (``step_contacts`` says which a specimen needs). PFC's local damping F - alpha |F|
    sign(v) raises the force by up to (1 + alpha) where it opposes the motion, as it does in
    the mode at the limit (each ball reversing every step): hence sqrt(1 + alpha). The default
    ``damping`` is the worst, alpha -> 1 (a step safe for any damping).
    """
    return critical_timesteps([spec], [damping], [contacts])[0]


def critical_timesteps(specs: Sequence[Specimen], dampings: Sequence[float], contacts: Sequence[bool]) -> list[float]:
    """``critical_timestep`` of each specimen (with its damping and whether to count its contacts), the
    bounds in passes over many specimens at once (``stiffness_bounds``), each bitwise its own alone."""
    lams = stiffness_bounds((spec, contact_neighbours(spec) if c else None, bool(c)) for spec, c in zip(specs, contacts))
    return [float("inf") if lam <= 0.0 else 2.0 / math.sqrt(lam * (1.0 + damping)) for lam, damping in zip(lams, dampings)]


def contact_neighbours(spec: Specimen) -> np.ndarray:
    """(p, 2) the unbonded ball pairs of ``spec`` within twice their contact distance ra + rb."""
    from .engine.state import near_pairs

    return near_pairs(spec.pos, spec.radius, spec.bonds, 2.0 * (1.0 + 1e-9))


# ---- the time step: the stiffness that can act -----------------------------
STIFFNESS_CHUNK = 65_536  # pairs per NumPy block in ``stiffness_bound`` (about 3 kB each while it runs)
GROUP_PAIRS = 8_192  # pairs of specimens taken together by ``stiffness_bounds`` (one with more is taken alone)


def step_contacts(spec: Specimen) -> bool:
    """Whether the time step must count the contacts: some pair can touch before the engine's
    next check. True for strands side by side (a bundle, a yarn: pulled, a yarn's helices press
    on each other, a bundle's strands hit each other after a break; without this both were run
    again after a contact touched), when an unbonded pair lies within the broad phase's reach
    at the start (ra + rb plus its skin: the pairs it lists; a crossing) or a bonded pair
    overlaps (beyond ``UNCOUNTED_OVERLAP``: a strand laid shorter than its balls); else (a
    single strand, straight or crimped) the bonds only, and the engine watches every contact left out: one
    that touches stops the fibre (``Control.uncounted_contacts``) for a rerun with every contact
    counted."""
    from .engine.state import SKIN_RADII, UNCOUNTED_OVERLAP, near_pairs

    if spec.strands > 1:
        return True
    if touching_line(spec, UNCOUNTED_OVERLAP):  # no unbonded pair within reach, no bonded pair overlapping
        return False
    # the skin is SKIN_RADII r_min, at least SKIN_RADII / 2 of any pair's ra + rb
    listed = near_pairs(spec.pos, spec.radius, spec.bonds, 1.0 + 0.5 * SKIN_RADII)
    if len(listed):
        return True
    if len(spec.bonds) == 0:
        return False
    a, b = spec.bonds[:, 0], spec.bonds[:, 1]
    dist = np.linalg.norm(spec.pos[b] - spec.pos[a], axis=1)
    return bool((dist < (1.0 - UNCOUNTED_OVERLAP) * (spec.radius[a] + spec.radius[b])).any())


def touching_line(spec: Specimen, overlap: float) -> bool:
    """Whether ``spec`` is one straight line of balls, each bonded to the next only and none
    overlapping it by more than ``overlap`` (ra + rb): then an unbonded pair (i, i + k), k >= 2, is
    at least ra + rb + 2 r_min (1 - overlap) apart, beyond the broad phase's reach ra + rb + its skin
    (SKIN_RADII r_min), so ``step_contacts`` needs no neighbour search (the cost of a population's
    set-up)."""
    n = spec.n_balls
    chain = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    if n < 2 or spec.bonds.shape != chain.shape or not (spec.bonds == chain).all():
        return False
    axis = unit(spec.axis)
    rel = spec.pos - spec.pos[0]
    s = rel @ axis
    size = float(spec.radius.max())
    across = np.abs(rel - np.outer(s, axis)).max()
    gap = np.diff(s) - (1.0 - overlap) * (spec.radius[:-1] + spec.radius[1:])
    return bool(across <= 1e-12 * size * n and (gap >= 0.0).all())


def _frame_of(spec: Specimen) -> np.ndarray:
    """(3, 3) rows: the fibre's axis and two unit vectors across it, the frame of the bound."""
    axis = unit(spec.axis)
    t1 = perpendicular(axis)
    return np.stack([axis, t1, cross(axis, t1)])


def _cross_matrix(r: np.ndarray) -> np.ndarray:
    """(p, 3, 3) [r]x, with [r]x w = r x w."""
    z = np.zeros(len(r))
    return np.stack([np.stack([z, -r[:, 2], r[:, 1]], 1), np.stack([r[:, 2], z, -r[:, 0]], 1),
                     np.stack([-r[:, 1], r[:, 0], z], 1)], 1)


def pair_stiffness_blocks(n: np.ndarray, ra: np.ndarray, rb: np.ndarray, kn, ks, k_twist, k_bend):
    """The linearised stiffness of p ball pairs in 6 + 6 dofs (translation, rotation of A; of B):
    (p, 6, 6) blocks K_aa, K_ab, K_bb.

    A pair acts at its contact point, A's centre + ``ra``, B's + ``rb``: the relative
    displacement there, u = u_b + theta_b x r_b - u_a - theta_a x r_a, loads a normal spring
    ``kn`` along the unit normal ``n`` and a shear spring ``ks`` across it; the relative
    rotation theta_b - theta_a loads a twisting spring ``k_twist`` about n and a bending spring
    ``k_bend`` across it (a parallel bond; 0 for a contact). K = B^T S B + G^T S_r G.
    """
    p = len(n)
    nn = n[:, :, None] * n[:, None, :]
    eye = np.eye(3)[None]
    kn, ks, k_twist, k_bend = (np.broadcast_to(np.asarray(x, dtype=float), (p,))[:, None, None]
                               for x in (kn, ks, k_twist, k_bend))
    s = ks * eye + (kn - ks) * nn
    sr = k_bend * eye + (k_twist - k_bend) * nn
    ba = np.concatenate([-np.broadcast_to(eye, (p, 3, 3)), _cross_matrix(ra)], axis=2)   # (p, 3, 6)
    bb = np.concatenate([np.broadcast_to(eye, (p, 3, 3)), -_cross_matrix(rb)], axis=2)
    sba, sbb = s @ ba, s @ bb
    kaa = np.swapaxes(ba, 1, 2) @ sba
    kab = np.swapaxes(ba, 1, 2) @ sbb
    kbb = np.swapaxes(bb, 1, 2) @ sbb
    kaa[:, 3:, 3:] += sr
    kbb[:, 3:, 3:] += sr
    kab[:, 3:, 3:] -= sr
    return kaa, kab, kbb


def _pair_terms(spec: Specimen, contacts: np.ndarray | None, bonded_contacts: bool):
    """Every pair that can act: its balls, normal, lever arms and springs, in the fibre's frame: two
    terms, the bonds (with their contacts where counted), then the unbonded ``contacts`` (maybe none)."""
    from .engine.state import pair_contacts

    rot = _frame_of(spec)
    pos = spec.pos @ rot.T
    rad = spec.radius
    bp = spec.bond_prop
    bonds = np.asarray(spec.bonds, dtype=np.int64).reshape(-1, 2)
    a, b = bonds[:, 0], bonds[:, 1]
    d = pos[b] - pos[a]
    dist = np.linalg.norm(d, axis=1)
    n = d / dist[:, None]
    xc = pos[a] + n * (rad[a] + 0.5 * (dist - rad[a] - rad[b]))[:, None]  # laws.contact_point
    kn, ks = bp["kn_area"].astype(float), bp["ks_area"].astype(float)
    if bonded_contacts and len(bonds):
        cp = pair_contacts(spec.contact_prop, rad, bonds)
        kn, ks = kn + cp["kn"], ks + cp["ks"]
    terms = [(a, b, n, xc - pos[a], xc - pos[b], kn, ks, bp["ks_polar"], bp["kn_inertia"])]
    c = np.zeros((0, 2), dtype=np.int64) if contacts is None else np.asarray(contacts, dtype=np.int64).reshape(-1, 2)
    a, b = c[:, 0], c[:, 1]
    d = pos[b] - pos[a]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    cp = pair_contacts(spec.contact_prop, rad, c)
    zero = np.zeros(len(c))
    # a contact acts touching: its point on A's surface, the largest lever arm it has
    terms.append((a, b, n, n * rad[a][:, None], -n * rad[b][:, None], cp["kn"], cp["ks"], zero, zero))
    return terms


def stiffness_bound(spec: Specimen, contacts: np.ndarray | None = None, bonded_contacts: bool = True) -> float:
    """A guaranteed upper bound on lambda_max(A), A = M^-1/2 K M^-1/2 [1/s^2], K the linearised
    stiffness of the bonds (with each bonded pair's contact if ``bonded_contacts``) and of the
    unbonded ``contacts`` (pairs), in every ball's 3 translations and 3 rotations.

    A weighted Gershgorin (Collatz-Wielandt) bound: for any positive w, lambda_max(A) <=
    rho(|A|) <= max_i (|A| w)_i / w_i. With w = 1 that is the plain row sum of |A_ij|, exact
    for a uniform chain's axial modes (4 kn / m) but 1.32 times a strand's lambda_max, set by
    its coupled shear-rotation modes. Here w gives each ball the same six weights, one per dof
    in the fibre's frame: with S_i the 6 x 6 sums of |A|'s entries of ball i's rows by the
    column's dof, (|A| w)_i = S_i w, and w is the Perron vector of S_max, the entrywise
    largest S_i (then every ratio is at most rho(S_max)); the smaller of that bound and the
    plain row sum is taken. For a strand the bound is 1.14 lambda_max (a step 0.94 of the true
    limit). A's 6 x 6 diagonal blocks are assembled before their absolute values are taken (the
    couplings of a ball's two bonds cancel there); the pairs between two balls are each counted,
    a bound all the same. Taken in the fibre's frame (axis, across), so that the bound of a
    straight strand does not depend on its direction. NumPy only, in blocks of
    ``STIFFNESS_CHUNK`` pairs, one pass (``stiffness_bounds``: many specimens at once). No
    prescribed dof is removed: fixing some can only lower lambda_max.
    """
    return float(stiffness_bounds([(spec, contacts, bonded_contacts)])[0])


def stiffness_bounds(items: Iterable[tuple[Specimen, np.ndarray | None, bool]]) -> np.ndarray:
    """``stiffness_bound`` of each (specimen, contacts, bonded_contacts), in NumPy passes over groups of
    whole specimens of up to GROUP_PAIRS pairs of each kind (a batch's set-up, where one pass per fibre
    cost about a millisecond); ``items`` is read once, and only one group's pairs are held. Each bound
    is bitwise the specimen's alone: every sum over a ball's pairs runs in the same order (a specimen
    is cut into blocks only as it is alone, one with more than GROUP_PAIRS pairs taken alone), and the
    6 x 6 products are written out as sums in a fixed order (no BLAS, whose order may depend on the
    batch)."""
    out: list[np.ndarray] = []
    specs: list[Specimen] = []
    terms: list = []
    size = np.zeros(2, dtype=np.int64)  # the group's bond pairs and contact pairs
    cap = min(GROUP_PAIRS, STIFFNESS_CHUNK)  # a group of several specimens is one block
    for spec, contacts, bonded in items:
        t = _pair_terms(spec, contacts, bonded)
        pairs = np.array([len(t[0][0]), len(t[1][0])])
        if specs and (size + pairs > cap).any():
            out.append(_group_bounds(specs, terms))
            specs, terms, size = [], [], np.zeros(2, dtype=np.int64)
        specs.append(spec)
        terms.append(t)
        size += pairs
    if specs:
        out.append(_group_bounds(specs, terms))
    return np.concatenate(out) if out else np.zeros(0)


def _product(m: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(..., 6, 6) m times (..., 6) w, each row's sum in the order of its columns."""
    acc = m[..., 0] * w[..., None, 0]
    for j in range(1, 6):
        acc = acc + m[..., j] * w[..., None, j]
    return acc


PERRON_ITERATIONS = 200  # at most, for each S_max's Perron vector
PERRON_IN_PYTHON = 4  # up to this many specimens, their iterations run on Python floats (NumPy's calls cost more)


def _perron_weights(top: np.ndarray) -> np.ndarray:
    """(k, 6) the Perron vector of each (6, 6) S_max, by power iteration to a bitwise fixed point (every
    further iteration gives it again) or PERRON_ITERATIONS, each scaled to its largest entry and kept
    positive (+1e-12): any positive w gives a bound. The same numbers, for finite S_max, on NumPy arrays
    (many specimens) or Python floats (a few: measured faster up to about six): the same IEEE operations
    in the same order (``_product``'s)."""
    if len(top) > PERRON_IN_PYTHON:
        w = np.ones((len(top), 6))
        for _ in range(PERRON_ITERATIONS):
            nxt = _product(top, w)
            nxt = nxt / nxt.max(axis=1, keepdims=True) + 1e-12
            if nxt.tobytes() == w.tobytes():  # fixed points: every further iteration gives them again
                break
            w = nxt
        return w
    out = np.ones((len(top), 6))
    for k, rows in enumerate(top.tolist()):
        w = [1.0] * 6
        for _ in range(PERRON_ITERATIONS):
            w0, w1, w2, w3, w4, w5 = w
            nxt = [r0 * w0 + r1 * w1 + r2 * w2 + r3 * w3 + r4 * w4 + r5 * w5 for r0, r1, r2, r3, r4, r5 in rows]
            big = max(nxt)
            nxt = [x / big + 1e-12 for x in nxt]
            if nxt == w:
                break
            w = nxt
        out[k] = w
    return out


def _group_bounds(specs: list[Specimen], terms: list) -> np.ndarray:
    """The bounds of specimens whose pairs (of each kind) fit one block together, or of one specimen."""
    counts = np.array([s.n_balls for s in specs])
    first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    nb = int(counts.sum())
    mass = np.concatenate([s.mass for s in specs])
    inertia = np.concatenate([s.inertia for s in specs])
    scale = 1.0 / np.sqrt(np.concatenate([np.repeat(mass[:, None], 3, 1), np.repeat(inertia[:, None], 3, 1)], axis=1))
    diag = np.zeros(nb * 36)
    sums = np.zeros(nb * 36)  # S_i of the pairs, row dof x column dof
    at = np.arange(36)[None]
    for kind in (0, 1):  # every specimen's bonds (with their contacts), then its unbonded contacts, as alone
        parts = [t[kind] for t in terms]
        a, b = (np.concatenate([p[c] + f for p, f in zip(parts, first)]) for c in (0, 1))
        n, ra, rb, kn, ks, kt, kb = (np.concatenate([p[c] for p in parts]).astype(float, copy=False) for c in range(2, 9))
        for lo in range(0, len(a), STIFFNESS_CHUNK):
            sl = slice(lo, lo + STIFFNESS_CHUNK)
            ia, ib = a[sl], b[sl]
            kaa, kab, kbb = pair_stiffness_blocks(n[sl], ra[sl], rb[sl], kn[sl], ks[sl], kt[sl], kb[sl])
            sa, sb = scale[ia], scale[ib]
            off = np.abs(kab) * sa[:, :, None] * sb[:, None, :]
            for i, into, block in ((ia, diag, kaa * sa[:, :, None] * sa[:, None, :]),
                                   (ib, diag, kbb * sb[:, :, None] * sb[:, None, :]),
                                   (ia, sums, off), (ib, sums, np.swapaxes(off, 1, 2))):
                lo_ball, hi_ball = int(i.min()), int(i.max()) + 1  # only the balls of this block
                into[36 * lo_ball:36 * hi_ball] += np.bincount(((i - lo_ball)[:, None] * 36 + at).ravel(), block.ravel(),
                                                               minlength=36 * (hi_ball - lo_ball))
    s = (np.abs(diag) + sums).reshape(nb, 6, 6)
    out = np.zeros(len(specs))  # 0: a specimen without balls or without stiffness
    live = np.array([c > 0 and s[f:f + c].any() for f, c in zip(first, counts)], dtype=bool)
    if not live.any():
        return out
    if not live.all():
        s = s[np.concatenate([np.arange(f, f + c) for f, c in zip(first[live], counts[live])])]
    starts = np.concatenate([[0], np.cumsum(counts[live])[:-1]])
    plain = np.maximum.reduceat(s.sum(axis=2).max(axis=1), starts)
    top = np.maximum.reduceat(s, starts, axis=0)  # S_max of each specimen
    w = _perron_weights(top)
    per_ball = np.repeat(w, counts[live], axis=0)
    weighted = np.maximum.reduceat((_product(s, per_ball) / per_ball).max(axis=1), starts)
    out[live] = np.where(weighted < plain, weighted, plain)
    return out
