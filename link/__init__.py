"""quadii's MAVLink side: the wire format and the protocol logic, without I/O.

Modules (import what you need; this package imports nothing eagerly, so
``link.transport`` does not pull in pymavlink):

* :mod:`link.messages` - typed messages in quadii's frames (ENU/FLU, SI, seconds) and
  the :class:`~link.messages.Received` envelope (sender ids, seq, raw frame bytes).
* :mod:`link.frames` - the only NED/FRD <-> ENU/FLU conversions.
* :mod:`link.codec` - :class:`~link.codec.MavlinkCodec`, bytes <-> typed messages on
  pymavlink's generated MAVLink 2 ``common`` dialect; counters; signing.
* :mod:`link.heartbeat` - our 1 Hz HEARTBEAT, peer found / lost / regained.
* :mod:`link.commands` - COMMAND_LONG with ACK matching and retries; arm and
  message-rate helpers.
* :mod:`link.modes` - vehicle profiles (px4, ardupilot, quadii) and the
  heartbeat-confirmed :class:`~link.modes.ModeChanger`.
* :mod:`link.setpoints` - when the next SET_ATTITUDE_TARGET is due.
* :mod:`link.timesync` - TIMESYNC offset / RTT with a minimum-RTT filter.
* :mod:`link.statustext` - STATUSTEXT to log lines, chunk reassembly.
* :mod:`link.budget` - bytes per second against the baud rate.

Every protocol object takes ``now`` (seconds) as an argument and never reads a clock.
"""
