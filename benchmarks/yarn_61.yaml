# The 100 000-ball specimen of issue 16: a 61-strand twisted yarn of 40 mm (a straight core
# and full rings of 6, 12, 18 and 24 strands, the outer ring at 10 deg), strands of 24.4 um of
# the retted fibre's bonds, held by friction only (interface: none, mu = 1), pulled to its
# first break. Thin strands (24.4 um) so that 40 mm holds about 100 000 balls (100 970).
# Paced at quasi_static_ratio 0.5: the test lasts half the slowest clock (a ring strand's
# axial transit as a helix held only at its grips, 16 axial transits of a straight strand:
# so about 8 of those), not 15 of it, so that it runs in about half an hour on one shared core.
# It is not quasi-static and says so (the grips' forces differ by up to 41 % of the peak; see
# README, Benchmarks): a memory and throughput benchmark, not a strength.
name: yarn_61
seed: 61
fibre:  {length: 40 mm, diameter: 0.0244 mm, density: 1480 kg/m^3, strands: 61, twist: 10 deg}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: none
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
solver: {quasi_static_ratio: 0.5}
