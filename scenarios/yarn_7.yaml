# A 7-strand twisted yarn: a straight core strand and a ring of six on helices at
# 10 deg (the outer strands' helix angle; fibre.twist may also be given in turns/m,
# "277 turns/m"), strands of 0.1 mm of the retted fibre's bonds, held by interface
# bonds (illustrative inputs, as in bundle_retted). The grips hold every strand's end.
# interface: none holds the strands by their contacts only (see README, Twisted yarns).
name: yarn_7
seed: 7
fibre:  {length: 5 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7, twist: 10 deg}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: {modulus: 2.0e9 Pa, tensile_strength: 40 MPa, shear_strength: 40 MPa, radius_multiplier: 0.5}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
