# ROS 2 parameters for tyre_node (ros2 run tyre_ros tyre_node --ros-args --params-file ...).
# Units and signs: MODEL.md section 1 (SI, ISO-W axes). Every key is described, with its
# unit and range, by `ros2 param describe /tyre_node <name>`.
# The key /**/tyre_node matches the node in any namespace (-r __ns:=/car1, launch namespace).
/**/tyre_node:
  ros__parameters:
    wheels: [fl, fr, rl, rr]
    model: brush                 # brush | magic_formula
    dynamics: steady             # steady | relaxation (tyre relaxation lengths; live)
    publish_on: all_inputs       # all_inputs | any_input | timer
    rate_hz: 100.0               # used when publish_on is timer
    input_timeout: 0.5           # s; older inputs are stale
    frame_id_template: '{wheel}_contact'
    patch_decimation: 1          # publish <wheel>/patch every Nth computation
    patch:
      strings: true              # <wheel>/patch: DiagnosticArray, values as exact text
      numeric: false             # <wheel>/patch_values: Float64MultiArray (plots directly)
    qos:
      reliability: best_effort   # best_effort | reliable (subscriptions)
      depth: 10
    magic_formula:
      tir_file: ''               # .tir property file, used when model is magic_formula
    record:
      path: ''                   # directory for an MCAP recording of the run; empty = off
      fsync: false               # fsync every chunk (power-loss safe)
    executor: events             # events (EventsExecutor) | single_threaded
    brush:
      unloaded_radius: 0.316     # m
      vertical_stiffness: 250000.0  # N/m
      cpx: 5.0e6                 # N/m^2
      cpy0: 3.5e6                # N/m^2
      cpy_load_gradient: -300.0  # N/m^2/N
      cpy_reference_load: 4000.0  # N
      mu_x0: 1.0                 # -
      mu_y0: 0.95                # -
      mu_speed_decay: 0.01       # s/m
      mu_load_gradient: -1.5e-5  # 1/N
      mu_reference_load: 4000.0  # N
      carcass_stiffness_x: 4.0e5  # N/m (tyre dynamics only)
      carcass_stiffness_y: 1.0e5  # N/m (tyre dynamics only)
