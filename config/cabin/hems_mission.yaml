# A HEMS mission on the demo helicopter: the demo cabin's layouts ranked on the
# exposure over a whole scene call, beside the ranking in each of its conditions.
# Read by `hems-vibration rank --config config/cabin/hems_mission.yaml`
# (docs/layouts.md, section "Missions"). Every number is invented for the demo;
# results are qualitative.
cabin: demo_cabin.yaml                # the demo cabin's section: points, subjects, the paper's five rules

vehicle:
  model: demo
  config: ../vehicle/demo_helicopter.yaml
  family: ../vehicle/demo_family.yaml # the demo helicopter over weight, rotor speed and airspeed

plants:                               # as in demo_cabin.yaml; the absorbers stay tuned to 25 Hz
  - id: nominal                       # (a passive device is tuned once), so off 300 rpm they are detuned
    label: nominal
  - id: modified
    label: strut absorbers
    absorbers:
      model: ../subjects/absorber.yaml
      struts: all

costs: ../costs.yaml
baseline: first

robustness:
  phase_samples: 256                  # per condition; the mission pairs the s-th set of every condition
  seed: 2020

groups: [pilot, crew, patient, equipment]

missions:
  - id: hems
    label: HEMS scene call
    # A day of four such missions for the two pilots and the two crew; the
    # patient flies one mission (no daily exposure), the equipment is not a person.
    shift: {missions: 4, roles: [pilot, crew]}
    # Each segment's gross weight is its mean: full fuel (6500 kg) at start-up, about
    # 9 kg/min burned in flight and 2.5 kg/min at ground idle. Start-up and shut-down
    # are the rotor turning at 100 % NR on the ground at flat pitch (see docs/layouts.md:
    # the run-up and run-down through low rotor speed are not modelled).
    segments:
      - {id: startup, on_ground: true, hub_load_fraction: 0.15, rotor_speed_rpm: 300, gross_weight_kg: 6496,
         duration: 3m}
      - {id: hover_lift, airspeed_m_s: 0, rotor_speed_rpm: 300, gross_weight_kg: 6487, duration: 1m}
      - {id: transition, airspeed_m_s: 18, rotor_speed_rpm: 300, gross_weight_kg: 6478, duration: 1m}
      - {id: cruise, airspeed_m_s: 62, rotor_speed_rpm: 294, gross_weight_kg: 6380, duration: 20m}  # 120 kt, 98 % NR
      - {id: approach, airspeed_m_s: 30, rotor_speed_rpm: 300, gross_weight_kg: 6274, duration: 3m}
      - {id: hover_land, airspeed_m_s: 0, rotor_speed_rpm: 300, gross_weight_kg: 6255, duration: 1m}
      - {id: shutdown, on_ground: true, hub_load_fraction: 0.15, rotor_speed_rpm: 300, gross_weight_kg: 6248,
         duration: 2m}
