# Two unretted hemp fibres crossing at 60 degrees: B pressed onto A, then pulled along it until it slides.
name: crossing
description: Two 3 mm unretted fibres crossing at 60 deg, B pressed on A by 20 uN and pulled along A past friction
fibre:  {length: 3 mm, diameter: 0.34 mm, density: 1480 kg/m^3, direction: [1, 0, 0]}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 0.5}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 1.0}
test:   {kind: crossing, crossing_angle_deg: 60, normal_load: 2e-5 N}
solver: {damping: 0.7, timestep_safety: 0.8}
