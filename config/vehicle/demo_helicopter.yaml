# Demo helicopter: a generic 6.5 t, 5-blade HEMS helicopter (stand-in for the
# paper's proprietary NASTRAN/CAMRAD model). EVERY number below is invented for
# the demo; the comment next to it says why it is plausible. Results obtained
# with this model are qualitative. See docs/demo_helicopter.md.
#
# Frame: REP 103 body axes, x forward, y left, z up; origin on the main-rotor
# shaft axis at cabin-floor level. SI units (m, kg, N, Pa, s).
schema: hems_vibration/vehicle/demo_helicopter/1
name: demo_helicopter

flight_condition:                 # the condition the ROM stands for (metadata only)
  name: cruise
  airspeed_kt: 120                # typical HEMS cruise of a medium twin (AW139 class: 140-150 kt max cruise)
  altitude_m: 500                 # low-level HEMS transit
  rotor_speed_rpm: 300            # = rotor.speed_rpm

mass_budget:
  tow_kg: 6500.0                  # paper Sec. 3.1: "generic, medium weight (6.5 ton)"
  gravity_m_s2: 9.80665           # standard gravity: hub loads are given in % of TOW (weight)
  # HEMS payload NOT in the airframe model: it is coupled as subjects (docs/dynamics.md).
  # airframe mass = tow_kg - sum(payload) so that the loaded helicopter weighs 6.5 t.
  payload:
    - {item: pilot1 body, kg: 60.67}      # Wan-Schimmels m1+m2+m3+m4 = 36+5.5+15+4.17 (paper Table 2)
    - {item: pilot1 seat, kg: 13.57}      # seat mass m_s (paper Table 2)
    - {item: pilot2 body, kg: 60.67}
    - {item: pilot2 seat, kg: 13.57}
    - {item: crew1 body, kg: 60.67}       # crew use the same seated model as the pilots
    - {item: crew1 seat, kg: 13.57}
    - {item: crew2 body, kg: 60.67}
    - {item: crew2 seat, kg: 13.57}
    - {item: patient body, kg: 56.80}     # head 5.5 + upper body 36 + lower body 15.3 (paper Table 3)
    - {item: stretcher, kg: 14.34}        # litter mass (paper Table 3)
    - {item: medical equipment, kg: 150.0}  # paper Table 4
  # Centre of gravity of the airframe model alone (no payload), m. It is a
  # stated design value that the mass distribution below reproduces (checked
  # by test_vehicle_demo.py): 14 cm aft of the rotor shaft (with the pilots'
  # ~150 kg ahead the loaded CG is ~8 cm aft, inside the usual +-0.2 m CG
  # envelope of a medium helicopter) and ~0.9 m above the floor, as expected
  # when the heavy dynamic components (rotor, MGB, engines) sit on the roof and
  # the fuel under the floor.
  expected_airframe_cg_m: [-0.14, 0.00, 0.91]
  cg_tolerance_m: 0.02

rotor:
  n_blades: 5                     # paper: 5-blade articulated main rotor
  speed_rpm: 300.0                # 5 x 300 rpm / 60 = 25 Hz = Nb/rev of the paper
  hub_m: [0.0, 0.0, 2.85]         # hub 1.4 m above the roof (mast + MGB height of a medium helicopter)
  # Main rotor (5 blades ~70 kg each + hub, swashplate, mast ~300 kg): a
  # 13-14 m rotor of a 6.5 t helicopter weighs ~600-700 kg.
  mass_kg: 650.0
  # Articulated blades pass no rigid pitch/roll inertia to the hub (flap
  # hinges); only the hub's own inertia is lumped. The rotor polar inertia is
  # governed-speed rotation relative to the airframe and is left out too.
  inertia_kgm2: [60.0, 60.0, 110.0]

materials:
  aluminium:                      # 2024/7075 airframe alloys
    E_pa: 71.0e+9
    G_pa: 26.9e+9

# Beam sections. Semi-monocoque structure is idealised as beams carrying the
# skin, stringers and frames they stand for ("equivalent" sections). The
# stiffnesses were scaled as groups (floor, roof, side frames) so the first
# fuselage/tail-boom bending modes fall at 6-8 Hz and no mode lies within
# +-7 % of Nb/rev (frequency placement); see docs/demo_helicopter.md. mass_per_m
# is structure plus smeared fasteners, sealant, paint, wiring runs.
# I_v: bending in the plane that contains the member's orientation vector
# (vertical plane for floor/roof members), I_h: the other bending plane, J: torsion.
sections:
  floor_rail:                     # outer floor keels with seat tracks, 0.22 m deep sub-floor box
    {material: aluminium, A_m2: 3.0e-3, I_v_m4: 1.6e-4, I_h_m4: 1.0e-4, J_m4: 5.0e-5, mass_per_m_kg: 26.0}
  floor_keel:                     # centre keel between the under-floor tank bays
    {material: aluminium, A_m2: 2.5e-3, I_v_m4: 1.0e-4, I_h_m4: 5.0e-5, J_m4: 3.0e-5, mass_per_m_kg: 22.0}
  floor_beam:                     # transverse floor beam with floor-panel share
    {material: aluminium, A_m2: 1.2e-3, I_v_m4: 1.6e-5, I_h_m4: 2.6e-5, J_m4: 8.0e-6, mass_per_m_kg: 8.0}
  floor_main_frame:               # floor part of the two main (MGB) frames
    {material: aluminium, A_m2: 2.0e-3, I_v_m4: 4.0e-5, I_h_m4: 5.0e-5, J_m4: 1.6e-5, mass_per_m_kg: 12.0}
  roof_rail:                      # upper longerons / roof edge members
    {material: aluminium, A_m2: 2.0e-3, I_v_m4: 2.0e-5, I_h_m4: 4.2e-5, J_m4: 1.4e-5, mass_per_m_kg: 13.0}
  deck_beam:                      # MGB/engine deck longitudinal beams (heavy machined beams)
    {material: aluminium, A_m2: 3.0e-3, I_v_m4: 5.0e-5, I_h_m4: 5.0e-5, J_m4: 3.4e-5, mass_per_m_kg: 20.0}
  roof_beam:                      # light roof frames
    {material: aluminium, A_m2: 1.2e-3, I_v_m4: 1.0e-5, I_h_m4: 1.7e-5, J_m4: 5.0e-6, mass_per_m_kg: 6.0}
  roof_main_frame:                # the two main frames carrying the MGB strut fittings
    {material: aluminium, A_m2: 3.0e-3, I_v_m4: 6.8e-5, I_h_m4: 5.0e-5, J_m4: 3.4e-5, mass_per_m_kg: 14.0}
  frame_post:                     # side-frame posts (door/window frames): portal frames
    {material: aluminium, A_m2: 1.5e-3, I_v_m4: 1.4e-5, I_h_m4: 2.7e-5, J_m4: 9.0e-6, mass_per_m_kg: 10.0}
  main_frame_post:                # side posts of the main frames
    {material: aluminium, A_m2: 2.5e-3, I_v_m4: 2.7e-5, I_h_m4: 5.4e-5, J_m4: 1.8e-5, mass_per_m_kg: 12.0}
  skin_diagonal:                  # shear-panel skin as an equivalent diagonal rod (no bending)
    {material: aluminium, A_m2: 4.0e-4, I_v_m4: 1.0e-8, I_h_m4: 1.0e-8, J_m4: 1.0e-8, mass_per_m_kg: 4.0}
  nose_frame:                     # nose and windshield frame members
    {material: aluminium, A_m2: 1.5e-3, I_v_m4: 8.0e-6, I_h_m4: 8.0e-6, J_m4: 5.0e-6, mass_per_m_kg: 10.0}
  tail_cone:                      # tapered aft fuselage, 4 corner longerons + skin
    {material: aluminium, A_m2: 2.0e-3, I_v_m4: 3.0e-5, I_h_m4: 3.0e-5, J_m4: 3.0e-5, mass_per_m_kg: 15.0}
  tail_boom:                      # ~0.55 m tube, skin + longerons (equivalent), drive shaft in the mass
    {material: aluminium, A_m2: 4.0e-3, I_v_m4: 3.0e-4, I_h_m4: 3.0e-4, J_m4: 6.0e-4, mass_per_m_kg: 16.0}
  fin:                            # vertical fin spar box, stiff chordwise
    {material: aluminium, A_m2: 2.0e-3, I_v_m4: 1.0e-4, I_h_m4: 3.0e-5, J_m4: 2.0e-5, mass_per_m_kg: 20.0}

geometry:
  # Longitudinal stations. Rows: 1 (pilots) at 2.125, cabin rows 2..5 at
  # 1.125 .. -1.125 with a 0.75 m pitch (paper Fig. 9 grid; docs/demo_helicopter.md);
  # main frames at +-0.75 carry the MGB struts; the rotor shaft is at x = 0.
  stations_x_m:
    S0: 3.40     # nose tip (avionics bay)
    S1: 2.80     # pedals / nose gear frame
    S2: 2.125    # row 1: pilot seats
    S3: 1.625    # cockpit/cabin frame (1.0 m from pilots to row 2: consoles, seat backs)
    S4: 1.125    # row 2
    S5: 0.75     # forward main frame (MGB front struts)
    S6: 0.375    # row 3
    S7: 0.0      # rotor shaft, anti-torque plate
    S8: -0.375   # row 4
    S9: -0.75    # aft main frame (MGB rear struts)
    S10: -1.125  # row 5
    S11: -1.70   # aft cabin bulkhead
    S12: -2.40   # aft fuselage / tail-cone root
  floor:
    z_m: 0.0
    lines:
      L: {y_m: 0.90, section: floor_rail, stations: [S1, S2, S3, S4, S5, S6, S7, S8, S9, S10, S11, S12]}   # 1.8 m L-R
      C: {y_m: 0.00, section: floor_keel, stations: [S0, S1, S2, S3, S4, S5, S6, S7, S8, S9, S10, S11, S12]}
      R: {y_m: -0.90, section: floor_rail, stations: [S1, S2, S3, S4, S5, S6, S7, S8, S9, S10, S11, S12]}
    transverse_sections: {default: floor_beam, S5: floor_main_frame, S9: floor_main_frame}
  roof:
    z_m: 1.45                     # cabin height ~1.4 m (medium twin cabins: 1.3-1.45 m)
    lines:
      L: {y_m: 0.90, section: roof_rail, stations: [S2, S3, S4, S5, S6, S7, S8, S9, S10, S11, S12]}
      DL: {y_m: 0.50, section: deck_beam, stations: [S5, S7, S9, S10, S11]}   # MGB + engine deck beams 1.0 m apart
      C: {y_m: 0.00, stations: [S7]}                                          # anti-torque plate fitting
      DR: {y_m: -0.50, section: deck_beam, stations: [S5, S7, S9, S10, S11]}
      R: {y_m: -0.90, section: roof_rail, stations: [S2, S3, S4, S5, S6, S7, S8, S9, S10, S11, S12]}
    transverse_sections: {default: roof_beam, S5: roof_main_frame, S9: roof_main_frame}
  # Tail boom: 0.8 m elements from the boom root 0.7 m aft of the tail-cone
  # root to x = -8.70 (overall length ~12.8 m nose to tail-rotor hub, as for a
  # 13-14 m-rotor medium twin), rising 2.5 cm/m so the tail rotor clears the
  # ground; fin swept back 0.7 m over 1.45 m height.
  nodes:
    B0: {xyz_m: [-3.10, 0.0, 0.85], group: tail}   # tail-boom root
    B1: {xyz_m: [-3.90, 0.0, 0.87], group: tail}
    B2: {xyz_m: [-4.70, 0.0, 0.89], group: tail}
    B3: {xyz_m: [-5.50, 0.0, 0.91], group: tail}
    B4: {xyz_m: [-6.30, 0.0, 0.93], group: tail}
    B5: {xyz_m: [-7.10, 0.0, 0.95], group: tail}
    B6: {xyz_m: [-7.90, 0.0, 0.97], group: tail}   # horizontal stabiliser
    B7: {xyz_m: [-8.70, 0.0, 0.99], group: tail}   # intermediate gearbox, fin root
    FN1: {xyz_m: [-9.05, 0.0, 1.70], group: tail}   # mid fin
    FN2: {xyz_m: [-9.40, 0.0, 2.45], group: tail}        # tail-rotor gearbox (TR hub ~2.5 m up)
  posts:                          # [station, side, section]: side-frame posts floor -> roof
    - [S2, L, frame_post]         # windshield/cockpit-door frame
    - [S2, R, frame_post]
    - [S3, L, frame_post]         # cockpit door aft frame
    - [S3, R, frame_post]
    - [S5, L, main_frame_post]    # sliding-door forward edge = forward main frame
    - [S5, R, main_frame_post]
    - [S9, L, main_frame_post]    # door aft edge = aft main frame
    - [S9, R, main_frame_post]
    - [S11, L, frame_post]
    - [S11, R, frame_post]
    - [S12, L, frame_post]
    - [S12, R, frame_post]
  members:                        # [node_a, node_b, section(, orientation)]
    # nose: windshield pillars and nose frame
    - [F_S1_L, R_S2_L, nose_frame]
    - [F_S1_R, R_S2_R, nose_frame]
    - [F_S0_C, F_S1_L, nose_frame]
    - [F_S0_C, F_S1_R, nose_frame]
    # side-wall shear panels where there are no doors or windows (X bracing)
    - [F_S2_L, R_S3_L, skin_diagonal]
    - [F_S3_L, R_S2_L, skin_diagonal]
    - [F_S2_R, R_S3_R, skin_diagonal]
    - [F_S3_R, R_S2_R, skin_diagonal]
    - [F_S9_L, R_S11_L, skin_diagonal]
    - [F_S11_L, R_S9_L, skin_diagonal]
    - [F_S9_R, R_S11_R, skin_diagonal]
    - [F_S11_R, R_S9_R, skin_diagonal]
    - [F_S11_L, R_S12_L, skin_diagonal]
    - [F_S12_L, R_S11_L, skin_diagonal]
    - [F_S11_R, R_S12_R, skin_diagonal]
    - [F_S12_R, R_S11_R, skin_diagonal]
    # aft cabin bulkhead and tail-cone frame as shear webs
    - [F_S11_L, R_S11_R, skin_diagonal]
    - [F_S11_R, R_S11_L, skin_diagonal]
    - [F_S12_L, R_S12_R, skin_diagonal]
    - [F_S12_R, R_S12_L, skin_diagonal]
    # tail cone: five longerons converging on the boom root
    - [F_S12_L, B0, tail_cone]
    - [F_S12_C, B0, tail_cone]
    - [F_S12_R, B0, tail_cone]
    - [R_S12_L, B0, tail_cone]
    - [R_S12_R, B0, tail_cone]
    # tail boom and fin
    - [B0, B1, tail_boom]
    - [B1, B2, tail_boom]
    - [B2, B3, tail_boom]
    - [B3, B4, tail_boom]
    - [B4, B5, tail_boom]
    - [B5, B6, tail_boom]
    - [B6, B7, tail_boom]
    - [B7, FN1, fin, [1.0, 0.0, 0.0]]
    - [FN1, FN2, fin, [1.0, 0.0, 0.0]]

gearbox:
  # Main gearbox of a ~1.5 MW twin: ~450-500 kg; CG 0.5 m above the deck.
  cg_m: [0.0, 0.0, 1.95]
  mass_kg: 480.0
  inertia_kgm2: [35.0, 45.0, 30.0]   # ~0.9 x 0.8 x 0.8 m housing
  struts:
    # Four inclined struts from the main-frame deck fittings to the upper MGB
    # housing (a common medium-helicopter arrangement). Effective axial
    # stiffness includes the strut (Ti tube ~50 mm, 0.78 m: EA/L ~ 6e7 N/m) in
    # series with the housing lug and the roof-fitting compliance. With the
    # deck flexibility this puts the pylon roll/pitch/bounce modes at 20, 22
    # and 31 Hz, clear of Nb/rev = 25 Hz.
    strut1: {af_node: R_S5_DL, gbx_end_m: [0.30, 0.28, 2.05], stiffness_n_per_m: 2.1e+7, mass_kg: 3.0}  # front left
    strut2: {af_node: R_S5_DR, gbx_end_m: [0.30, -0.28, 2.05], stiffness_n_per_m: 2.1e+7, mass_kg: 3.0} # front right
    strut3: {af_node: R_S9_DL, gbx_end_m: [-0.30, 0.28, 2.05], stiffness_n_per_m: 2.1e+7, mass_kg: 3.0} # rear left
    strut4: {af_node: R_S9_DR, gbx_end_m: [-0.30, -0.28, 2.05], stiffness_n_per_m: 2.1e+7, mass_kg: 3.0} # rear right
  anti_torque_plate:
    # Membrane under the MGB: stiff in plane (fore-aft, lateral, yaw: it takes
    # the rotor torque reaction), flexible out of plane so vertical load and
    # pitch/roll moments go through the struts. Without it the four struts
    # leave two mechanisms.
    af_node: R_S7_C
    stiffness: [6.0e+7, 6.0e+7, 2.0e+5, 2.0e+4, 2.0e+4, 1.5e+7]   # [kx, ky, kz N/m, krx, kry, krz N m/rad]

masses:
  # Lumped items of the empty HEMS-equipped helicopter plus mission fuel.
  # kg: item mass; cg_m: its centre of gravity; nodes: the structural nodes that
  # carry it (mass shared equally, each share rigidly attached at cg_m).
  # ~1300 kg mission fuel (AW139-class capacity ~1250-1600 kg) in sub-floor bladders
  - {name: fuel fwd tank, kg: 400.0, cg_m: [0.94, 0.0, -0.30], nodes: [F_S4_L, F_S4_C, F_S4_R, F_S5_L, F_S5_C, F_S5_R]}
  # centre tank under the shaft: the CG moves little as fuel burns
  - {name: fuel centre tank, kg: 500.0, cg_m: [0.19, 0.0, -0.30], nodes: [F_S6_L, F_S6_C, F_S6_R, F_S7_L, F_S7_C, F_S7_R]}
  # aft tank bay ahead of the main-gear sponsons
  - {name: fuel aft tank, kg: 400.0, cg_m: [-0.56, 0.0, -0.30], nodes: [F_S8_L, F_S8_C, F_S8_R, F_S9_L, F_S9_C, F_S9_R]}
  # 1.1-1.3 MW turboshaft ~180 kg dry + accessories, mounts, exhaust
  - {name: engine left, kg: 210.0, cg_m: [-1.25, 0.45, 1.85], nodes: [R_S10_DL, R_S11_DL], inertia_kgm2: [8.0, 25.0, 25.0]}
  # twin-engine (HEMS is operated under performance class 1)
  - {name: engine right, kg: 210.0, cg_m: [-1.25, -0.45, 1.85], nodes: [R_S10_DR, R_S11_DR], inertia_kgm2: [8.0, 25.0, 25.0]}
  # radar, autopilot computers, radios of an IFR-certified twin
  - {name: nose avionics bay, kg: 200.0, cg_m: [3.00, 0.0, 0.45], nodes: [F_S0_C, F_S1_L, F_S1_C, F_S1_R]}
  # glass cockpit displays, panel structure, pedals, collective/cyclic
  - {name: instrument panel and consoles, kg: 120.0, cg_m: [2.55, 0.0, 0.75], nodes: [F_S1_L, F_S1_R, R_S2_L, R_S2_R]}
  # 2 cockpit doors, 2 sliding cabin doors, windshield, windows
  - {name: doors and transparencies, kg: 150.0, cg_m: [0.70, 0.0, 0.85], nodes: [R_S2_L, R_S2_R, R_S3_L, R_S3_R, R_S5_L, R_S5_R, R_S9_L, R_S9_R]}
  # retractable main gear leg + wheel + actuator in the sponson
  - {name: main landing gear left, kg: 90.0, cg_m: [-1.30, 1.15, -0.15], nodes: [F_S10_L, F_S11_L]}
  # mirror of the left leg
  - {name: main landing gear right, kg: 90.0, cg_m: [-1.30, -1.15, -0.15], nodes: [F_S10_R, F_S11_R]}
  # steerable nose leg
  - {name: nose landing gear, kg: 55.0, cg_m: [2.60, 0.0, -0.35], nodes: [F_S1_C]}
  # 4-blade tail rotor ~35 kg + TGB ~45 kg at the fin tip, offset to the left
  - {name: tail rotor and gearbox, kg: 80.0, cg_m: [-9.45, 0.30, 2.45], nodes: [FN2]}
  # 42-degree gearbox at the fin root
  - {name: intermediate gearbox, kg: 25.0, cg_m: [-8.80, 0.0, 1.05], nodes: [B7]}
  # ~2.5 m span stabiliser with end plates
  - {name: horizontal stabiliser, kg: 35.0, cg_m: [-7.90, 0.0, 0.97], nodes: [B6], inertia_kgm2: [12.0, 1.0, 12.0]}
  # two hydraulic systems, air conditioning pack, roof wiring
  - {name: "roof systems (hydraulics, ECS)", kg: 250.0, cg_m: [1.30, 0.0, 1.60], nodes: [R_S3_L, R_S3_R, R_S4_L, R_S4_R]}
  # medical floor rails, oxygen system, suction, medical power outlets
  - {name: HEMS fixed interior, kg: 160.0, cg_m: [0.00, 0.0, 0.40], nodes: [F_S4_C, F_S6_C, F_S8_C, F_S10_C]}
  # trim panels, blankets, lighting
  - {name: furnishing and soundproofing, kg: 135.0, cg_m: [0.40, 0.0, 0.80], nodes: [R_S4_L, R_S4_R, R_S8_L, R_S8_R, F_S4_L, F_S4_R, F_S8_L, F_S8_R]}
  # main and standby batteries, power distribution in the nose
  - {name: batteries and electrical, kg: 120.0, cg_m: [2.90, 0.0, 0.35], nodes: [F_S0_C, F_S1_C]}
  # external hoist on the right side above the door
  - {name: rescue hoist, kg: 50.0, cg_m: [1.30, -1.05, 1.55], nodes: [R_S4_R]}
  # engine and gearbox oil, hydraulic fluid, unusable fuel
  - {name: "oil, fluids, unusable fuel", kg: 37.5, cg_m: [-0.30, 0.0, 0.90], nodes: [R_S9_DL, R_S9_DR, R_S7_DL, R_S7_DR]}

attachment_points:                # paper Fig. 9: pilots 1L/1R, cabin rows 2..5, L = +y (left)
  1L: {node: F_S2_L, row: 1, side: L}
  1R: {node: F_S2_R, row: 1, side: R}
  2L: {node: F_S4_L, row: 2, side: L}
  2R: {node: F_S4_R, row: 2, side: R}
  3L: {node: F_S6_L, row: 3, side: L}
  3R: {node: F_S6_R, row: 3, side: R}
  4L: {node: F_S8_L, row: 4, side: L}
  4R: {node: F_S8_R, row: 4, side: R}
  5L: {node: F_S10_L, row: 5, side: L}
  5R: {node: F_S10_R, row: 5, side: R}

cg_point:
  master: F_S7_C                  # the cg sensor/force point rides rigidly on the floor keel under the shaft

rom:
  max_frequency_hz: 50.0          # paper: elastic modes up to 50 Hz = 2 Nb/rev
  modal_damping_ratio: 0.015      # paper: 1.5 % structural damping on the airframe
  residual_vectors: true          # static shapes of every force input (RESVEC)
  station_keeping_hz: 0.05        # weak symmetric springs on the 6 rigid modes: stable, reciprocal; nil at 25 Hz
  rigid_body_damping_per_s:       # |derivative| per unit mass/inertia, medium helicopter in cruise
    surge: 0.03                   # Xu ~ -0.02 .. -0.04 1/s
    sway: 0.10                    # Yv ~ -0.1 1/s
    heave: 0.70                   # Zw ~ -0.6 .. -0.9 1/s in forward flight
    roll: 2.50                    # Lp ~ -2 .. -4 1/s (articulated rotor)
    pitch: 0.80                   # Mq ~ -0.6 .. -1 1/s
    yaw: 0.40                     # Nr ~ -0.3 .. -0.6 1/s
