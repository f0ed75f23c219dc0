# Parameters of gamepad_node (impaired_loco_teleop). The node declares the same names and defaults
# (impaired_loco_teleop/gamepad_node.py, GamepadConfig); a test keeps the two equal.
gamepad_node:
  ros__parameters:
    # evdev device, e.g. /dev/input/event5; empty = the first device with gamepad buttons and sticks.
    device: ""
    # Face-button layout of the kernel driver: xbox (xpad and most pads), playstation (hid-playstation), or
    # auto (by the device name).
    layout: auto
    # Hz at which /joy repeats while nothing changes (like the joy package's autorepeat_rate); 0 = changes only.
    rate: 20.0
    # Replay a recording (JSON lines, see gamepad.py) instead of reading a device: tests, demos, bug reports.
    replay: ""
    # Also write what the device sends to this recording file; empty = off.
    record: ""
