# Recumbent patient on a stretcher (paper Section 3.3, Fig. 5-6, Table 3), in
# the project's 6-DOF formulation (docs/dynamics.md):
# head, upper body, lower body (heave + pitch each) on a massless cushion on a
# Hermite-element Euler–Bernoulli litter on two spring-damper supports.
#
# Errata / decisions (docs/dynamics.md):
# - Cushion: Table 3 prints 159 kN/m and 37.7 N s/m, while the text says "same
#   properties as the seat"; Table 2's 37.7 kN/m and 159 N s/m are used.
# - Supports: Table 3 gives 750 N s/m (Table 2's seat has 50 N s/m); the
#   Table 3 value is kept here.
# - Stretcher EI = 2200 kN m^2 is the paper's value; it makes the litter
#   practically rigid (first free-free bending mode ~ 580 Hz on 1.8 m). A
#   steel-tube litter of 14.34 kg would be nearer 10-20 kN m^2: the value is
#   doubtful but kept as the default.
# - Table 3 labels the lower body inertia "I_h" (misprint for I_l).
# - beam_damping_ratio, head_offset, n_elements and default_span are project
#   choices, not paper data.
model: recumbent_patient
parameters:
  m_h: {value: 5.50, unit: kg}            # head
  I_h: {value: 0.03, unit: kg m^2}
  m_t: {value: 36.00, unit: kg}           # upper body
  I_t: {value: 1.10, unit: kg m^2}
  m_l: {value: 15.30, unit: kg}           # lower body
  I_l: {value: 0.90, unit: kg m^2}
  k_hu: {value: 0.10, unit: kN/m}         # neck
  c_hu: {value: 1.30, unit: N s/m}
  k_ul: {value: 0.00, unit: kN/m}         # hip (no stiffness in the paper)
  c_ul: {value: 2576.5, unit: N s/m}
  k_u: {value: 25.0, unit: kN/m}          # upper-body tissue (split over 2 contact points)
  c_u: {value: 182.1, unit: N s/m}
  k_l: {value: 17.2, unit: kN/m}          # lower-body tissue
  c_l: {value: 380.6, unit: N s/m}
  l_h: {value: 0.1, unit: m}              # head half length (contact 2 l_h)
  l_uh: {value: 0.3, unit: m}             # upper-body CG to neck
  l_ul: {value: 0.3, unit: m}             # upper-body CG to hip
  l_l: {value: 0.3, unit: m}              # lower-body half length (contact 2 l_l)
  k_cu: {value: 37.7, unit: kN/m}         # cushion over the whole contact length (Table 2)
  c_cu: {value: 159.0, unit: N s/m}
  k_s: {value: 22.6, unit: kN/m}          # each stretcher support
  c_s: {value: 750.0, unit: N s/m}
  EI: {value: 2200.0, unit: kN m^2}       # litter flexural rigidity (see note)
  m_st: {value: 14.34, unit: kg}          # litter mass, uniform
  beam_damping_ratio: {value: 2.0, unit: "%"}   # project choice: every bending mode
  n_elements: {value: 12, unit: "1"}      # Hermite elements (< 0.1 % on 3 modes)
  head_offset: {value: 0.2, unit: m}      # head end of the litter to the top of the head
  default_span: {value: 1.8, unit: m}     # used only when no point positions are given
