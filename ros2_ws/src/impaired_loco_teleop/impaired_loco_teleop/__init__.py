"""Driving the stack: keyboard teleop, joystick teleop (/joy -> /cmd_vel) and the evdev gamepad driver.

The logic (key bindings, stick mapping, deadman, chords) is plain Python, tested without ROS; the nodes wire it.
"""
