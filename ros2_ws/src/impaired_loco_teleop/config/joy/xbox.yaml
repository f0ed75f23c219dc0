# Xbox-style controller on the standard `joy` package's game_controller_node (SDL2 layout) or on this stack's
# gamepad_node (evdev, same layout): axes 0 left x (+ left), 1 left y (+ up), 2 right x, 3 right y,
# 4 LT, 5 RT (0 released, -1 pressed).
controller: xbox
buttons: {A: 0, B: 1, X: 2, Y: 3, back: 4, guide: 5, start: 6, LS: 7, RS: 8, LB: 9, RB: 10,
          up: 11, down: 12, left: 13, right: 14}
triggers:
  LT: {axis: 4, rest: 0.0, pressed: -1.0}
  RT: {axis: 5, rest: 0.0, pressed: -1.0}
axes:
  vx: {axis: 1}
  vy: {axis: 0}
  yaw: {axis: 2}
dead_zone: 0.1
deadman: [LB]
chords:
  damp: [LT, B]
  stand: [LT, A]
  walk: [LT, start]
  estop_reset: [LT, back]
