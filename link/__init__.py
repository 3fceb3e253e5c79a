"""quadii's MAVLink side: the wire format and the protocol logic, without I/O.

The package stands alone: it never imports ``quadii`` (quadii re-exports its error
classes and wire-facing types from :mod:`quadii.errors` and :mod:`quadii.types`).

Modules (import what you need; this package imports nothing eagerly, so
``link.transport`` does not pull in pymavlink):

* :mod:`link.errors`, :mod:`link.types` - the error hierarchy; Vec3, Quat and the
  attitude + thrust setpoint.
* :mod:`link.messages` - typed messages in quadii's frames (ENU/FLU, SI, seconds) and
  the :class:`~link.messages.Received` envelope (sender ids, seq, raw frame bytes);
  :mod:`link.enums` - the MAVLink enums and well-known ids.
* :mod:`link.catalogue` - one entry per MAVLink message typed here (id, dataclass,
  decoder, encoder); :class:`~link.catalogue.MsgId` is where every module gets ids.
* :mod:`link.frames` - the only NED/FRD <-> ENU/FLU conversions.
* :mod:`link.codec` - :class:`~link.codec.MavlinkCodec`, bytes <-> typed messages on
  pymavlink's generated MAVLink 2 ``common`` dialect; counters; signing check; the
  system filter. Built from :mod:`link.wire` (the pinned dialect, sizes, counters),
  :mod:`link.framing` (frames in a byte stream, bounded work on garbage),
  :mod:`link.decoding` and :mod:`link.encoding`.
* :mod:`link.signing`, :mod:`link.signing_state` - the signing policy and keys, and the
  timestamps kept across restarts.
* :mod:`link.heartbeat` - our 1 Hz HEARTBEAT, peer found / lost / regained.
* :mod:`link.commands` - COMMAND_LONG with ACK matching and retries; arm and
  message-rate helpers.
* :mod:`link.modes` - vehicle profiles (px4, ardupilot, quadii) and the
  heartbeat-confirmed :class:`~link.modes.ModeChanger`.
* :mod:`link.setpoints` - when the next SET_ATTITUDE_TARGET is due.
* :mod:`link.timesync` - TIMESYNC offset / RTT with a minimum-RTT filter.
* :mod:`link.statustext` - STATUSTEXT to log lines, chunk reassembly.
* :mod:`link.budget` - bytes per second against the baud rate.
* :mod:`link.transport` - byte transports (one module each in :mod:`link.transports`),
  :mod:`link.faults` - the fault model they can apply.

Every protocol object takes ``now`` (seconds) as an argument and never reads a clock.
"""
