"""link.params.ParamClient on scripted frames and a fake clock, then against the simulated ArduPilot."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.messages import ParamRequestRead, ParamSet, ParamValue, Received
from link.params import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamClient,
    ParamResult,
    ParamStatus,
)
from quadii.errors import ConfigError, ProtocolError
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "paper-case1.yaml"


def value(name: str, v: float, ptype: int = MAV_PARAM_TYPE_REAL32, sysid: int = 1, compid: int = 1) -> Received:
    return Received(message=ParamValue(name, v, ptype, 10, 0), sysid=sysid, compid=compid, seq=0, msg_id=22,
                    mavlink_version=2, signed=False, link_id=None, raw=b"")


def one(client: ParamClient) -> ParamResult:
    (r,) = client.results()
    return r


def test_read_is_answered_by_the_targets_param_value() -> None:
    c = ParamClient(target_system=1, target_component=1)
    c.read("GUID_OPTIONS", 0.0)
    (msg,) = c.poll(0.0)
    assert msg == ParamRequestRead(1, 1, "GUID_OPTIONS", -1)
    c.on_message(value("GUID_OPTIONS", 0.0, MAV_PARAM_TYPE_INT32, sysid=2), 0.1)     # another vehicle
    c.on_message(value("GUID_TIMEOUT", 3.0), 0.1)                                    # another parameter
    assert c.busy and c.results() == []
    c.on_message(value("GUID_OPTIONS", 0.0, MAV_PARAM_TYPE_INT32), 0.2)
    r = one(c)
    assert (r.status, r.value, r.param_type, r.transmissions, r.ok) == (ParamStatus.VALUE, 0.0, 6, 1, True)
    assert not c.busy


def test_set_is_confirmed_only_by_an_echo_of_the_new_value_and_retried_meanwhile() -> None:
    c = ParamClient(target_system=1, target_component=1, timeout=1.0, tries=3)
    c.set("GUID_OPTIONS", 8, 0.0, param_type=MAV_PARAM_TYPE_INT32)
    (msg,) = c.poll(0.0)
    assert msg == ParamSet(1, 1, "GUID_OPTIONS", 8.0, MAV_PARAM_TYPE_INT32)
    c.on_message(value("GUID_OPTIONS", 0.0, MAV_PARAM_TYPE_INT32), 0.1)    # a stale value: not a confirmation
    assert c.results() == [] and c.poll(0.5) == []
    (again,) = c.poll(1.0)                                                 # retried after the timeout
    assert again == msg
    c.on_message(value("GUID_OPTIONS", 8.0, MAV_PARAM_TYPE_INT32), 1.2)
    r = one(c)
    assert (r.status, r.value, r.requested, r.transmissions) == (ParamStatus.CONFIRMED, 8.0, 8.0, 2)


def test_real32_echo_is_compared_at_float32_precision() -> None:
    c = ParamClient(target_system=1)
    c.set("GUID_TIMEOUT", 0.1, 0.0)
    c.poll(0.0)
    wire = struct.unpack("<f", struct.pack("<f", 0.1))[0]         # what a float32 field carries back
    assert wire != 0.1
    c.on_message(value("GUID_TIMEOUT", wire), 0.1)
    assert one(c).status is ParamStatus.CONFIRMED


def test_a_set_never_echoed_with_the_new_value_ends_mismatch_with_the_vehicles_value() -> None:
    c = ParamClient(target_system=1, timeout=0.5, tries=2)
    c.set("GUID_TIMEOUT", 50.0, 0.0)
    assert len(c.poll(0.0)) == 1
    c.on_message(value("GUID_TIMEOUT", 3.0), 0.1)
    assert len(c.poll(0.5)) == 1
    c.on_message(value("GUID_TIMEOUT", 3.0), 0.6)
    assert c.poll(0.9) == [] and c.results() == []
    assert c.poll(1.0) == []
    r = one(c)
    assert (r.status, r.value, r.ok) == (ParamStatus.MISMATCH, 3.0, False)
    assert "holds 3" in r.detail


def test_no_answer_times_out_after_all_tries_with_a_clear_error() -> None:
    c = ParamClient(target_system=1, timeout=1.0, tries=3)
    c.read("GUID_OPTIONS", 0.0)
    sent = [len(c.poll(t)) for t in (0.0, 0.5, 1.0, 1.5, 2.0, 2.9)]
    assert sent == [1, 0, 1, 0, 1, 0] and c.results() == []
    assert c.poll(3.0) == []
    r = one(c)
    assert (r.status, r.value, r.transmissions, r.ok) == (ParamStatus.TIMED_OUT, None, 3, False)
    assert r.detail == "parameter GUID_OPTIONS: the vehicle did not answer (3 tries, 1 s each)"


def test_bytewise_integers_for_px4() -> None:
    c = ParamClient(target_system=1, bytewise=True)
    c.set("MAV_SYS_ID", 7, 0.0, param_type=MAV_PARAM_TYPE_INT32)
    (msg,) = c.poll(0.0)
    assert isinstance(msg, ParamSet)
    assert struct.pack("<f", msg.value) == struct.pack("<i", 7)
    c.on_message(value("MAV_SYS_ID", msg.value, MAV_PARAM_TYPE_INT32), 0.1)
    r = one(c)
    assert (r.status, r.value) == (ParamStatus.CONFIRMED, 7.0)


def test_bad_requests_are_refused_with_one_line() -> None:
    c = ParamClient(target_system=1)
    with pytest.raises(ConfigError, match="1 to 16 ASCII"):
        c.read("A_NAME_LONGER_THAN_16", 0.0)
    with pytest.raises(ConfigError, match="finite"):
        c.set("GUID_TIMEOUT", float("nan"), 0.0)
    with pytest.raises(ConfigError, match="integer"):
        c.set("GUID_OPTIONS", 8.5, 0.0, param_type=MAV_PARAM_TYPE_INT32)
    c.read("GUID_OPTIONS", 0.0)
    with pytest.raises(ProtocolError, match="still waiting"):
        c.set("GUID_OPTIONS", 8, 0.0, param_type=MAV_PARAM_TYPE_INT32)
    with pytest.raises(ConfigError):
        ParamClient(target_system=1, timeout=0.0)


def test_against_the_simulated_ardupilot() -> None:
    ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)), SimVehicleConfig(autopilot="ardupilot"))
    ground, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    client = ParamClient(target_system=1, target_component=1)
    client.read("GUID_OPTIONS", 0.0)
    client.set("GUID_TIMEOUT", 1.5, 0.0)
    client.set("WPNAV_SPEED_UP", 5000.0, 0.0)          # out of range: the vehicle keeps 250
    done: dict[str, ParamResult] = {}
    t = 0.0
    while client.busy and t < 10.0:
        for m in client.poll(t):
            for rx in vehicle.feed(ground.encode(m)):
                for reply in ap.handle(rx):
                    for back in ground.feed(vehicle.encode(reply)):
                        client.on_message(back, t)
        done.update({r.name: r for r in client.results()})
        t += 0.1
    assert done["GUID_OPTIONS"].status is ParamStatus.VALUE and done["GUID_OPTIONS"].value == 0.0
    assert done["GUID_OPTIONS"].param_type == MAV_PARAM_TYPE_INT32
    assert done["GUID_TIMEOUT"].status is ParamStatus.CONFIRMED and ap.params["GUID_TIMEOUT"] == 1.5
    assert done["WPNAV_SPEED_UP"].status is ParamStatus.MISMATCH and done["WPNAV_SPEED_UP"].value == 250.0
