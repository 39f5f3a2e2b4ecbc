# The friction-only yarn (interface: none, real contacts, mu = 1): modulus and strength
# against twist, to set beside continuous-filament theory (Hearle, Grosberg & Backer
# 1969: E_yarn / E_fibre about cos^2 alpha, alpha the surface helix angle). Needs the
# general contact engine (issue 16): with today's fixed candidate list the strands meet
# only the balls that were near them at set-up, and slide past the rest.
name: sweep_twist_friction
description: Friction-only yarn, modulus and strength against helix angle (needs general contacts)
fibre:  {length: 10 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7, twist: 0 deg}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: none
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: load_drop, load_drop: 0.5}
sweep:
  vary: {fibre.twist: [0 deg, 5 deg, 10 deg, 15 deg, 20 deg]}
  outputs: [modulus_GPa, max_stress_MPa, strain_percent]
