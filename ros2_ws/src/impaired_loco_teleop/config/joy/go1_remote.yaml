# The Go1's handheld remote, as hw_bridge_node publishes it on /joy (udp transport; go1_hw_bridge/remote.py):
# axes 0 left x (+ left), 1 left y (+ up), 2 right x (+ left), 3 right y (+ up), 4 L2 analog (0..1);
# buttons in the bit order of LowState.wirelessRemote.
controller: go1_remote
buttons: {R1: 0, L1: 1, start: 2, select: 3, R2: 4, L2: 5, F1: 6, F2: 7, A: 8, B: 9, X: 10, Y: 11,
          up: 12, right: 13, down: 14, left: 15}
triggers: {}
# Left stick: forward/back and sideways; right stick x: turn (+ = counter-clockwise, REP-103).
axes:
  vx: {axis: 1}
  vy: {axis: 0}
  yaw: {axis: 2}
# The bridge publishes the sticks as read; the sticks rest within a few percent of centre and drift. (Until the
# bridge's own 0.05 went, two dead zones of 0.05 made one of 0.0975.)
dead_zone: 0.1
deadman: [L1]
chords:
  damp: [L2, B]  # as on the Go1's own firmware; also latches the hardware bridge's /estop
  stand: [L2, A]
  walk: [L2, start]
# No estop_reset: releasing the hardware bridge's e-stop takes the operator's own device, not a service call
# from the network. The bridge reads L2+select held alone for 1 s from the remote itself (its inputs.reset_chord).
