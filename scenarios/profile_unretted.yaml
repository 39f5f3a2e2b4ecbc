# The unretted hemp fibre of scenarios/unretted.yaml (Sadek et al. 2014, Table 2; bond modulus as calibrated,
# Table 3) with a diameter that varies along it. The profile is illustrative, NOT measured: five invented
# diameters, equally spaced from the fixed grip (0 mm) to the pulled grip (25 mm), around the paper's 0.34 mm.
# fibre.diameter stays the nominal diameter the stress and modulus are computed on (a lab's mean diameter);
# the balls follow the profile (README, A diameter that varies along the fibre).
name: profile_unretted
description: Unretted hemp fibre, 25 mm gauge, an illustrative diameter profile, pulled at 2 mm/min until the first bond breaks
fibre:  {length: 25 mm, diameter: 0.34 mm, density: 1480 kg/m^3, direction: [1, 0, 0],
         diameter_profile: [0.30 mm, 0.38 mm, 0.32 mm, 0.36 mm, 0.34 mm]}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 1.0}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
solver: {damping: 0.7, timestep_safety: 0.8}
