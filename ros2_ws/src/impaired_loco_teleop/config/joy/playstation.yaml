# PlayStation-style controller (DualShock 4, DualSense) on the standard `joy` package's game_controller_node
# (SDL2 layout) or on this stack's gamepad_node (evdev, same layout): the Xbox indices under PlayStation names.
controller: playstation
buttons: {cross: 0, circle: 1, square: 2, triangle: 3, share: 4, PS: 5, options: 6, L3: 7, R3: 8, L1: 9,
          R1: 10, up: 11, down: 12, left: 13, right: 14}
triggers:
  L2: {axis: 4, rest: 0.0, pressed: -1.0}
  R2: {axis: 5, rest: 0.0, pressed: -1.0}
axes:
  vx: {axis: 1}
  vy: {axis: 0}
  yaw: {axis: 2}
dead_zone: 0.1
deadman: [L1]
chords:
  damp: [L2, circle]
  stand: [L2, cross]
  walk: [L2, options]
  estop_reset: [L2, share]
