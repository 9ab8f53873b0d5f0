# Synthetic flight profile for `hems-vibration synth-flight` (SYNTHETIC data:
# illustrates the pipeline, not a flight test). Hub loads are the paper's
# Table 5 Nb/rev maximum (3.6 / 1.4 / 16.4 % TOW, phase 0) times `amplitude`;
# rotor speed = nominal (300 rpm) times `speed_ratio`; values ramp smoothly
# (cosine) from the segment's start to its end value. The strut bag also
# records the flight condition (rotor.speed, flight.airspeed, flight.gross_weight)
# for a scheduled replay (vehicle_family; docs/demo_helicopter.md, "Scheduled
# streaming"); `airspeed_m_s` is the airspeed each segment's loads stand for.
name: hover_transition_cruise
# gross weight over the flight (kg; default the model's take-off weight, 6500 kg:
# full fuel). 30 s burn ~5 kg, so it is one value; another weight takes the demo
# family's ROM at that weight (config/vehicle/demo_family.yaml, 5700-6500 kg).
gross_weight_kg: 6500.0
segments:
  - name: hover
    duration_s: 8.0
    amplitude: [0.30, 0.30]       # hover: rotor in near-axial flow, low Nb/rev loads
    speed_ratio: [1.015, 1.015]   # 101.5 % NR: raised rotor speed for power margin at low speed
    airspeed_m_s: [0.0, 0.0]
    description: in-ground/out-of-ground hover before departure
  - name: transition
    duration_s: 8.0
    amplitude: [0.30, 0.85]       # translational lift / wake passing over the tail: the vibration peak
    speed_ratio: [1.015, 1.0]
    airspeed_m_s: [0.0, 20.0]     # through 15-40 kt
    description: acceleration through 15-40 kt
  - name: cruise
    duration_s: 14.0
    amplitude: [0.55, 1.00]       # accelerating to high-speed cruise, where Table 5's maxima apply
    speed_ratio: [1.0, 0.985]     # 98.5 % NR in cruise (noise/efficiency schedule)
    airspeed_m_s: [20.0, 72.0]    # to ~140 kt
    description: acceleration to and cruise at ~140 kt
speed_wander:                     # governor hunting on top of the schedule
  amplitude: 0.003                # +-0.3 %: with the segments, the rotor speed stays within +-2 %
  period_s: 7.0
two_nb: true                      # 2Nb/rev loads at a quarter of the Nb/rev amplitudes (assumption)
noise:
  elongation_m: 1.0e-6            # 1 um rms: strain-gauge/LVDT strut sensor, ~0.5 % of the Nb/rev signal
  accel_m_s2: 0.02                # 0.002 g rms: piezo accelerometer + conditioning
seed: 2020
