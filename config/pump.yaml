# Default parameters of pump_node, generated from the table in igp_sim/parameters.py by
#   python -c "from igp_sim.nodes.pump_node import params_file; print(params_file(), end='')"
# (test/test_ros_params.py checks that this file equals the table). Use:
#   ros2 run igp_sim pump_node --ros-args --params-file config/pump.yaml
/**:
  ros__parameters:
    # gear module m; valid [0.0001, 0.05] m
    module: 0.003
    # reference pressure angle alpha; valid [0.174533, 0.610865] rad
    pressure_angle: 0.3490658503988659
    # teeth z1 of the external pinion (driver); valid [6, 200]
    teeth_pinion: 13
    # teeth z2 of the internal ring gear; valid [8, 400]
    teeth_ring: 19
    # profile shift coefficient x1 of the pinion; valid [-1, 2]
    shift_pinion: 0.432
    # profile shift coefficient x2 of the ring; valid [-1, 2]
    shift_ring: 0.504
    # addendum coefficient ha*; valid [0.5, 1.5]
    addendum_coeff: 1.0
    # tip clearance coefficient c*; valid [0, 0.6]
    clearance_coeff: 0.25
    # rack cutter tip fillet radius rho_f / m; valid [0, 0.5]
    tool_fillet_coeff: 0.25
    # tip radii: paper (shortened by dy m) or iso; valid one of 'paper', 'iso'
    tip_convention: 'paper'
    # face width B; valid (0, 1] m
    face_width: 0.02
    # normal backlash hj (pinion thinned by hj/cos(alpha)); valid [0, 0.001] m
    backlash: 6.0e-05
    # outlet relief groove edge, x >= edge; negative = no groove; valid [-1, 0.2] m
    groove_outlet_edge: 0.00471238898038469
    # inlet relief groove edge, x <= -edge; negative = no groove; valid [-1, 0.2] m
    groove_inlet_edge: 0.00471238898038469
    # number of grooved side plates; valid one of 1, 2
    groove_sides: 1
    # lumped clearance leakage area of each cell to the outlet; valid [0, 0.0001] m^2
    leak_area_outlet: 0.0
    # lumped clearance leakage area of each cell to the inlet; valid [0, 0.0001] m^2
    leak_area_inlet: 0.0
    # oil bulk modulus beta; valid [1e+06, 1e+11] Pa
    bulk_modulus: 1500000000.0
    # oil density rho; valid [100, 3000] kg/m^3
    density: 870.0
    # orifice discharge coefficient Cd; valid (0, 1]
    discharge_coeff: 0.62
    # laminar/turbulent transition pressure dp_t; valid [0.001, 1e+06] Pa
    transition_pressure: 1000.0
    # free air volume fraction at p_atm (0 = constant beta); valid [0, 0.5]
    air_fraction: 0.005
    # polytropic index n of the free air; valid [1, 1.4]
    polytropic_index: 1.0
    # inlet port pressure (gauge); valid [-90000, 1e+08] Pa
    inlet_pressure: 0.0
    # outlet port pressure (gauge); valid [-90000, 1e+08] Pa
    outlet_pressure: 10000000.0
    # drive shaft speed (REP 103, positive = pumping); valid [-1100, 1100] rad/s
    speed: 157.08
    # outlet circuit: fixed (the outlet pressure is an input) or orifice (an outlet volume drained by a load orifice and a relief valve; the outlet pressure is a state); valid one of 'fixed', 'orifice'
    circuit: 'fixed'
    # oil volume of the outlet circuit (orifice circuit); valid [1e-08, 1] m^3
    outlet_volume: 0.0001
    # flow area of the load orifice from the outlet to tank (orifice circuit; 0 = closed); valid [0, 0.01] m^2
    load_area: 4.14e-06
    # cracking pressure of the relief valve (gauge, orifice circuit); valid [0, 1e+08] Pa
    relief_pressure: 15000000.0
    # relief valve flow per Pa above its cracking pressure (orifice circuit); valid (0, 1e-06] m^3/(s Pa)
    relief_gradient: 4.0e-10
    # sampling rate of the simulated pressure transducer; valid [100, 1e+06] Hz
    sample_rate: 20000.0
    # messages per second on pressure and volume; valid [1, 10000] Hz
    publish_rate: 100.0
    # accept negative speed (pump turned backwards); valid true or false
    allow_reverse: false
    # hardware_id of the /diagnostics status (e.g. the rig or transducer); valid any text
    hardware_id: 'igp_sim'
    # in steady state, sleep, compute and publish in one compiled loop with no Python per message (false: every message from Python; the same samples); valid true or false
    compiled_loop: true
    # publish delivery (t, angle, flow, torque, outlet_pressure on the sample grid of pressure); false saves its messages; valid true or false
    publish_delivery: true
    # bench instrument: each restart of the stream (~/reset, re-activation, a clock jumping back) adds 1 to sensor_seed, so no run repeats the noise of another (false: every run repeats it bit for bit); valid true or false
    reseed_on_reset: false
    # natural frequency of the transducer second-order response (0 = ideal); valid [0, 1e+06] Hz
    sensor_bandwidth: 0.0
    # damping ratio of the transducer second-order response; valid (0, 10]
    sensor_damping: 0.7071067811865475
    # white noise of the reading, rms; valid [0, 1e+09] Pa
    sensor_noise: 0.0
    # seed of the transducer noise and the random faults; valid [0, 2.14748e+09]
    sensor_seed: 0
    # transducer resolution, Pa per count (0 = none); valid [0, 1e+08] Pa
    sensor_resolution: 0.0
    # transducer range minimum (gauge); readings saturate; valid [-1e+12, 1e+12] Pa
    sensor_range_min: -1000000000000.0
    # transducer range maximum (gauge); readings saturate; valid [-1e+12, 1e+12] Pa
    sensor_range_max: 1000000000000.0
    # transducer zero offset; valid [-1e+09, 1e+09] Pa
    sensor_offset: 0.0
    # transducer gain (sensitivity error); valid [-100, 100]
    sensor_gain: 1.0
    # p1 only: natural frequency of the transducer second-order response (0 = ideal) (nan: sensor_bandwidth applies); valid [0, 1e+06] or nan (as sensor_bandwidth) Hz
    sensor_p1_bandwidth: .nan
    # p1 only: damping ratio of the transducer second-order response (nan: sensor_damping applies); valid (0, 10] or nan (as sensor_damping)
    sensor_p1_damping: .nan
    # p1 only: white noise of the reading, rms (nan: sensor_noise applies); valid [0, 1e+09] or nan (as sensor_noise) Pa
    sensor_p1_noise: .nan
    # p1 only: transducer resolution, Pa per count (0 = none) (nan: sensor_resolution applies); valid [0, 1e+08] or nan (as sensor_resolution) Pa
    sensor_p1_resolution: .nan
    # p1 only: transducer range minimum (gauge); readings saturate (nan: sensor_range_min applies); valid [-1e+12, 1e+12] or nan (as sensor_range_min) Pa
    sensor_p1_range_min: .nan
    # p1 only: transducer range maximum (gauge); readings saturate (nan: sensor_range_max applies); valid [-1e+12, 1e+12] or nan (as sensor_range_max) Pa
    sensor_p1_range_max: .nan
    # p1 only: transducer zero offset (nan: sensor_offset applies); valid [-1e+09, 1e+09] or nan (as sensor_offset) Pa
    sensor_p1_offset: .nan
    # p1 only: transducer gain (sensitivity error) (nan: sensor_gain applies); valid [-100, 100] or nan (as sensor_gain)
    sensor_p1_gain: .nan
    # p2 only: natural frequency of the transducer second-order response (0 = ideal) (nan: sensor_bandwidth applies); valid [0, 1e+06] or nan (as sensor_bandwidth) Hz
    sensor_p2_bandwidth: .nan
    # p2 only: damping ratio of the transducer second-order response (nan: sensor_damping applies); valid (0, 10] or nan (as sensor_damping)
    sensor_p2_damping: .nan
    # p2 only: white noise of the reading, rms (nan: sensor_noise applies); valid [0, 1e+09] or nan (as sensor_noise) Pa
    sensor_p2_noise: .nan
    # p2 only: transducer resolution, Pa per count (0 = none) (nan: sensor_resolution applies); valid [0, 1e+08] or nan (as sensor_resolution) Pa
    sensor_p2_resolution: .nan
    # p2 only: transducer range minimum (gauge); readings saturate (nan: sensor_range_min applies); valid [-1e+12, 1e+12] or nan (as sensor_range_min) Pa
    sensor_p2_range_min: .nan
    # p2 only: transducer range maximum (gauge); readings saturate (nan: sensor_range_max applies); valid [-1e+12, 1e+12] or nan (as sensor_range_max) Pa
    sensor_p2_range_max: .nan
    # p2 only: transducer zero offset (nan: sensor_offset applies); valid [-1e+09, 1e+09] or nan (as sensor_offset) Pa
    sensor_p2_offset: .nan
    # p2 only: transducer gain (sensitivity error) (nan: sensor_gain applies); valid [-100, 100] or nan (as sensor_gain)
    sensor_p2_gain: .nan
    # also publish pressure_true, the ideal p1/p2 on the same sample grid; valid true or false
    publish_true_pressure: false
    # sensor faults, a YAML list of {name, channel, kind, start, duration, value, ...} (see --help and docs/pump_node.md); valid any text
    faults: '[]'
