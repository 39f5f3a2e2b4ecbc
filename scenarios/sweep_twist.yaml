# The initial modulus of the 7-strand yarn held only at the grips against twist
# (README, Twisted yarns: the modulus-twist curve beside the clamped-helix theory).
name: sweep_twist
description: Initial modulus against the outer strands' helix angle, strands held only at the grips
fibre:  {length: 5 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7, twist: 0 deg}
ball:   {modulus: 1e-3 Pa, stiffness_ratio: 1.0, friction: 0.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: none
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: target_stress, target_stress: 1 MPa}
sweep:
  vary: {fibre.twist: [0 deg, 2 deg, 5 deg, 10 deg, 15 deg, 20 deg]}
  outputs: [modulus_GPa, max_force_N, strain_percent]
