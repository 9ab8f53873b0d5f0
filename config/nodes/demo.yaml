# ROS 2 parameters of the hems_vibration node graph (ros2 params-file format).
# The `/**` section configures every node (the graph fields); node sections add
# each node's own parameters. They are keyed `/**/<node>` so they apply in any
# namespace (`--ros-args -r __ns:=/heli1`); a bare `vehicle:` would match only
# the root namespace's /vehicle. Read by the node executables
#   vehicle_node --ros-args --params-file config/nodes/demo.yaml
# by `hems-vibration graph --config config/nodes/demo.yaml` (all nodes in one process)
# and by `hems-vibration replay BAG --config config/nodes/demo.yaml` (offline twin),
# so the live graph and the replay compute the same numbers.
/**:
  ros__parameters:
    models: demo                 # demo helicopter + demo cabin (8 candidate layouts); demo_modified: + strut absorbers
    layout_id: L1                # initial layout among the candidates
    source: strut_bag            # model | strut_bag | floor_bag
    bag_path: package://hems_vibration/bags/synthetic_flight_struts.mcap  # a relative path is relative to this file
    bag_topic: ""                # "" = /hems/strut_elongation (strut_bag) or /hems/floor_accel (floor_bag)
    sample_rate_hz: 1000.0       # model source only
    duration_s: 30.0             # model source only, s of data (0 = endless, realtime pacing)
    block_s: 1.0                 # 1 s blocks for fast replay (0.05 s for live real-time runs)
    nb_rev_hz: 25.0              # 5 blades x 300 rpm
    tow_kg: 6500.0
    rpm_variation: 0.0
    noise_fraction: 0.0
    seed: 0
    hub_window_s: 1.0            # strut -> hub-force phasor window
    advisor_window_s: 2.0        # advisor's hub-force estimate window
    rerank_threshold: 0.05       # re-rank when the estimate moves by > 5 %
    rank_period_s: 1.0           # advisor estimate instants: once per s of data (ranks at most that often)
    cost_id: equal               # equal | patient | two_crew | equipment (paper Table 6)
    vehicle_family: ""           # "" = the fixed vehicle of models; demo: the ROM follows the bag's flight condition
    schedule_period_s: 0.1       # scheduled vehicle: condition checked every 0.1 s of data (a fixed grid)
    schedule_tolerance: 0.005    # scheduled vehicle: re-interpolate when the weight moved > 0.005 x grid spacing (1 kg)
/**/vehicle:
  ros__parameters:
    pacing: fast                 # fast (flow-controlled, as fast as the graph consumes) | realtime
    rate_factor: 1.0
    max_in_flight: 4
    min_floor_subscribers: -1
    min_hub_subscribers: 1
    wait_for_recorder: false
    start_timeout_s: 60.0
    ack_timeout_s: 10.0          # fast: go on without the rater's acks after this (blocks counted as unacknowledged)
    exit_on_end: true
/**/rater:
  ros__parameters:
    stale_s: 5.0
    exit_on_end: true
/**/layout_advisor:
  ros__parameters:
    record_dir: ""               # e.g. out/ to log every topic to MCAP
    split_bytes: 0
    split_seconds: 0.0
    exit_on_end: true
