# The capstan law over the wrap angle: ln(T_pull / T_hold) against theta is a line of slope mu
# (the fibre of scenarios/capstan.yaml, long enough for the largest wrap).
name: sweep_wrap_angle
description: ln(T_pull / T_hold) against the wrap angle over a 5 mm drum of friction 0.3 (slope mu)
fibre:  {length: 9 mm, diameter: 0.05 mm, density: 1480 kg/m^3}
ball:   {modulus: 1.25e6 Pa, stiffness_ratio: 1.0, friction: 0.3}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 0.3}
test:   {kind: capstan, wrap_angle_deg: 180, drum_diameter: 5 mm, hold_force: 1 mN, pull_velocity: 2 mm/min}
solver: {damping: 0.7, timestep_safety: 0.8}
sweep:
  vary: {test.wrap_angle_deg: [45, 90, 135, 180]}
  outputs: [log_tension_ratio, tension_ratio, friction_coefficient]
