# Default parameters of pressure_controller, generated from the table in igp_sim/parameters.py by
#   python -c "from igp_sim.nodes.pressure_controller import params_file as f; print(f(), end='')"
# (test/test_pressure_controller.py checks that this file equals the table). Use:
#   ros2 run igp_sim pressure_controller --ros-args --params-file config/controller.yaml
/**:
  ros__parameters:
    # outlet pressure to hold (gauge); valid [-90000, 1e+08] Pa
    setpoint: 10000000.0
    # proportional gain: speed per pressure error; valid [0, 1] (rad/s)/Pa
    kp: 2.0e-06
    # integral gain: speed per pressure error and second; valid [0, 100] (rad/s)/(Pa s)
    ki: 0.0001
    # lowest speed commanded; valid [-1100, 1100] rad/s
    speed_min: 0.0
    # highest speed commanded (above speed_min); valid [-1100, 1100] rad/s
    speed_max: 600.0
    # speed commanded before the first measurement, and the integral's start; valid [-1100, 1100] rad/s
    speed_start: 157.08
    # control steps per second on the node clock (sim time with use_sim_time); 0 = one step per delivery message, over its stream time; valid [0, 10000] Hz
    control_rate: 100.0
    # no delivery for this long: the command is held and a warning logged; valid [0.001, 3600] s
    measurement_timeout: 0.5
