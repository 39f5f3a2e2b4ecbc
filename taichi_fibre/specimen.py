"""Scenario -> specimen: NumPy arrays of balls, bonds and contact pairs.

Geometry (Sadek et al. 2014, section 3.1.1): a straight string of n equal
balls of diameter D along the fibre axis, first centre at the origin,
neighbours touching, n = floor(l/D) + 1 (Eq. 2). Materials: ball stiffness
kn = 4 R E_c (Eq. 3a), bond stiffness per area kn_bar = E_bar / L (Eq. 3b).
Beyond the paper, ``fibre.diameter_profile`` lays one strand of touching balls
whose diameters follow a measured profile (``build_profile``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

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


def perpendicular(axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``axis`` (deterministic choice)."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.cross(helper, axis)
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


def strand_offsets(k: int, spacing: float) -> np.ndarray:
    """Cross-section positions (u, v) of k touching strands: the k hexagonal-lattice points
    nearest the origin, centred."""
    pts = [(a + b / 2.0, b * math.sqrt(3) / 2.0) for a in range(-4, 5) for b in range(-4, 5)]
    pts.sort(key=lambda p: (round(p[0] ** 2 + p[1] ** 2, 9), math.atan2(p[1], p[0])))
    uv = np.array(pts[:k]) * spacing
    return uv - uv.mean(axis=0)


def axial_positions(scn: Scenario, d: float) -> np.ndarray:
    """(n, 2) ball centres along the axis and across it (in the crimp plane), spaced d along the line."""
    if scn.fibre.crimp is None:
        n = ball_count(scn.fibre.length, d)
        return np.column_stack([np.arange(n) * d, np.zeros(n)])
    x, y, arc = crimp_curve(scn)
    n = ball_count(arc[-1], d)
    a = np.arange(n) * d
    return np.column_stack([np.interp(a, arc, x), np.interp(a, arc, y)])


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
    from .scenario import typical  # here: specimen is imported by the lab side without the scenario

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
    x, _, arc = crimp_curve(scn)
    n = ball_count(arc[-1], d)
    return n, float(np.interp((n - 1) * d, arc, x))


def frame(scn: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fibre's axis and two unit vectors across it (right-handed)."""
    axis = unit(scn.fibre.direction)
    t1 = perpendicular(axis)
    return axis, t1, np.cross(axis, t1)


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
      axis, or along a sine when ``fibre.crimp`` is set (spaced D along the
      curve, bonds stress-free in the crimped shape).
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


def critical_timestep(spec: Specimen) -> float:
    """PFC's critical step: min over balls and dofs of sqrt(m/k), sqrt(I/k).

    Each ball's stiffness per dof sums what acts on it: for translation the
    bonds' kn_bar A and ks_bar A and the contacts' kn and ks; for rotation the
    bonds' ks_bar J (twist) and kn_bar I (bending) plus the rotational
    stiffness of every shear spring about the ball centre, ks d^2, d being the
    distance from the centre to the contact point (PFC counts ks R^2 for
    contacts too). Without that last term the step is too long for bending:
    a cantilever with local damping 0.7 diverged at 0.8 of the shorter estimate.

    The contacts counted are each bonded pair's and those of the unbonded pairs within twice
    their contact distance in the specimen as laid out (``contact_neighbours``): the balls a
    ball can touch without its fibre moving far (for a straight strand, the next but one).
    """
    from .engine.state import pair_contacts

    n = spec.n_balls
    k = np.zeros((n, 4))  # normal, shear, twist, bending
    bp = spec.bond_prop
    pairs = np.concatenate([spec.bonds.reshape(-1, 2), contact_neighbours(spec)]).astype(np.int64)
    cp = pair_contacts(spec.contact_prop, spec.radius, pairs)
    lever2 = spec.radius**2  # contact point at the ball surface for touching equal balls
    for end in (0, 1):
        ib, ic = spec.bonds[:, end], pairs[:, end]
        np.add.at(k[:, 0], ib, bp["kn_area"])
        np.add.at(k[:, 1], ib, bp["ks_area"])
        np.add.at(k[:, 2], ib, bp["ks_polar"])
        np.add.at(k[:, 3], ib, bp["kn_inertia"] + bp["ks_area"] * lever2[ib])
        np.add.at(k[:, 0], ic, cp["kn"])
        np.add.at(k[:, 1], ic, cp["ks"])
        np.add.at(k[:, 3], ic, cp["ks"] * lever2[ic])
    with np.errstate(divide="ignore"):
        t_tran = np.sqrt(spec.mass[:, None] / k[:, :2])
        t_rot = np.sqrt(spec.inertia[:, None] / k[:, 2:])
    return float(min(t_tran.min(), t_rot.min()))


def contact_neighbours(spec: Specimen) -> np.ndarray:
    """(p, 2) the unbonded ball pairs of ``spec`` within twice their contact distance ra + rb."""
    from .engine.state import near_pairs

    return near_pairs(spec.pos, spec.radius, spec.bonds, 2.0 * (1.0 + 1e-9))
