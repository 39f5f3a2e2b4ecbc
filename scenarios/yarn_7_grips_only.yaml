# The 7-strand yarn of yarn_7 with its strands held only at the grips: no interface
# bonds and contacts made negligible (E_c = 1e-3 Pa: a contact's kn is 1e-13 of a
# bond's kn_bar A), pulled to a small stress: the initial modulus of README "Twisted
# yarns" (each strand a helical rod clamped at both ends), tested in tests/test_yarn.py.
name: yarn_7_grips_only
fibre:  {length: 5 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7, twist: 10 deg}
ball:   {modulus: 1e-3 Pa, stiffness_ratio: 1.0, friction: 0.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0}
interface: none
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: target_stress, target_stress: 1 MPa}
