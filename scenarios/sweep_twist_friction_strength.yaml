# The friction-only yarn (interface: none, real contacts, mu = 1): the strength (the maximum stress)
# against twist, beside continuous-filament yarn theory (Hearle, Grosberg & Backer
# 1969; README, Twisted yarns). Two choices make the yarn the theory's:
# - packing: compact: the ring of 6 lies on the core (r = D). Laid clear of its
#   neighbours' helices (packing: clear) a twisted ring floats off the core (5 um at
#   20 deg) and slackens by drawing in before the core holds it; compact, the ring
#   strands' balls nest (no two overlap up to about 30 deg).
# - ball modulus = the bond modulus (1.05e10 Pa): a strand as stiff across as along
#   (an isotropic strand; contact kn = D E_c, 4/pi of a bond's kn_bar A), so the ring
#   hardly presses into the core: the theory's "radii kept, no lateral contraction".
#   The paper's E_c = 1.25e7 Pa makes a contact 660 times softer than a bond here.
name: sweep_twist_friction_strength
description: Friction-only yarn, strength against the outer strands' helix angle (pulled to failure)
fibre:  {length: 5 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7, packing: compact, twist: 0 deg}
ball:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: none
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: load_drop, load_drop: 0.5}
sweep:
  vary: {fibre.twist: [0 deg, 5 deg, 10 deg, 15 deg, 20 deg, 25 deg]}
  outputs: [max_stress_MPa, modulus_GPa, strain_percent, failure_mode]
