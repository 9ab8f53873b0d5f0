# The demo helicopter across its flight envelope: a family of ROMs over gross
# weight plus the rotor-speed range and the hub-load schedule against airspeed.
# Every number is invented for the demo (see docs/demo_helicopter.md, section
# "The demo helicopter as a family"); results are qualitative.
schema: hems_vibration/vehicle/demo_family/1
name: demo_helicopter_family
base: demo_helicopter.yaml        # the airframe, relative to this file; its tow_kg is the maximum gross weight

gross_weight:
  # Only the fuel changes the airframe model: the HEMS payload (crew, patient,
  # equipment) is coupled as subjects, not part of the ROM. Fuel burned comes
  # out of the three sub-floor tanks in proportion (one fuel system).
  fuel_items: [fuel fwd tank, fuel centre tank, fuel aft tank]
  # 6500 kg = take-off with full fuel (1300 kg); 5700 kg = 500 kg left after
  # about 1.5 h of HEMS flying (~550 kg/h), above the final reserve.
  grid_kg: [5700.0, 5900.0, 6100.0, 6300.0, 6500.0]
  # Modes are tracked from grid point to grid point by mass-weighted MAC on the
  # FE shapes. The modes that matter at Nb/rev (6-35 Hz) keep MAC > 0.9 per
  # 200 kg step; the floor modes at 40-50 Hz carry the fuel and veer past each
  # other as it burns (MAC down to ~0.43 per step), hence the low acceptance
  # limit. The interpolation error this leaves at and around Nb/rev is
  # measured against direct builds (docs/demo_helicopter.md).
  tracking_min_mac: 0.3            # margin below the measured 0.43: near-degenerate pairs rotate with the LAPACK build

rotor_speed:
  # +-3 % about the nominal 300 rpm: a governed rotor runs 97-103 % NR (raised
  # NR in hover/high altitude, reduced NR in cruise for noise). The airframe
  # does not depend on it; the hub-load frequency Nb x rpm / 60 does.
  range_percent: 3.0

airspeed:
  # Nb/rev hub-load amplitude as a fraction of the paper's Table 5 (% of the
  # gross weight) against true airspeed. Shape of a typical rotor vibration
  # curve: low in hover (near-axial flow), a transition peak where the rotor
  # wake passes through the disc (~18 m/s = 35 kt), a bucket near the
  # best-range speed (~46 m/s = 90 kt), rising towards VNE as advancing-tip
  # Mach number and retreating-blade stall grow. Table 5 (the project's
  # single-condition cruise loads) is the maximum: 1.0 at VNE.
  vne_m_s: 80.0                   # ~155 kt, medium twin
  schedule:                       # [airspeed m/s, fraction of Table 5], shape-preserving (PCHIP) in between
    - [0.0, 0.30]                 # hover (synthetic flight's hover amplitude)
    - [8.0, 0.45]
    - [18.0, 0.85]                # transition peak (synthetic flight's transition maximum)
    - [30.0, 0.60]
    - [46.0, 0.50]                # minimum near best-range speed
    - [62.0, 0.72]                # 120 kt HEMS cruise
    - [80.0, 1.00]                # VNE: Table 5
