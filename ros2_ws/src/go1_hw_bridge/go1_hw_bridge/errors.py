"""Typed errors of the hardware bridge.

Two families, because the 500 Hz loop treats them differently:

* `TransientError`: one packet, frame or send went wrong; the loop counts it under `counter` and carries on
  with the next cycle (the robot-state watchdog catches it if it never stops). Those with `damps` (the robot is
  not in low-level mode, its state stream restarted) also send the robot to damping until an operator's request.
* everything else derived from `BridgeError`: the bridge cannot run as configured (bad parameters, no socket,
  no bus); it stops at start-up with the message.
"""

from __future__ import annotations


class BridgeError(Exception):
    """Base of the bridge's own errors."""


class ConfigError(BridgeError, ValueError):
    """A parameter or argument is invalid; the message names it and the valid values."""


class TransportOpenError(BridgeError):
    """A socket or CAN bus could not be opened."""


class TransientError(BridgeError):
    """Worth retrying next cycle; `counter` is the diagnostics counter it increments."""

    counter: str = "transient_errors"
    damps: bool = False


class ProtocolError(TransientError):
    """A received packet or frame does not decode."""

    counter = "protocol_errors"


class BadLengthError(ProtocolError):
    counter = "bad_length"


class BadHeaderError(ProtocolError):
    """Wrong head bytes or level flag."""

    counter = "bad_header"


class WrongLevelError(BadHeaderError):
    """A LowState whose levelFlag is not low-level: the robot is not in low-level mode."""

    counter = "wrong_level"
    damps = True


class BadCrcError(ProtocolError):
    counter = "bad_crc"


class StaleStateError(ProtocolError):
    """A state older than one already received (a delayed or reordered packet)."""

    counter = "stale_state"


class FrozenStateError(StaleStateError):
    """The same tick again: a repeated packet or a frozen stream, not a new measurement."""

    counter = "frozen_state"


class TickJumpError(StaleStateError):
    """A tick further ahead than the time since the last state explains (a forged or corrupted counter)."""

    counter = "tick_jump"


class ReplayedStateError(StaleStateError):
    """A state whose tick the current stream has already passed, in a run of them: a replayed recording."""

    counter = "replayed_state"


class ReplayedStreamError(ReplayedStateError):
    """The stream has become a replay (REPLAY_RUN replayed states in a row, nothing live between): damping."""

    damps = True


class StateLossError(ProtocolError):
    """The state stream restarted (the robot's counter ran out of order for long): re-synced, but in damping."""

    counter = "tick_resyncs"
    damps = True


class SendError(TransientError):
    """A packet or frame could not be sent (socket error, CAN bus error or full transmit queue)."""

    counter = "send_errors"
