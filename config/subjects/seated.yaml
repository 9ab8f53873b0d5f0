# Seated occupant (pilot, crew): Wan–Schimmels 4-DOF body on a seat mass, seat
# suspension and a massless cushion (paper Section 3.2, Fig. 4, Table 2).
# Every parameter has a value and a unit; kN/m, kN s/m, g, mm are converted.
#
# Errata / decisions (docs/dynamics.md):
# - Seat suspension damping c_s = 50 N s/m is Table 2 as printed (the stretcher
#   and equipment supports of Tables 3-4 use 750 N s/m for the "same" seat
#   data; we keep each table's own value and make both configurable).
# - Cushion: Table 2 (37.7 kN/m, 159 N s/m) is used; Table 3's swapped
#   units (159 kN/m, 37.7 N s/m) are treated as a misprint.
model: seated_wan_schimmels
parameters:
  # Wan & Schimmels body
  m1: {value: 36.00, unit: kg}          # abdomen / pelvis
  k1: {value: 49341.6, unit: N/m}       # seat surface - m1
  c1: {value: 2475.00, unit: N s/m}
  m2: {value: 5.50, unit: kg}           # viscera
  k2: {value: 20000.0, unit: N/m}       # m1 - m2
  c2: {value: 330.00, unit: N s/m}
  m3: {value: 15.00, unit: kg}          # chest
  k3: {value: 10000.0, unit: N/m}       # m2 - m3
  c3: {value: 200.00, unit: N s/m}
  m4: {value: 4.17, unit: kg}           # head
  k4: {value: 134400.0, unit: N/m}      # m3 - m4
  c4: {value: 250.00, unit: N s/m}
  k5: {value: 192000.0, unit: N/m}      # spine, m1 - m3
  c5: {value: 909.09, unit: N s/m}
  # seat and cushion (paper ref. [45])
  m_s: {value: 13.57, unit: kg}         # seat mass
  k_s: {value: 22600.0, unit: N/m}      # floor - seat suspension
  c_s: {value: 50.00, unit: N s/m}      # Table 2 value (see note above)
  k_cu: {value: 37700.0, unit: N/m}     # seat mass - seat surface (massless cushion)
  c_cu: {value: 159.00, unit: N s/m}
