# Demo HEMS cabin: the paper's Section 4.1 demonstration (Tamer et al., Aerospace 2020).
# Read by `hems-vibration rank --config config/cabin/demo_cabin.yaml` (docs/layouts.md).
# Positions in m, vehicle body frame (REP 103: x forward, y left, z up); they must
# match the demo helicopter's attachment grid (checked when the vehicle is loaded).
cabin:
  name: demo_hems_cabin
  axis: z                     # subjects couple through the vertical DOF of each point
  sides: [L, R]               # lateral order; L is +y (left)
  attachment_points:          # pilots at row 1, cabin mounting locations rows 2..5
    - {label: 1L, position: [ 2.125, 0.9, 0.0], row: 1, side: L}
    - {label: 1R, position: [ 2.125,-0.9, 0.0], row: 1, side: R}
    - {label: 2L, position: [ 1.125, 0.9, 0.0], row: 2, side: L}
    - {label: 2R, position: [ 1.125,-0.9, 0.0], row: 2, side: R}
    - {label: 3L, position: [ 0.375, 0.9, 0.0], row: 3, side: L}
    - {label: 3R, position: [ 0.375,-0.9, 0.0], row: 3, side: R}
    - {label: 4L, position: [-0.375, 0.9, 0.0], row: 4, side: L}
    - {label: 4R, position: [-0.375,-0.9, 0.0], row: 4, side: R}
    - {label: 5L, position: [-1.125, 0.9, 0.0], row: 5, side: L}
    - {label: 5R, position: [-1.125,-0.9, 0.0], row: 5, side: R}
  subjects:                   # the VI vector y of the paper's Eq. 15, in Table 6 order
    - {id: pilot1, role: pilot, model: ../subjects/seated.yaml, mount: single, label: pilot}
    - {id: pilot2, role: pilot, model: ../subjects/seated.yaml, mount: single, label: co-pilot}
    - {id: crew1, role: crew, model: ../subjects/seated.yaml, mount: single, label: medical crew}
    - {id: crew2, role: crew, model: ../subjects/seated.yaml, mount: single, label: rescue crew}
    - id: patient
      role: patient
      model: ../subjects/patient.yaml
      mount: lateral          # stretcher across the cabin, on both ends of one row
      ends: [head, feet]      # first point = the head end of the stretcher
      label: patient on stretcher
    - id: equipment
      role: equipment
      model: ../subjects/equipment.yaml
      mount: longitudinal     # fore-aft on two points of one side, consecutive rows
      label: medical equipment
  interchangeable:            # a layout is a set of crew placements, not an ordering
    - [crew1, crew2]
  rules:                      # the paper's five layout rules, as data
    - id: pilots_fixed
      type: fixed
      placements: {pilot1: 1L, pilot2: 1R}
      text: pilot and co-pilot seats are fixed at 1L and 1R and always occupied
    - id: one_subject_per_point
      type: exclusive
      points: all
      text: each structural location carries one seat, one stretcher end or one equipment support
    - id: equipment_at_patient_head
      type: adjacent
      subjects: [equipment]
      to: patient
      part: head
      text: one of the equipment's two points is adjacent to the patient's head
    - id: crew_at_equipment
      type: adjacent
      subjects: [crew1, crew2]
      to: equipment
      text: each crew seat is adjacent to one of the equipment's points
    - id: crew_together
      type: mutually_adjacent
      subjects: [crew1, crew2]
      text: the two crew sit adjacent to each other

# ---------------------------------------------------------------- the study
vehicle:
  model: demo                         # the documented demo helicopter ROM (docs/demo_helicopter.md)
  config: ../vehicle/demo_helicopter.yaml

plants:                               # the first plant is the nominal one: it normalises every result
  - id: nominal
    label: nominal
  - id: modified
    label: strut absorbers
    absorbers:                        # one tuned beater-mass absorber per gearbox strut, as feedback
      model: ../subjects/absorber.yaml  # elements; the vehicle model itself is not edited
      struts: all

conditions:
  - id: cruise
    label: maximum-load forward flight
    # paper Table 5: Nb/rev hub loads in % of the 6.5 t take-off weight; the
    # phases were unknown and set to 0 (relative to the vertical force)
    hub_loads:
      hub.fx: {percent_tow: 3.6, phase_deg: 0}
      hub.fy: {percent_tow: 1.4, phase_deg: 0}
      hub.fz: {percent_tow: 16.4, phase_deg: 0}

costs: ../costs.yaml                  # paper Table 6 plus user-defined matrices
baseline: first                       # normalising layout of the nominal plant (or L3, or placements)

robustness:                           # beyond the paper: the unknown phases sampled uniformly
  phase_samples: 256
  seed: 2020

groups: [pilot, crew, patient, equipment]   # objectives of the Pareto set and the weight sensitivity
