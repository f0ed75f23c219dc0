# Parameters of joy_teleop (impaired_loco_teleop). The node declares the same names and defaults
# (impaired_loco_teleop/joy_teleop.py, JoyTeleopConfig); a test keeps the two equal.
joy_teleop:
  ros__parameters:
    # Controller layout: go1_remote (hw_bridge's /joy), xbox or playstation (the `joy` package's
    # game_controller_node, or gamepad_node) from config/joy/, or a path to a mapping YAML of your own.
    mapping: xbox
    # Bundle whose command ranges full stick reaches (reads its metadata.json only).
    policy: go1_fault_aware
    # Hz at which /cmd_vel is published; the policy node zeroes the command 0.5 s after the last one.
    rate: 20.0
    # s without /joy before the command is zero: a joystick that dies or goes out of range stops the robot.
    joy_timeout: 0.5
    # Node whose /joy is followed (fully qualified: /hw_bridge for the Go1 remote, /gamepad_node); "" = the first
    # node seen publishing /joy alone. While any other node publishes /joy too, the command is zero (refused, counted).
    joy_source: ""
    # /joy messages in a row that a chord other than damp must be held alone before it fires (damp acts at once).
    chord_frames: 3
