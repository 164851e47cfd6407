# Vehicle description for tyre_node in `inputs: vehicle` mode and for the tools:
#   ros2 run tyre_ros tyre_node --ros-args --params-file config/tyre_node.yaml \
#       --params-file config/vehicle.yaml
#   tyre-ros replay BAG --vehicle config/vehicle.yaml --out OUT
# Every key: tyre_ros/core/vehicle.py (VEHICLE_SCHEMA), docs/vehicle.md. Units SI; positions
# in the base frame (REP-103: x forward, y left, z up), origin on the road plane.
# These values are also the schema defaults (a test holds the two together).
#
# A mid-size front-wheel-drive hatchback on 205/55 R16 tyres, modelled on the VW Golf VII
# (2012-2019). What is taken from a source and what is a typical value:
#   wheelbase 2.637 m   VW Golf VII press data (2012): "wheelbase 2637mm", e.g.
#                       https://www.stuff.co.nz/taranaki-daily-news/lifestyle/motor/8356513
#                       and autoexpress.co.uk "New VW Golf Mk7 specs" (2012).
#   track 1.55 m        typical of this class (C/D segment, about 1.50-1.57 m); one value for
#                       both axles here. Not a measured Golf value: use your car's data sheet.
#   mass 1500 kg        as driven: a 1.3 t class kerb mass plus two occupants and luggage.
#   CG 60 % front       typical of front-engined FWD cars (about 60 % of the weight on the
#                       front axle): cg_x = 0.6 * 2.637 = 1.58 m ahead of the rear axle.
#   CG height 0.55 m    passenger cars: about 0.5-0.6 m (T. D. Gillespie, Fundamentals of
#                       Vehicle Dynamics, SAE 1992, ch. 9 on rollover; W. F. and D. L.
#                       Milliken, Race Car Vehicle Dynamics, SAE 1995).
#   R_e 0.31 m          205/55 R16: unloaded radius R0 = 16 * 25.4 / 2 + 0.55 * 205 mm
#                       = 0.316 m; effective rolling radius R_e ~ R0 - deflection/3
#                       (H. B. Pacejka, Tire and Vehicle Dynamics, 3rd ed., 2012),
#                       with 4.4 kN / 250 kN/m = 18 mm: 0.310 m. Consistent with brush.*.
#   roll share 0.6      front share of the roll stiffness near the front weight share, as is
#                       usual for an understeering FWD car (Milliken, on lateral load transfer
#                       distribution). Measure or tune it for your car.
#   min_speed 1 m/s     low-speed rule, the usual VXLOW of Magic Formula property files.
# The base frame is at the rear-axle centre on the ground (as Autoware's base_link).
# Arrays are parallel, one entry per wheel; write floats as floats (0.0, not 0): a ROS params
# file rejects lists that mix integers and floats.
/**/tyre_node:
  ros__parameters:
    inputs: vehicle                  # odometry + joint states (+ IMU) instead of wheel topics
    vehicle:
      base_frame: base_link
      mass: 1500.0                   # kg
      cg_x: 1.58                     # m ahead of the rear axle
      cg_y: 0.0                      # m
      cg_height: 0.55                # m above the road
      wheels: [fl, fr, rl, rr]
      wheel_x: [2.637, 2.637, 0.0, 0.0]            # m
      wheel_y: [0.775, -0.775, 0.775, -0.775]      # m (track 1.55 m)
      wheel_radius: [0.31, 0.31, 0.31, 0.31]       # m, effective rolling radius
      wheel_joints: [front_left_wheel_joint, front_right_wheel_joint,
                     rear_left_wheel_joint, rear_right_wheel_joint]
      steer_joints: [front_left_steer_joint, front_right_steer_joint, '', '']
      roll_stiffness_front_share: 0.6   # -
      min_speed: 1.0                 # m/s
      gravity: 9.80665               # m/s^2
