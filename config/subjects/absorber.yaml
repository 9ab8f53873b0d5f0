# Tuned beater-mass absorber across each gearbox strut (paper Section 3.6,
# Fig. 8; docs/dynamics.md). k1 = k2 follow from the tuning law
#   m_a w_t^2 = k1 + k2 + k1 k2 / K
# for the strut's axial stiffness K, which comes from the vehicle model.
# The paper gives no numbers: m_a, the damping ratio and the tuning at
# Nb/rev = 25 Hz (5 blades at 300 rpm) are project defaults.
model: tuned_absorber
parameters:
  m_a: {value: 10.0, unit: kg}                # per strut
  tuning_frequency: {value: 25.0, unit: Hz}   # Nb/rev
  damping_ratio: {value: 1.0, unit: "%"}      # of the beater mode (terminals fixed)
