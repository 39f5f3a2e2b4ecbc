"""Scenario -> specimen: NumPy arrays of balls, bonds and contact pairs.

Geometry (Sadek et al. 2014, section 3.1.1): a straight string of n equal
balls of diameter D along the fibre axis, first centre at the origin,
neighbours touching, n = floor(l/D) + 1 (Eq. 2). Materials: ball stiffness
kn = 4 R E_c (Eq. 3a), bond stiffness per area kn_bar = E_bar / L (Eq. 3b).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .engine import layout as L
from .scenario import Scenario


@dataclass
class Specimen:
    """One fibre, engine-agnostic. Indices are local to the specimen."""

    pos: np.ndarray          # (n, 3) ball centres [m]
    radius: np.ndarray       # (n,) [m]
    mass: np.ndarray         # (n,) [kg]
    inertia: np.ndarray      # (n,) [kg m^2]
    bonds: np.ndarray        # (m, 2) ball pairs
    bond_prop: np.ndarray    # (m, N_BOND_PROP), see engine.layout
    contacts: np.ndarray     # (c, 2) candidate pairs for the ball contact law
    contact_prop: np.ndarray  # (c, N_CONTACT_PROP)
    axis: np.ndarray         # (3,) unit fibre axis
    # boundary conditions, filled by the loading controller
    bc: np.ndarray = field(default=None)        # (n,) bit mask
    ext: np.ndarray = field(default=None)       # (n, 4, 3)
    vel0: np.ndarray = field(default=None)      # (n, 3) initial velocity [m/s]

    def __post_init__(self):
        n = len(self.radius)
        if self.bc is None:
            self.bc = np.zeros(n, dtype=np.int32)
        if self.ext is None:
            self.ext = np.zeros((n, L.N_EXT, 3))
        if self.vel0 is None:
            self.vel0 = np.zeros((n, 3))

    @property
    def n_balls(self) -> int:
        return len(self.radius)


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


def bond_properties(scn: Scenario, radius_a: float, radius_b: float, length0: float) -> np.ndarray:
    """One row of parallel-bond properties (P&C 2004; paper Eq. 3b)."""
    rb = scn.bond.radius_multiplier * min(radius_a, radius_b)
    area = math.pi * rb**2
    inertia = math.pi * rb**4 / 4.0
    polar = math.pi * rb**4 / 2.0
    kn_bar = scn.bond.modulus / length0
    ks_bar = kn_bar / scn.bond.stiffness_ratio
    row = np.zeros(L.N_BOND_PROP)
    row[L.BD_KNA] = kn_bar * area
    row[L.BD_KSA] = ks_bar * area
    row[L.BD_KSJ] = ks_bar * polar
    row[L.BD_KNI] = kn_bar * inertia
    row[L.BD_AREA] = area
    row[L.BD_INERTIA] = inertia
    row[L.BD_POLAR] = polar
    row[L.BD_RADIUS] = rb
    row[L.BD_SIGMA_C] = scn.bond.tensile_strength
    row[L.BD_TAU_C] = scn.bond.shear_strength
    row[L.BD_LENGTH0] = length0
    row[L.BD_INV_AREA] = 1.0 / area
    row[L.BD_R_OVER_I] = rb / inertia
    row[L.BD_R_OVER_J] = rb / polar
    return row


def contact_properties(scn: Scenario, radius: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """PFC 4.0 linear contact: per-ball kn = 4 R E_c in series, ks = kn / ratio."""
    k_ball = 4.0 * radius * scn.ball.modulus
    ka, kb = k_ball[pairs[:, 0]], k_ball[pairs[:, 1]]
    prop = np.zeros((len(pairs), L.N_CONTACT_PROP))
    prop[:, L.CP_KN] = ka * kb / (ka + kb)
    prop[:, L.CP_KS] = prop[:, L.CP_KN] / scn.ball.stiffness_ratio
    prop[:, L.CP_MU] = scn.ball.friction
    return prop


def build_chain(scn: Scenario) -> Specimen:
    """The paper's virtual fibre: n equal balls in a straight line, bonded neighbours.

    Contact candidates are every pair of balls up to two apart along the
    chain: the only pairs a straight or moderately bent chain can bring into
    touch (no neighbour search is done).
    """
    d = scn.fibre.diameter
    r = d / 2.0
    n = ball_count(scn.fibre.length, d)
    axis = unit(scn.fibre.direction)
    pos = np.outer(np.arange(n) * d, axis)
    radius = np.full(n, r)
    mass = np.full(n, scn.fibre.density * 4.0 / 3.0 * math.pi * r**3)
    inertia = 0.4 * mass * r**2
    bonds = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).astype(np.int32)
    bond_prop = np.tile(bond_properties(scn, r, r, d), (n - 1, 1))
    gap = [np.stack([np.arange(n - k), np.arange(k, n)], axis=1) for k in (1, 2) if n > k]
    contacts = np.concatenate(gap).astype(np.int32)
    return Specimen(
        pos=pos, radius=radius, mass=mass, inertia=inertia,
        bonds=bonds, bond_prop=bond_prop,
        contacts=contacts, contact_prop=contact_properties(scn, radius, contacts),
        axis=axis,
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
    """
    n = spec.n_balls
    k = np.zeros((n, 4))  # normal, shear, twist, bending
    bp, cp = spec.bond_prop, spec.contact_prop
    lever2 = spec.radius**2  # contact point at the ball surface for touching equal balls
    for end in (0, 1):
        ib, ic = spec.bonds[:, end], spec.contacts[:, end]
        np.add.at(k[:, 0], ib, bp[:, L.BD_KNA])
        np.add.at(k[:, 1], ib, bp[:, L.BD_KSA])
        np.add.at(k[:, 2], ib, bp[:, L.BD_KSJ])
        np.add.at(k[:, 3], ib, bp[:, L.BD_KNI] + bp[:, L.BD_KSA] * lever2[ib])
        np.add.at(k[:, 0], ic, cp[:, L.CP_KN])
        np.add.at(k[:, 1], ic, cp[:, L.CP_KS])
        np.add.at(k[:, 3], ic, cp[:, L.CP_KS] * lever2[ic])
    with np.errstate(divide="ignore"):
        t_tran = np.sqrt(spec.mass[:, None] / k[:, :2])
        t_rot = np.sqrt(spec.inertia[:, None] / k[:, 2:])
    return float(min(t_tran.min(), t_rot.min()))
