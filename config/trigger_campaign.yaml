# A fault campaign with triggers, intermittent faults and per-channel sensors for pump_node as a
# bench instrument (docs/pump_node.md, "A campaign with triggers, on/off faults and two sensors").
# p1: 0 .. 100 MPa gauge (reads down to -0.1 MPa), 5 kHz, 20 kPa rms, 10 kPa per count;
# p2 a sensor of its own: 1.5 kHz with damping 0.5, 50 kPa rms, 20 kPa per count, up to 60 MPa.
#   stuck-high       p1 stuck for 0.5 s from the first sample above 30 MPa after t = 1 s
#   loose-connector  p2 reads NaN 20 ms of every 100 ms from 2 to 3 s
#   cable-bursts     p2 bursts of 2 MPa rms noise, mean 30 ms, 4 per s while off, 3.5-5.5 s
#   zero-creep       p1 offset reaching +2 MPa over 2 s from t = 4 s, until t = 7 s
#   encoder          the angle column frozen for 0.1 s after 200 mesh cycles from t = 6 s (t = 6.615 s)
#   inject           both channels read 0 Pa (a wire break) for 0.2 s when the bench fires it
# Use:
#   ros2 run igp_sim pump_node --ros-args --params-file config/trigger_campaign.yaml
#   python scripts/campaign_figure.py   (offline, the figure of docs/pump_node.md)
/**:
  ros__parameters:
    publish_true_pressure: true
    sensor_bandwidth: 5000.0
    sensor_damping: 0.7
    sensor_noise: 20000.0
    sensor_seed: 3
    sensor_resolution: 10000.0
    sensor_range_min: -100000.0
    sensor_range_max: 100000000.0
    sensor_p2_bandwidth: 1500.0
    sensor_p2_damping: 0.5
    sensor_p2_noise: 50000.0
    sensor_p2_resolution: 20000.0
    sensor_p2_range_max: 60000000.0
    faults: |
      [{name: stuck-high, channel: p1, kind: stuck, trigger: p1, above: 3.0e+7, start: 1.0,
        duration: 0.5},
       {name: loose-connector, channel: p2, kind: nan, start: 2.0, duration: 1.0, period: 0.1,
        duty: 0.2},
       {name: cable-bursts, channel: p2, kind: noise, value: 2.0e+6, start: 3.5, duration: 2.0,
        rate: 4.0, length: 0.03},
       {name: zero-creep, channel: p1, kind: offset, value: 2.0e+6, start: 4.0, duration: 3.0,
        ramp: 2.0},
       {name: encoder, channel: angle, kind: freeze, trigger: mesh, above: 200, start: 6.0,
        duration: 0.1},
       {name: inject, channel: both, kind: wire_break, value: 0.0, trigger: external,
        duration: 0.2}]
