# The benchmark's yarn: scenarios/yarn_7.yaml (a core and a ring of six strands of 0.1 mm at
# 10 deg, 5 mm, the retted fibre's bonds) held by friction only (interface: none): the
# strands press on each other and the broad phase finds their contacts (mu = 1, the paper's
# ball modulus). benchmarks/lammps.py writes the same balls and bonds as a LAMMPS data file.
name: yarn_7_friction
seed: 7
fibre:  {length: 5 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7, twist: 10 deg}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: none
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
