# Parameters of teleop_keyboard (impaired_loco_teleop); the node declares the same names and
# defaults (impaired_loco_teleop/teleop.py, TeleopConfig); a test keeps the two equal.
teleop_keyboard:
  ros__parameters:
    # m/s added per w/s/a/d press.
    linear_step: 0.1
    # rad/s added per q/e press.
    yaw_step: 0.1
    # m/s; the policy node clamps further to its bundle's command ranges.
    max_linear: 1.5
    # rad/s.
    max_yaw: 1.0
    # Hz at which /cmd_vel is published (the policy node zeroes a command older than 0.5 s).
    rate: 10.0
