# A worked fault campaign for pump_node as a bench instrument (docs/pump_node.md, "Bench").
# A transducer of 0 .. 100 MPa gauge (reads down to -0.1 MPa), 5 kHz bandwidth, 20 kPa rms noise,
# 10 kPa per count, and five faults on the stream's time t (s since the stream start):
#   1.0-2.0 s  p1 stuck           3.0-5.0 s  p2 drifts by +5 MPa/s
#   6.0-6.5 s  dropout (no pressure/volume messages; t continues)
#   7.0-9.0 s  p1 spikes of +20 MPa, 5 per s on average      9.5-10 s  p2 saturated
# pressure_true carries the ideal p1/p2 for comparison. Use:
#   ros2 run igp_sim pump_node --ros-args --params-file config/fault_campaign.yaml
#   python scripts/bench_figure.py --params config/fault_campaign.yaml   (offline, the figure)
#   ros2 launch igp_sim bench.launch.py params_file:=config/fault_campaign.yaml output:=run.mcap
#     (the recorder's default topics include pressure_true and faults/events)
/**:
  ros__parameters:
    publish_true_pressure: true
    sensor_bandwidth: 5000.0
    sensor_damping: 0.7
    sensor_noise: 20000.0
    sensor_seed: 1
    sensor_resolution: 10000.0
    sensor_range_min: -100000.0
    sensor_range_max: 100000000.0
    faults: |
      [{channel: p1, kind: stuck, start: 1.0, duration: 1.0},
       {channel: p2, kind: drift, value: 5.0e6, start: 3.0, duration: 2.0},
       {kind: dropout, start: 6.0, duration: 0.5},
       {channel: p1, kind: spike, value: 2.0e7, rate: 5.0, start: 7.0, duration: 2.0},
       {channel: p2, kind: saturate, start: 9.5, duration: 0.5}]
