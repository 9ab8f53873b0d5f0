# Cost matrices W of the vibration index VI = y^T W y (paper Eqs. 15-17).
# y = a_w of each subject (m/s^2), in the cabin file's subject order.
costs:
  # the paper's Table 6, built in (hems_vibration.layouts.cost.TABLE6):
  #   equal     diag(1,1,1,1,1,1)   pilot1 pilot2 crew1 crew2 patient equipment
  #   patient   diag(1,1,0,0,1,0)
  #   two_crew  diag(1,1,1,1,0,0)
  #   equipment diag(1,1,0,0,0,1)
  table6: [equal, patient, two_crew, equipment]
  user:
    # an example of a user-defined matrix: weights by role (or by subject id);
    # a full symmetric positive semi-definite 'matrix' with 'subjects' also works
    - id: patient_first
      label: patient x4, equipment x0.5
      weights: {pilot: 1, crew: 1, patient: 4, equipment: 0.5}
