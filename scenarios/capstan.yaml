# A capstan test: a hemp fibre wrapped half a turn over a fixed drum, a dead weight on one end,
# the other end pulled until the whole wrap slides; T_pull / T_hold against exp(mu theta).
# Thin bonds (radius_multiplier 0.3) make a flexible fibre, as the capstan law assumes.
name: capstan
description: A 50 um fibre wrapped 180 deg over a 5 mm drum of friction 0.3, held by 1 mN and pulled until it slides
fibre:  {length: 9 mm, diameter: 0.05 mm, density: 1480 kg/m^3}
ball:   {modulus: 1.25e6 Pa, stiffness_ratio: 1.0, friction: 0.3}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 0.3}
test:   {kind: capstan, wrap_angle_deg: 180, drum_diameter: 5 mm, hold_force: 1 mN, pull_velocity: 2 mm/min}
solver: {damping: 0.7, timestep_safety: 0.8}
