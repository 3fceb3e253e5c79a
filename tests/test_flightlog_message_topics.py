"""One payload per MAVLink message in the flight log: the recorder and the importer agree (#15.3).

The link's catalogue (link.catalogue) names the messages, quadii.flightlog.topics.MESSAGE_TOPICS
their topics, and the builders of quadii.flightlog.payloads their payloads. A decoded frame
of each message, written by the live flight recorder and by the tlog importer, must give
the same payload on the same topic, and that payload must validate against the topic's
JSON schema.
"""

from __future__ import annotations

import json
import types
from typing import Any

import jsonschema
import pytest

from link.catalogue import CATALOGUE, MsgId
from link.codec import MavlinkCodec
from link.messages import (
    AdaptiveBoundEstimate,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    DisturbanceEstimate,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    Message,
    Received,
    StatusText,
    SysStatus,
)
from quadii.flightlog.topics import MESSAGE_TOPICS, TOPICS
from quadii.ground.flight_recorder import FlightRecorder
from quadii.tools.log_import import _TlogMapper, _TlogSurvey

SAMPLES: dict[MsgId, Message] = {
    MsgId.LOCAL_POSITION_NED: LocalPosition(t=1.5, position=(1.0, 2.0, 3.0), velocity=(0.1, 0.2, 0.3)),
    MsgId.ATTITUDE_QUATERNION: AttitudeQuaternion(t=1.5, attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.1, 0.0, 0.0)),
    MsgId.ATTITUDE: Attitude(t=1.5, roll=0.1, pitch=0.0, yaw=0.2, body_rates=(0.0, 0.0, 0.1)),
    MsgId.HEARTBEAT: Heartbeat(type=2, autopilot=12, base_mode=129 | 8, custom_mode=6 << 16, system_status=4),
    MsgId.SYS_STATUS: SysStatus(sensors_present=1, sensors_enabled=1, sensors_health=1, load=0.2,
                                battery_voltage=11.1, battery_current=3.2, battery_remaining=80,
                                drop_rate_comm=0.0, errors_comm=0),
    MsgId.EXTENDED_SYS_STATE: ExtendedSysState(landed_state=2, vtol_state=0),
    MsgId.ATTITUDE_TARGET: AttitudeTarget(t=1.5, attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.1, 0.0),
                                          thrust=0.5, type_mask=0),
    MsgId.DEBUG_VECT: DisturbanceEstimate(t=1.5, d_hat=(0.1, 0.2, 0.3)),
    MsgId.STATUSTEXT: StatusText(severity=4, text="Sign rej 3"),
}


class _Writer:
    def __init__(self) -> None:
        self.written: list[tuple[str, dict[str, Any]]] = []

    def write(self, topic: str, payload: dict[str, Any], **kw: object) -> bool:
        self.written.append((topic, payload))
        return True

    def write_raw_frame(self, *a: object, **kw: object) -> bool:
        return True


class _Sink:
    def __init__(self) -> None:
        self.written: list[tuple[str, dict[str, Any]]] = []

    def write(self, topic: str, payload: dict[str, Any], t_ns: int) -> None:
        self.written.append((topic, payload))

    def frame(self, *a: object, **kw: object) -> None:
        pass


def _received(message: Message) -> Received:
    (rx,) = MavlinkCodec(255, 190).feed(MavlinkCodec(1, 1).encode(message))
    return rx


def _recorded(rx: Received, mode: str) -> list[tuple[str, dict[str, Any]]]:
    director = types.SimpleNamespace(mode_name=mode, last_attitude=None)
    writer = _Writer()
    FlightRecorder(writer, director).frame_in(rx, 0.0)  # type: ignore[arg-type]
    return writer.written


def _imported(rx: Received) -> list[tuple[str, dict[str, Any]]]:
    sink = _Sink()
    _TlogMapper(sink, _TlogSurvey(vehicle_sysid=1)).frame(1_000_000, rx)  # type: ignore[arg-type]
    return sink.written


def test_every_message_topic_is_a_topic_of_the_log_and_a_message_of_the_catalogue() -> None:
    catalogued = {s.msg_id for s in CATALOGUE}
    for msg_id, topic in MESSAGE_TOPICS.items():
        assert msg_id in catalogued and topic in TOPICS, (msg_id, topic)
    assert set(SAMPLES) | {MsgId.SET_ATTITUDE_TARGET} == set(MESSAGE_TOPICS)


@pytest.mark.parametrize("msg_id", list(SAMPLES), ids=lambda m: m.name)
def test_the_recorder_and_the_importer_write_one_payload(msg_id: MsgId) -> None:
    rx = _received(SAMPLES[msg_id])
    assert rx.msg_id == msg_id
    topic = MESSAGE_TOPICS[msg_id]
    recorded = [(t, p) for t, p in _recorded(rx, "OFFBOARD") if t == topic]
    imported = [(t, p) for t, p in _imported(rx) if t == topic]
    if msg_id == MsgId.ATTITUDE:     # the recorder logs ATTITUDE_QUATERNION (the director streams it)
        assert recorded == [] and len(imported) == 1
        jsonschema.Draft202012Validator(TOPICS[topic].schema).validate(json.loads(json.dumps(imported[0][1])))
        return
    assert len(recorded) == len(imported) == 1, (recorded, imported)
    (_, rec), (_, imp) = recorded[0], imported[0]
    if msg_id == MsgId.HEARTBEAT:
        assert imp["mode"] == "OFFBOARD"      # the importer decodes the mode itself; here the same
    assert rec == imp
    jsonschema.Draft202012Validator(TOPICS[topic].schema).validate(json.loads(json.dumps(rec)))  # as written


def test_the_adaptive_bound_goes_to_the_same_topic_with_the_estimate() -> None:
    rx = _received(AdaptiveBoundEstimate(t=2.0, eta_hat=(1.0, 1.0, 1.0)))
    (topic, payload), = [w for w in _recorded(rx, "") if w[0] == MESSAGE_TOPICS[MsgId.DEBUG_VECT]]
    assert payload == {"t_s": 2.0, "eta_hat": (1.0, 1.0, 1.0)}     # no D_hat yet: left out, not null
    assert _imported(rx) == [(topic, payload)]
