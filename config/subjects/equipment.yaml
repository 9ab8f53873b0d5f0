# Rigid medical equipment on two supports (paper Section 3.4, Fig. 7, Table 4).
# Heave + pitch about the CG, CG at mid-span. The paper's dimensions
# l_e1 = l_e2 = 0.75 m assume a 1.5 m point spacing; the span is taken from the
# cabin geometry (the two attachment points' distance) and default_span is
# used only when no positions are given.
#
# Errata / decisions: the supports use Table 4's 750 N s/m (Table 2's seat
# suspension, which Table 4 claims to copy, has 50 N s/m).
model: rigid_equipment
parameters:
  m_e: {value: 150.0, unit: kg}
  I_e: {value: 28.125, unit: kg m^2}   # = m_e (1.5 m)^2 / 12, a uniform 1.5 m body
  k_s: {value: 22.6, unit: kN/m}       # each support
  c_s: {value: 750.0, unit: N s/m}     # each support
  default_span: {value: 1.5, unit: m}
