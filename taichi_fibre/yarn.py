"""Twisted yarns: a bundle's strands laid on helices about the yarn axis, and their theory.

Geometry (``fibre.twist``, T turns per metre; every strand makes the same T
turns per metre, so the cross-section turns rigidly along the axis and no
strand crosses another):

- 2 to 6 strands: one ring about the axis (a plied yarn, no core strand);
  7, 19, 37 or 61 strands: a straight core strand and full rings of 6, 12,
  18 and 24 (concentric lay, as a 1+6+12 wire strand).
- Ring m lies at the smallest radius r_m at which its strands overlap neither
  the ring inside (r_m >= r_{m-1} + D) nor each other (the least distance
  between the centre lines of two neighbouring helices of the ring, found
  numerically, at least D). Untwisted, that is the touching packing; twisted,
  a ring of 6 about a core of the same diameter lifts off the core (as in a
  1+6 wire strand, whose core is made larger for that reason).
- The helix angle of a strand at radius r is atan(2 pi r T); the yarn's helix
  angle (``fibre.twist`` given as an angle) is that of the outer ring's
  centre lines.
- Every strand spans the same gauge along the axis, (n - 1) D with n =
  floor(l / D) + 1 (paper Eq. 2); its balls lie on its helix with equal
  chords (the bond lengths) of at least D, the fewest that reach: the balls of
  a strand just touch or stand a hair apart (under D / l), and kn_bar = E_bar
  / L0 with L0 each bond's own rest length (as for a crimp).

The theory (``strand_stiffness``, ``theory``) is the linear elasticity of a
helical rod clamped at both ends, and is derived in the docs (docs/theory/yarns.md).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .scenario import Scenario
    from .specimen import Specimen

# Interface bonds join balls of different strands whose centres are at most this many
# diameters apart (a gap of at most a fifth of a diameter between the balls' surfaces).
INTERFACE_REACH = 1.2
# closest_approach looks for overlapping balls among pairs at most this many diameters apart.
NEIGHBOUR_REACH = 1.5
# A ring may lift off the ring inside (or the core) by at most this many diameters: further out it
# no longer packs as a yarn (a twisted 1+6 ring floats 0.9 D off its core at 60 deg, 54 D at 89 deg).
MAX_RING_GAP = 0.5
YARN_COUNTS = (2, 3, 4, 5, 6, 7, 19, 37, 61)  # one ring; a core and full rings of 6, 12, 18, 24 (1 + 3m(m+1))

_TWIST_UNITS = {"turns/m": 1.0, "turn/m": 1.0, "tpm": 1.0, "1/m": 1.0, "/m": 1.0,
                "turns/cm": 1e2, "turn/cm": 1e2, "1/cm": 1e2, "turns/mm": 1e3, "turn/mm": 1e3, "1/mm": 1e3,
                "rad/m": 1.0 / (2.0 * math.pi)}
_ANGLE_UNITS = {"deg": math.pi / 180.0, "degree": math.pi / 180.0, "degrees": math.pi / 180.0,
                "\u00b0": math.pi / 180.0, "rad": 1.0}
_QUANTITY = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(\S.*?)?\s*$")


def parse_twist(value) -> tuple[str, float]:
    """('twist', turns per metre) or ('angle', radians) from '200 turns/m', '2 turns/cm', '10 deg'.

    A plain number is turns per metre (the Python API; a file needs the unit). Turns are
    whole turns: '1/m' is a turn per metre, 'rad/m' a radian per metre.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a twist such as '200 turns/m' or a helix angle such as '10 deg', got {value!r}")
    if isinstance(value, (int, float)):
        number, unit = float(value), "turns/m"
    elif isinstance(value, str):
        m = _QUANTITY.fullmatch(value)
        if m is None:
            raise ValueError(f"cannot read {value!r} as a twist ('200 turns/m') or a helix angle ('10 deg')")
        number, unit = float(m.group(1)), (m.group(2) or "turns/m").replace(" ", "")
    else:
        raise ValueError(f"expected a twist such as '200 turns/m' or a helix angle such as '10 deg', got {value!r}")
    if not math.isfinite(number):
        raise ValueError(f"the twist must be finite, got {value!r}")
    if unit in _TWIST_UNITS:
        return "twist", number * _TWIST_UNITS[unit]
    if unit in _ANGLE_UNITS:
        return "angle", number * _ANGLE_UNITS[unit]
    raise ValueError(f"{value!r}: the unit {unit!r} is neither a twist (turns/m, turns/cm, turns/mm, 1/m, rad/m) "
                     f"nor a helix angle (deg, rad)")


def rings(k: int) -> tuple[bool, tuple[int, ...]]:
    """(a core strand?, strands per ring) of a twisted yarn of k strands."""
    if k in YARN_COUNTS and k > 6:  # a core and m full rings, ring j of 6 j strands: k = 1 + 3 m (m + 1)
        m = next(m for m in range(1, k) if 1 + 3 * m * (m + 1) == k)
        return True, tuple(6 * j for j in range(1, m + 1))
    if 2 <= k <= 6:
        return False, (k,)
    raise ValueError(f"a twisted yarn takes 2 to 6 strands (one ring, no core strand), 7, 19, 37 or 61 "
                     f"(a core strand and full rings of 6, 12, 18 and 24); got {k}")


def max_twist(k: int, d: float) -> float:
    """The twist [turns/m] below which the outer ring's strands fit side by side at some radius:
    1 / (n D), n strands in the outer ring (a helix of pitch P has its n strands P / n apart)."""
    _, counts = rings(k)
    return 1.0 / (counts[-1] * d)


def helix_distance(r: float, n: int, twist: float) -> float:
    """The least distance between the centre lines of two neighbouring helices of a ring of n
    strands at radius r, twist T [turns/m] (2 pi / n apart in phase)."""
    beta = 2.0 * math.pi / n
    p = math.inf if twist == 0.0 else 1.0 / (2.0 * math.pi * twist)  # axial length per radian
    if not math.isfinite(p):  # untwisted, or twisted too little for a float to tell: the chord
        return 2.0 * r * math.sin(beta / 2.0)

    def h(u):  # squared distance: the second helix's point u radians further along (inf past a float's range)
        with np.errstate(over="ignore"):
            return 2.0 * r * r * (1.0 - np.cos(u + beta)) + (p * u) ** 2

    # the least lies in [-beta, 0]: for u > 0 up to 2 pi - 2 beta the first term is at least h(0),
    # beyond it the second at least h(-beta) (beta <= 2 pi / 3; for beta = pi, two strands, h is
    # even), and for u < -beta h > h(-beta)
    u = np.linspace(-beta, 0.0, 401)
    i = int(np.argmin(h(u)))
    lo, hi = u[max(i - 1, 0)], u[min(i + 1, len(u) - 1)]
    for _ in range(60):  # golden-section refinement within the grid cell
        a, b = hi - 0.618033988749895 * (hi - lo), lo + 0.618033988749895 * (hi - lo)
        if h(a) < h(b):
            hi = b
        else:
            lo = a
    return float(math.sqrt(min(h(u[i]), h(0.5 * (lo + hi)))))


def ring_radius(n: int, d: float, twist: float, inner: float) -> float:
    """The smallest radius >= ``inner`` at which a ring of n strands of diameter d does not overlap itself."""
    from scipy.optimize import brentq

    if helix_distance(inner, n, twist) >= d:
        return inner
    lo, hi = inner, max(inner, d)
    while helix_distance(hi, n, twist) < d:
        lo, hi = hi, 2.0 * hi
        if hi > 1e6 * d:
            raise ValueError(f"a ring of {n} strands does not fit at {twist:g} turns/m")
    return brentq(lambda r: helix_distance(r, n, twist) - d, lo, hi, xtol=1e-15 * d, rtol=1e-15)


@dataclass(frozen=True)
class Layout:
    """Where a yarn's strands lie: per strand its radius [m], phase [rad] and helix angle [rad]."""

    twist: float             # turns per metre
    core: bool
    counts: tuple[int, ...]  # strands per ring
    ring_radii: tuple[float, ...]
    radius: np.ndarray       # (k,)
    phase: np.ndarray        # (k,)
    angle: np.ndarray        # (k,)

    @property
    def outer_angle(self) -> float:
        return float(self.angle[-1])


def layout(k: int, d: float, twist: float, compact: bool = False) -> Layout:
    """Where the strands lie (``compact``: each ring on the one inside, see ``compact_overlap``)."""
    core, counts = rings(k)
    radii, inner = [], 0.0
    for m, n in enumerate(counts):
        floor = inner + d if (core or m > 0) else 0.0
        if compact:  # on the ring inside, or (no core) where its balls of one station touch untwisted
            inner = floor if floor > 0.0 else ring_radius(n, d, 0.0, 0.0)
        else:
            inner = ring_radius(n, d, twist, floor)
        radii.append(inner)
    radius = [0.0] * core + [r for r, n in zip(radii, counts) for _ in range(n)]
    phase = [0.0] * core + [2.0 * math.pi * j / n for n in counts for j in range(n)]
    radius = np.array(radius)
    return Layout(twist=twist, core=core, counts=counts, ring_radii=tuple(radii), radius=radius,
                  phase=np.array(phase), angle=np.arctan(2.0 * math.pi * radius * twist))


def twist_for_angle(k: int, d: float, angle: float, compact: bool = False) -> float:
    """The twist [turns/m] whose outer ring lies at the helix angle ``angle`` [rad] (0 <= angle < pi/2)."""
    from scipy.optimize import brentq

    if angle == 0.0:
        return 0.0
    target, limit = math.tan(angle), max_twist(k, d)
    if compact:  # the radii do not depend on the twist
        return target / (2.0 * math.pi * layout(k, d, 0.0, True).ring_radii[-1])

    def excess(t):
        return 2.0 * math.pi * layout(k, d, t).ring_radii[-1] * t - target

    hi = 0.5 * limit
    while excess(hi) < 0.0:  # the outer ring swells without bound as the twist nears the limit
        hi = 0.5 * (hi + limit)
    return brentq(excess, 0.0, hi, xtol=1e-12 * limit, rtol=1e-14)


def ring_gaps(lay: Layout, d: float) -> list[float]:
    """The surface gap between each ring and the one inside (the core for the first ring of a cored yarn) [m]."""
    inner = [0.0] * lay.core + list(lay.ring_radii[:-1])
    outer = list(lay.ring_radii) if lay.core else list(lay.ring_radii[1:])
    return [r - ri - d for r, ri in zip(outer, inner)]


def check(k: int, d: float, value, bonded: bool, crimped: bool, compact: bool = False,
          length: float | None = None) -> float:
    """The twist [turns/m] of ``fibre.twist: value``, or ValueError (a one-line reason).
    ``compact`` (``fibre.packing: compact``, with the yarn's ``length``): refused where balls overlap."""
    kind, x = parse_twist(value)
    if x < 0:
        raise ValueError(f"must be zero or positive (the strands are laid in Z twist), got {value!r}")
    if k == 1:
        raise ValueError("a twist needs a yarn of several strands (fibre.strands 2 to 6, 7, 19, 37 or 61)")
    if crimped:
        raise ValueError("a twisted yarn's strands are helices; fibre.crimp is not supported with fibre.twist")
    rings(k)  # the strand count
    limit = max_twist(k, d)
    if kind == "angle":
        if x >= 0.5 * math.pi:
            raise ValueError(f"a helix angle must be below 90 deg, got {value!r}")
        twist = twist_for_angle(k, d, x, compact)
    else:
        twist = x
        if twist >= limit:
            raise ValueError(f"{twist:g} turns/m is too much twist: {rings(k)[1][-1]} strands of {d * 1e3:g} mm fit "
                             f"side by side in a ring only below 1/(n D) = {limit:g} turns/m")
    if compact:
        if length is not None:
            least = compact_overlap(k, d, twist, length)
            if least < d * (1.0 - 1e-9):
                angle = math.degrees(math.atan(2.0 * math.pi * layout(k, d, twist, True).ring_radii[-1] * twist))
                raise ValueError(f"packing: compact at {twist:.4g} turns/m ({angle:.3g} deg): balls of neighbouring "
                                 f"strands would overlap (centres {least / d:.3g} D apart); less twist, or packing: clear")
        return twist
    reach = (INTERFACE_REACH - 1.0) if bonded else MAX_RING_GAP
    gaps = ring_gaps(layout(k, d, twist), d)
    if gaps and max(gaps) > reach * d:
        most = _twist_for_gap(k, d, reach * d, twist)
        angle = math.degrees(math.atan(2.0 * math.pi * layout(k, d, most).ring_radii[-1] * most))
        what = "the gap that interface bonds bridge (use interface: none for more)" if bonded else \
            "as far as the strands still pack as a yarn"
        raise ValueError(f"at {twist:.4g} turns/m a ring lies {max(gaps) / d:.3g} D off the one inside, beyond "
                         f"{reach:g} D, {what}; at most {most:.4g} turns/m ({angle:.3g} deg) for this yarn")
    return twist


def _twist_for_gap(k: int, d: float, gap: float, above: float) -> float:
    """The twist [turns/m] below ``above`` at which the widest gap between a ring and the one inside is ``gap``."""
    from scipy.optimize import brentq

    return brentq(lambda t: max(ring_gaps(layout(k, d, t), d)) - gap, 0.0, above, xtol=1e-9 * above)


def ball_total(scn: Scenario) -> int:
    """The balls of a yarn, without laying them out (each strand's count from its helix)."""
    from .specimen import ball_count

    d = scn.fibre.diameter
    gauge = (ball_count(scn.fibre.length, d) - 1) * d
    lay = layout(scn.fibre.strands, d, scn.fibre.twist, compact(scn))
    return int(sum(strand_spacing(gauge, d, r, a)[0] for r, a in zip(lay.radius, lay.angle)))


# ---- the specimen ---------------------------------------------------------
def _chord(ds: float, r: float, angle: float) -> float:
    """The straight distance between two points ds apart along a helix of radius r and helix angle ``angle``."""
    if r == 0.0 or angle == 0.0:
        return ds
    return math.hypot(ds * math.cos(angle), 2.0 * r * math.sin(0.5 * ds * math.sin(angle) / r))


def strand_spacing(gauge: float, d: float, r: float, angle: float) -> tuple[int, float]:
    """(balls, contour spacing [m]) of a strand spanning ``gauge`` along the axis with chords of at least d."""
    lo, hi = d, 2.0 * d  # the contour step whose chord is d
    if _chord(d, r, angle) < d:
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _chord(mid, r, angle) < d else (lo, mid)
        step = hi
    else:
        step = d
    contour = gauge / math.cos(angle)
    gaps = int(math.floor(contour / step * (1.0 + 1e-12)))
    return gaps + 1, contour / gaps


def compact(scn: Scenario) -> bool:
    """``fibre.packing: compact``: each ring laid on the one inside."""
    return getattr(scn.fibre, "packing", "clear") == "compact"


def strand_paths(scn: Scenario) -> tuple[Layout, list[np.ndarray]]:
    """The layout and each strand's ball centres [m] (axis along x, before turning onto fibre.direction)."""
    return _paths(scn.fibre.strands, scn.fibre.diameter, scn.fibre.twist, scn.fibre.length, compact(scn))


def _paths(k: int, d: float, twist: float, length: float, packed: bool) -> tuple[Layout, list[np.ndarray]]:
    from .specimen import ball_count

    lay = layout(k, d, twist, packed)
    gauge = (ball_count(length, d) - 1) * d
    paths = []
    for r, phi, a in zip(lay.radius, lay.phase, lay.angle):
        n, ds = strand_spacing(gauge, d, r, a)
        s = np.arange(n) * ds
        z = s * math.cos(a)
        z[-1] = gauge  # the clamp's plane exactly
        theta = phi + 2.0 * math.pi * twist * z
        paths.append(np.column_stack([z, r * np.cos(theta), r * np.sin(theta)]))
    return lay, paths


def ball_order(sizes) -> np.ndarray:
    """The ball order of a yarn whose strands have ``sizes`` balls, as positions in the strands laid
    one after the other: every strand's first ball, the strands' interiors, every strand's last ball."""
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    return np.concatenate([start, *[start[s] + np.arange(1, n - 1) for s, n in enumerate(sizes)],
                           start + np.array(sizes) - 1])


def build_yarn(scn: Scenario) -> Specimen:
    """A twisted yarn as a specimen: the first k balls are the strands' first ends (one per
    strand), the last k their last ends; axial bonds first, strand by strand; then interface
    bonds (unless ``interface: none``) between balls of different strands at most
    ``INTERFACE_REACH`` D apart. Contacts: any two balls (the engine's broad phase finds them)."""
    from scipy.spatial import cKDTree

    from .scenario import Interface
    from .specimen import Specimen, bond_properties, contact_properties, draw_strengths, equal_balls, frame

    d, k = scn.fibre.diameter, scn.fibre.strands
    r = d / 2.0
    axis, t1, t2 = frame(scn)
    _, paths = strand_paths(scn)
    sizes = [len(p) for p in paths]
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    local = np.concatenate(paths)
    order = ball_order(sizes)
    index = np.empty(len(order), dtype=np.int64)
    index[order] = np.arange(len(order))  # block position -> ball index
    pos = (np.outer(local[order, 0], axis) + np.outer(local[order, 1], t1) + np.outer(local[order, 2], t2))
    strand = np.repeat(np.arange(k), sizes)[order]
    total = len(pos)
    radius, mass, inertia = equal_balls(scn, total)

    def bonded(pairs, spec_row):
        rest = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
        props = {key: np.full(len(pairs), v, dtype=np.float64) for key, v in spec_row.items()}
        for name in ("kn_area", "ks_area", "ks_polar", "kn_inertia"):
            props[name] *= d / rest  # kn_bar = E_bar / L0, L0 the bond's own rest length
        props["length0"] = rest
        return props

    axial = np.concatenate([index[np.stack([start[s] + np.arange(sizes[s] - 1), start[s] + np.arange(1, sizes[s])], 1)]
                            for s in range(k)])
    bond_prop = bonded(axial, bond_properties(scn.bond, r, r, d))
    draw_strengths(scn, bond_prop)
    bonds, props = [axial], [bond_prop]
    if isinstance(scn.interface, Interface):
        across = cKDTree(pos).query_pairs(INTERFACE_REACH * d * (1.0 + 1e-12), output_type="ndarray")
        across = across[strand[across[:, 0]] != strand[across[:, 1]]]
        bonds.append(across)
        props.append(bonded(across, bond_properties(scn.interface, r, r, d)))
    return Specimen(pos=pos, radius=radius, mass=mass, inertia=inertia,
                    bonds=np.concatenate(bonds).astype(np.int32),
                    bond_prop={key: np.concatenate([p[key] for p in props]) for key in props[0]},
                    contact_prop=contact_properties(scn, radius),
                    axis=axis, strands=k, strand_sizes=tuple(sizes))


def compact_overlap(k: int, d: float, twist: float, length: float) -> float:
    """The least distance [m] between the centres of two balls of a compact yarn (``packing: compact``)
    that are not neighbours along a strand: at least d where nothing overlaps.

    Compact, each ring lies on the one inside (r_1 = D about the core): the continuous helices of a
    twisted ring of 6 would then cut into each other (``helix_distance`` < D), but its strands'
    balls stand at the same axial stations, so the neighbours of one station are the untwisted
    chord apart (D) and those of the next station stand off by the step along the axis; the
    balls nest as beads do, and up to some twist (about 30 deg for a 1+6 yarn) no two overlap."""
    from scipy.spatial import cKDTree

    _, paths = _paths(k, d, twist, length, True)
    pos = np.concatenate(paths)
    start = np.concatenate([[0], np.cumsum([len(p) for p in paths])])
    pairs = cKDTree(pos).query_pairs(NEIGHBOUR_REACH * d, output_type="ndarray")
    if not len(pairs):
        return math.inf
    lo, hi = pairs.min(axis=1), pairs.max(axis=1)
    along = (hi - lo == 1) & ~np.isin(hi, start)  # neighbours along one strand (bonded)
    pairs = pairs[~along]
    if not len(pairs):
        return math.inf
    return float(np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1).min())


def closest_approach(spec: Specimen) -> float:
    """The least distance between the centres of two balls of different strands, or of one strand
    but not neighbours along it [m] (at least D when nothing overlaps)."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(spec.pos).query_pairs(NEIGHBOUR_REACH * 2.0 * spec.radius.max(), output_type="ndarray")
    bonded = {tuple(sorted(p)) for p in spec.bonds[: sum(n - 1 for n in spec.strand_sizes)].tolist()}
    keep = np.array([tuple(sorted(p)) not in bonded for p in pairs.tolist()], dtype=bool) if len(pairs) else []
    pairs = pairs[keep] if len(pairs) else pairs
    if not len(pairs):
        return math.inf
    return float(np.linalg.norm(spec.pos[pairs[:, 1]] - spec.pos[pairs[:, 0]], axis=1).min())


# ---- theory: a helical rod clamped at both ends ---------------------------
@dataclass(frozen=True)
class RodStiffness:
    """A strand's section stiffnesses as a rod [N, N m^2]: EA, shear GA, bending EI, torsion GJ."""

    axial: float
    shear: float
    bending: float
    torsion: float


def rod_stiffness(scn: Scenario) -> RodStiffness:
    """The continuum equivalents of a strand of parallel bonds (P&C 2004): kn_bar A L = E_bar A,
    ks_bar A L, kn_bar I L = E_bar I, ks_bar J L per bond of length L (kn_bar = E_bar / L)."""
    from .specimen import bond_section

    r = scn.fibre.diameter / 2.0
    sec = bond_section(scn.bond.radius_multiplier, r, r)
    e, g = scn.bond.modulus, scn.bond.modulus / scn.bond.stiffness_ratio
    return RodStiffness(axial=e * sec.area, shear=g * sec.area, bending=e * sec.inertia, torsion=g * sec.polar)


def _skew(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


def _helix(radius: float, angle: float, contour: float, n: int):
    """n points along a helix of phase 0 (arc length s, centre x, tangent t), about e_z."""
    s = np.linspace(0.0, contour, n)
    theta = s * math.sin(angle) / radius
    x = np.column_stack([radius * np.cos(theta), radius * np.sin(theta), s * math.cos(angle)])
    t = np.column_stack([-math.sin(angle) * np.sin(theta), math.sin(angle) * np.cos(theta),
                         np.full(n, math.cos(angle))])
    return s, x, t


def _compliances(rod: RodStiffness, t: np.ndarray):
    tt = t[:, :, None] * t[:, None, :]
    eye = np.eye(3)[None]
    return tt / rod.axial + (eye - tt) / rod.shear, tt / rod.torsion + (eye - tt) / rod.bending


def _clamped_helix(rod: RodStiffness, radius: float, angle: float, gauge: float, points: int | None = None):
    """The clamped helix pulled by a unit displacement: (s, x, t, N, M, flexibility) (see strand_stiffness)."""
    contour = gauge / math.cos(angle)
    turns = contour * math.sin(angle) / (2.0 * math.pi * radius)
    n = points or int(max(4001, 400 * turns)) | 1
    s, x, t = _helix(radius, angle, contour, n)
    cf, cm = _compliances(rod, t)
    arm = _skew(x[-1][None] - x)                      # m = M + arm N
    arm_t = np.transpose(arm, (0, 2, 1))
    g = np.zeros((n, 6, 6))
    g[:, :3, :3] = cf + arm_t @ cm @ arm
    g[:, :3, 3:] = arm_t @ cm
    g[:, 3:, :3] = cm @ arm
    g[:, 3:, 3:] = cm
    w = np.full(n, 2.0)  # Simpson's rule
    w[1:-1:2], w[0], w[-1] = 4.0, 1.0, 1.0
    flexibility = np.tensordot(w, g, axes=1) * (s[1] - s[0]) / 3.0
    wrench = np.linalg.solve(flexibility, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    return s, x, t, wrench[:3], wrench[3:], flexibility


def strand_stiffness(rod: RodStiffness, radius: float, angle: float, gauge: float, points: int | None = None) -> float:
    """The axial stiffness [N/m] of a helical rod (radius, helix angle from the axis) spanning
    ``gauge`` along the axis, both ends clamped (position and rotation), one end pulled along
    the axis: linear theory of a naturally curved rod (Love 1944, ch. 19; Kirchhoff rod with
    extension and shear). With the wrench w = (N, M) at the pulled end, the section at s
    carries n = N and m = M + (x_end - x(s)) x N; the end's displacement and rotation are
    F w, F = int B^T C^-1 B ds (Castigliano), C the section's compliance in the strand's own
    frame; the clamp gives w = F^-1 (delta e_z, 0) and the stiffness [F^-1]_zz."""
    if radius == 0.0 or angle == 0.0:
        return rod.axial / gauge
    return float(_clamped_helix(rod, radius, angle, gauge, points)[3][2])


def static_field(rod: RodStiffness, radius: float, angle: float, gauge: float, at: np.ndarray):
    """(displacement, rotation) at the arc lengths ``at`` of the clamped helix (phase 0) whose
    pulled end moves a unit along the axis: theta = int C_M^-1 m ds, u = int (C_F^-1 N + theta x t) ds."""
    if radius == 0.0 or angle == 0.0:
        frac = at / at[-1] if len(at) > 1 else np.zeros(1)
        return np.column_stack([np.zeros_like(at), np.zeros_like(at), frac]), np.zeros((len(at), 3))
    s, x, t, force, moment, _ = _clamped_helix(rod, radius, angle, gauge)
    cf, cm = _compliances(rod, t)
    m = moment[None] + np.cross(x[-1][None] - x, force[None])
    kappa = np.einsum("nij,nj->ni", cm, m)

    def integral(f):  # cumulative trapezoid (the grid is fine: 400 points a turn)
        out = np.zeros_like(f)
        out[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(s)[:, None], axis=0)
        return out

    theta = integral(kappa)
    u = integral(np.einsum("nij,j->ni", cf, force) + np.cross(theta, t))
    return (np.column_stack([np.interp(at, s, u[:, i]) for i in range(3)]),
            np.column_stack([np.interp(at, s, theta[:, i]) for i in range(3)]))


def static_velocities(scn: Scenario, spec: Specimen, v: float) -> tuple[np.ndarray, np.ndarray]:
    """The yarn's steady quasi-static velocities and spins when its grip moves at ``v`` along the
    axis (each strand's ``static_field`` times v; the fixed ends at rest): the start of a pull,
    as the affine profile is a straight strand's."""
    lay, paths = strand_paths(scn)
    if sum(len(p) for p in paths) != spec.n_balls:  # a short section of the yarn (a plan derived without it)
        lay, paths = strand_paths(scn.with_overrides({"fibre.length": float((spec.pos[-1] - spec.pos[0]) @ spec.axis)}))
    rod = rod_stiffness(scn)
    gauge = float(paths[0][-1, 0])
    frames = np.column_stack([spec.axis, perpendicular_frame(spec.axis)])  # local (z, x, y) -> space
    vel, spin = [], []
    for path, r, phi, a in zip(paths, lay.radius, lay.phase, lay.angle):
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]) if r == 0.0 else \
            path[:, 0] / math.cos(a)  # arc length along the helix
        u, theta = static_field(rod, r, a, gauge, s)
        c, si = math.cos(phi), math.sin(phi)
        turn = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])  # phase 0 -> this strand's phase
        u, theta = u @ turn.T, theta @ turn.T
        vel.append(v * u[:, [2, 0, 1]] @ frames.T)
        spin.append(v * theta[:, [2, 0, 1]] @ frames.T)
    order = ball_order([len(p) for p in paths])
    vel, spin = np.concatenate(vel)[order], np.concatenate(spin)[order]
    k = spec.strands
    vel[:k], spin[:k], spin[-k:] = 0.0, 0.0, 0.0
    vel[-k:] = v * spec.axis
    return vel, spin


def perpendicular_frame(axis: np.ndarray) -> np.ndarray:
    """(3, 2) the transverse directions t1, t2 that ``build_yarn`` lays the cross-section in."""
    from .specimen import perpendicular

    t1 = perpendicular(axis)
    return np.column_stack([t1, np.cross(axis, t1)])


def uniform_helix_stiffness(rod: RodStiffness, radius: float, angle: float, gauge: float) -> float:
    """The long-yarn limit of ``strand_stiffness`` (no shear): a helix deformed into a helix,
    its ends neither turning about the axis nor spinning about it; the clamps' end layers
    neglected. 1/k_s = 1/EA + r^2 / (cos^2 a (EI cos^2 a + GJ sin^2 a)) per length along the
    strand, and the axial stiffness k_s / (cos a) / gauge (docs/theory/yarns.md)."""
    if angle == 0.0:
        return rod.axial / gauge
    c2, s2 = math.cos(angle) ** 2, math.sin(angle) ** 2
    ks = 1.0 / (1.0 / rod.axial + radius**2 / (c2 * (rod.bending * c2 + rod.torsion * s2)))
    return ks / math.cos(angle) / gauge


def theory(scn: Scenario) -> dict:
    """The initial stiffness and modulus of a yarn whose strands are held only at the grips:
    each strand's ``strand_stiffness`` in parallel. The modulus is the code's: stress = force
    over k pi D^2 / 4, strain = extension over fibre.length."""
    from .specimen import ball_count, fibre_area

    d, k = scn.fibre.diameter, scn.fibre.strands
    gauge = (ball_count(scn.fibre.length, d) - 1) * d
    lay = layout(k, d, scn.fibre.twist or 0.0, compact(scn))
    rod = rod_stiffness(scn)
    per_strand = np.array([strand_stiffness(rod, r, a, gauge) for r, a in zip(lay.radius, lay.angle)])
    stiffness = float(per_strand.sum())
    return {"stiffness_N_per_m": stiffness, "strand_stiffness_N_per_m": per_strand,
            "modulus_Pa": stiffness * scn.fibre.length / fibre_area(d, k),
            "outer_helix_angle_rad": lay.outer_angle, "gauge_m": gauge, "layout": lay}


def hearle_modulus_ratio(angle: float, poisson: float = 0.0) -> float:
    """Continuous-filament yarn theory (Hearle, Grosberg & Backer 1969), a continuum of filaments
    filling the yarn, each on a helix of angle theta (tan theta = (r / R) tan alpha), strained
    e (cos^2 theta - nu sin^2 theta) when the yarn is strained e and its radii shrink by nu e:
    E_yarn / E_fibre = (1 / (pi R^2)) int cos^2 theta (cos^2 theta - nu sin^2 theta) 2 pi r dr
    = (1 + nu) cos^2 alpha - nu ln(sec^2 alpha) / tan^2 alpha; cos^2 alpha without lateral
    contraction (nu = 0). The yarn stress is the force over the yarn's cross-section (fibre
    substance cut square to the axis); alpha the surface helix angle."""
    if angle == 0.0:
        return 1.0
    u = math.tan(angle) ** 2
    return (1.0 + poisson) / (1.0 + u) - poisson * math.log1p(u) / u


def filament_ratios(lay: Layout, poisson: float = 0.0) -> dict:
    """The same theory strand by strand for a yarn of k strands at helix angles theta_j (the
    ``layout``'s centre lines): strand j strained e (cos^2 theta_j - nu sin^2 theta_j), its
    tension's axial part times cos theta_j, so the force is EA e sum_j cos theta_j (cos^2 theta_j -
    nu sin^2 theta_j). As modulus (and, for linear strands of one breaking strain that fail when
    the most strained, the straight core, breaks, as strength) over the untwisted yarn's:
    ``code``: yarn stress = force / (k A), the code's (sum over k); ``hearle``: force over the
    yarn's cross-section sum_j A / cos theta_j, which tends to ``hearle_modulus_ratio`` as the
    strands fill the section as a continuum."""
    c = np.cos(lay.angle)
    per = c * (c**2 - poisson * (1.0 - c**2))
    return {"code": float(per.mean()), "hearle": float(per.sum() / (1.0 / c).sum())}


def continuous_filament(scn: Scenario, poisson: float = 0.0) -> dict:
    """The friction-only yarn's modulus [Pa] and strength [Pa] by ``filament_ratios`` (the code's
    yarn stress, force / (k pi D^2 / 4)): the untwisted yarn's times the ratio. Untwisted: the
    strands' parallel sum (``theory``) and a straight strand's bond strength, lambda^2 sigma_t
    (a parallel bond of radius lambda R carrying the axial force alone)."""
    lay = layout(scn.fibre.strands, scn.fibre.diameter, scn.fibre.twist or 0.0, compact(scn))
    ratio = filament_ratios(lay, poisson)["code"]
    e0 = theory(scn.with_overrides({"fibre.twist": 0.0}))["modulus_Pa"]
    strength = scn.bond.radius_multiplier ** 2 * scn.bond.tensile_strength
    return {"ratio": ratio, "modulus_Pa": e0 * ratio, "strength_Pa": strength * ratio, "layout": lay}


def parallel_stiffness(scn: Scenario) -> float:
    """The strands' stiffness straight and in parallel, k EA / G [N/m]: no yarn of them is stiffer
    (a strand's strain is at most the yarn's), whatever holds its strands."""
    th_gauge = (_ball_count(scn) - 1) * scn.fibre.diameter
    return scn.fibre.strands * rod_stiffness(scn).axial / th_gauge


def _ball_count(scn: Scenario) -> int:
    from .specimen import ball_count

    return ball_count(scn.fibre.length, scn.fibre.diameter)


def softness(scn: Scenario) -> float:
    """How many times softer than ``parallel_stiffness`` the yarn can be: held only at its grips
    (``theory``), its softest. Interface bonds and contacts make it stiffer."""
    return parallel_stiffness(scn) / theory(scn)["stiffness_N_per_m"]


def travel(scn: Scenario, stress: float, yarn_stress: bool) -> float:
    """The grip's travel [m] at which the yarn, at its stiffest (``parallel_stiffness``), carries
    ``stress`` (``yarn_stress``: force over k pi D^2 / 4), or its most stretched strand reaches the
    bond stress ``stress``. The shortest travel: a pull paced on it lasts at least the quasi-static
    time however the strands are held; the step cap allows for ``softness``."""
    from .specimen import fibre_area

    if yarn_stress:
        return stress * fibre_area(scn.fibre.diameter, scn.fibre.strands) / parallel_stiffness(scn)
    return stress / scn.bond.modulus * (_ball_count(scn) - 1) * scn.fibre.diameter


def axial_transit(scn: Scenario, spec: Specimen) -> float:
    """The slowest strand's axial transit at its stiffness as a clamped helix [s],
    sqrt(m (n_j - 1) / k_j) ((n - 1) sqrt(m / kn_bar A) for a straight strand)."""
    th = theory(scn)
    lay, d = th["layout"], scn.fibre.diameter
    sizes = [strand_spacing(th["gauge_m"], d, r, a)[0] for r, a in zip(lay.radius, lay.angle)]
    return float(max(math.sqrt(spec.mass[0] * (n - 1) / k) for n, k in zip(sizes, th["strand_stiffness_N_per_m"])))


# ---- the curves a twist sweep draws (sweep.write_sweep) ------------------------
def _twists(scn: Scenario, twists) -> np.ndarray:
    return np.linspace(0.0, max(twists), 41) if max(twists) > 0 else np.zeros(1)


def angle_scale(scn: Scenario, twists) -> tuple[str, np.ndarray, np.ndarray]:
    """(label, twists [turns/m], the outer ring's helix angles [deg]) for a twist sweep's top axis."""
    d, k = scn.fibre.diameter, scn.fibre.strands
    t = _twists(scn, twists)
    angle = [math.degrees(layout(k, d, x, compact(scn)).outer_angle) for x in t]
    return "outer strands' helix angle [deg]", t, np.array(angle)


def sweep_theory(scn: Scenario, output: str, twists) -> list[tuple[str, np.ndarray, list[float]]]:
    """The theory curves a twist sweep of a yarn without interface bonds draws: the modulus by
    continuous-filament theory (``continuous_filament``: strands held by their contacts, no lateral
    contraction) and by the clamped helices (``theory``: strands held only at the grips), the
    strength by continuous-filament theory (the core breaks first). None with interface bonds."""
    from .scenario import Interface

    if isinstance(scn.interface, Interface) or output not in ("modulus_GPa", "max_stress_MPa"):
        return []
    t = _twists(scn, twists)
    points = [scn.with_overrides({"fibre.twist": float(x)}) for x in t]
    cf = [continuous_filament(p) for p in points]
    if output == "max_stress_MPa":
        return [(r"continuous-filament theory: the core breaks first (strength × Σ cos³$\theta_j$ / k)", t,
                 [c["strength_Pa"] * 1e-6 for c in cf])]
    return [(r"continuous-filament theory, no lateral contraction (E × Σ cos³$\theta_j$ / k)", t,
             [c["modulus_Pa"] * 1e-9 for c in cf]),
            ("strands held only at the grips (clamped helices)", t, [theory(p)["modulus_Pa"] * 1e-9 for p in points])]
