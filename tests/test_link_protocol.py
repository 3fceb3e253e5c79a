"""Protocol state machines without I/O: heartbeat, commands, modes, setpoints, timesync,
statustext. Time is a float passed in; every exchange goes through real codecs."""

from __future__ import annotations

import logging

import pytest

from link.codec import MavlinkCodec
from link.commands import (
    ARM_FORCE_MAGIC,
    CommandSender,
    CommandStatus,
    arm_disarm,
    request_message,
    reset_message_interval,
    set_message_interval,
)
from link.heartbeat import (
    HeartbeatSupervisor,
    PeerEventKind,
    gcs_heartbeat,
    is_gcs_heartbeat,
)
from link.messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    MavAutopilot,
    MavModeFlag,
    MavResult,
    MavSeverity,
    Message,
    Received,
    StatusText,
    Timesync,
)
from link.modes import (
    ArduPilotProfile,
    ChangeStatus,
    ModeChanger,
    Px4Profile,
    QuadiiProfile,
    ThrustSemantics,
    detect_profile,
    profile_by_name,
    px4_custom_mode,
    px4_mode_parts,
)
from link.setpoints import SetpointStreamer
from link.statustext import (
    StatusTextAssembler,
    log_statustext,
    severity_level,
    statustext_chunks,
)
from link.timesync import TimeSync, timesync_offset_rtt
from quadii.errors import ConfigError, ProtocolError

GROUND = (255, 190)
VEHICLE = (1, 1)


def deliver(msg: Message, sender: tuple[int, int] = VEHICLE) -> Received:
    """``msg`` as the other side would receive it (through both codecs)."""
    (rx,) = MavlinkCodec(*GROUND if sender == VEHICLE else VEHICLE).feed(
        MavlinkCodec(*sender).encode(msg)
    )
    return rx


PX4_TEST_MODES = {"POSCTL": (3, 0), "OFFBOARD": (6, 0), "AUTO.LAND": (4, 6), "AUTO.LOITER": (4, 3)}


def px4_hb(mode: str = "POSCTL", armed: bool = False) -> Heartbeat:
    main, sub = PX4_TEST_MODES[mode]
    base = MavModeFlag.CUSTOM_MODE_ENABLED | (MavModeFlag.SAFETY_ARMED if armed else 0)
    return Heartbeat(
        type=2,
        autopilot=12,
        base_mode=int(base),
        custom_mode=px4_custom_mode(main, sub),
        system_status=4,
    )


def ack(command: int, result: int, progress: int = 0) -> Received:
    return deliver(
        CommandAck(
            command=command,
            result=result,
            progress=progress,
            target_system=255,
            target_component=190,
        )
    )


# ------------------------------------------------------------------ heartbeat


def test_own_heartbeat_at_1hz_without_bursts() -> None:
    hb = HeartbeatSupervisor()
    sent = [t / 10 for t in range(0, 35) if hb.poll(t / 10)]
    assert sent == [0.0, 1.0, 2.0, 3.0]
    assert hb.poll(3.5) == []
    # A 10 s stall: one heartbeat, not ten.
    assert len(hb.poll(13.7)) == 1
    assert hb.poll(14.0) == [] and len(hb.poll(14.7)) == 1
    assert hb.poll(0.0 + 20.0)[0] == gcs_heartbeat()
    assert gcs_heartbeat().type == 6 and gcs_heartbeat().autopilot == MavAutopilot.INVALID


def test_peer_found_lost_regained() -> None:
    hb = HeartbeatSupervisor(timeout=3.0)
    vehicle_hb = deliver(px4_hb())
    hb.on_message(deliver(gcs_heartbeat(), sender=(200, 190)), 0.0)  # another GCS: ignored
    assert hb.peer is None
    hb.on_message(vehicle_hb, 0.5)
    (found,) = hb.events()
    assert found.kind is PeerEventKind.FOUND and (found.sysid, found.compid) == VEHICLE
    assert hb.peer == VEHICLE and hb.connected and hb.peer_heartbeat == px4_hb()
    for t in (1.5, 2.5):
        hb.poll(t)
        hb.on_message(vehicle_hb, t)
    hb.poll(5.5)
    assert hb.events() == [] and hb.connected  # exactly 3 s: not yet lost
    hb.poll(5.51)
    (lost,) = hb.events()
    assert lost.kind is PeerEventKind.LOST and lost.silence == pytest.approx(3.01)
    assert not hb.connected
    hb.poll(8.0)
    assert hb.events() == []  # LOST once
    hb.on_message(vehicle_hb, 9.0)
    (regained,) = hb.events()
    assert regained.kind is PeerEventKind.REGAINED and regained.silence == pytest.approx(6.5)


def test_peer_lock_ignores_other_vehicles_and_own_echo() -> None:
    hb = HeartbeatSupervisor(own_sysid=255)
    hb.on_message(deliver(px4_hb()), 0.0)
    hb.on_message(deliver(px4_hb(), sender=(2, 1)), 0.1)
    assert hb.peer == VEHICLE and len(hb.events()) == 1
    echo = HeartbeatSupervisor(own_sysid=1)
    echo.on_message(deliver(px4_hb()), 0.0)
    assert echo.peer is None
    sim_side = HeartbeatSupervisor(px4_hb(), accept=is_gcs_heartbeat)
    sim_side.on_message(deliver(gcs_heartbeat(), sender=GROUND), 0.0)
    assert sim_side.peer == GROUND
    with pytest.raises(ConfigError):
        HeartbeatSupervisor(timeout=0.0)


# ------------------------------------------------------------------- commands


def sender() -> CommandSender:
    return CommandSender(own_system=255, own_component=190, timeout=1.0, tries=3)


def test_command_accepted_first_try() -> None:
    s = sender()
    h = s.submit(arm_disarm(1, 1, arm=True))
    (cmd,) = s.poll(0.0)
    assert cmd.command == 400 and cmd.param1 == 1.0 and cmd.confirmation == 0
    assert s.poll(0.5) == []
    s.on_message(ack(400, MavResult.ACCEPTED), 0.6)
    (r,) = s.results()
    assert r.handle == h and r.status is CommandStatus.ACCEPTED and r.final and r.accepted
    assert r.transmissions == 1 and r.result == 0 and r.result_name == "ACCEPTED"
    assert not s.busy


def test_command_retries_with_confirmation_then_times_out() -> None:
    s = sender()
    s.submit(CommandLong(1, 1, 176, param1=1.0, param2=6.0))
    confirmations = []
    for t in [x / 10 for x in range(0, 50)]:
        confirmations += [c.confirmation for c in s.poll(t)]
    assert confirmations == [0, 1, 2]
    (r,) = s.results()
    assert r.status is CommandStatus.TIMED_OUT and r.result is None
    assert r.transmissions == 3 and r.t == pytest.approx(3.0) and r.result_name == "TIMED_OUT"
    # A late ACK is ignored.
    s.on_message(ack(176, MavResult.ACCEPTED), 3.5)
    assert s.results() == []


def test_command_accepted_on_retry() -> None:
    s = sender()
    s.submit(CommandLong(1, 1, 176))
    s.poll(0.0)
    (retry,) = s.poll(1.0)
    assert retry.confirmation == 1
    s.on_message(ack(176, MavResult.ACCEPTED), 1.2)
    (r,) = s.results()
    assert r.accepted and r.transmissions == 2


@pytest.mark.parametrize(
    "result",
    [MavResult.DENIED, MavResult.TEMPORARILY_REJECTED, MavResult.UNSUPPORTED, MavResult.FAILED, 42],
)
def test_command_rejected_is_final_with_the_result_code(result: int) -> None:
    s = sender()
    s.submit(CommandLong(1, 1, 400, param1=1.0))
    s.poll(0.0)
    s.on_message(ack(400, result), 0.1)
    (r,) = s.results()
    assert r.status is CommandStatus.REJECTED and r.result == result
    assert s.poll(2.0) == []  # no retries after a denial
    assert r.result_name == (MavResult(result).name if result != 42 else "RESULT_42")


def test_command_in_progress_stops_retries_and_waits() -> None:
    s = CommandSender(
        own_system=255, own_component=190, timeout=1.0, tries=3, in_progress_timeout=3.0
    )
    s.submit(CommandLong(1, 1, 241))  # a calibration: long running
    s.poll(0.0)
    s.on_message(ack(241, MavResult.IN_PROGRESS, progress=10), 0.5)
    (p,) = s.results()
    assert p.status is CommandStatus.IN_PROGRESS and not p.final and p.progress == 10
    assert s.poll(1.5) == [] and s.poll(3.0) == []  # no retransmission while in progress
    s.on_message(ack(241, MavResult.IN_PROGRESS, progress=60), 3.2)
    assert s.poll(6.0) == []  # deadline moved to 6.2
    s.on_message(ack(241, MavResult.ACCEPTED, progress=100), 6.1)
    assert [r.status for r in s.results()] == [CommandStatus.IN_PROGRESS, CommandStatus.ACCEPTED]


def test_command_in_progress_then_silence_times_out() -> None:
    s = sender()
    s.submit(CommandLong(1, 1, 241))
    s.poll(0.0)
    s.on_message(ack(241, MavResult.IN_PROGRESS), 0.5)
    s.results()
    assert s.poll(3.4) == []
    s.poll(3.5)
    (r,) = s.results()
    assert r.status is CommandStatus.TIMED_OUT and r.transmissions == 1


def test_ack_matching_command_target_and_addressee() -> None:
    s = sender()
    s.submit(CommandLong(1, 1, 400))
    s.poll(0.0)
    s.on_message(deliver(CommandAck(command=176, result=0)), 0.1)  # other command
    s.on_message(deliver(CommandAck(command=400, result=0), sender=(2, 1)), 0.1)  # other vehicle
    s.on_message(
        deliver(CommandAck(command=400, result=0, target_system=200, target_component=190)), 0.1
    )  # for another GCS
    assert s.results() == []
    s.on_message(deliver(CommandAck(command=400, result=0)), 0.2)  # target fields 0: old FC
    assert s.results()[0].accepted


def test_same_command_id_is_serialized_distinct_ids_run_together() -> None:
    s = sender()
    h1 = s.submit(CommandLong(1, 1, 511, param1=32.0, param2=1e4))
    h2 = s.submit(CommandLong(1, 1, 511, param1=31.0, param2=1e4))
    h3 = s.submit(CommandLong(1, 1, 400))
    first = s.poll(0.0)
    assert [(c.command, c.param1) for c in first] == [(511, 32.0), (400, 0.0)]
    s.on_message(ack(511, 0), 0.1)
    (second,) = s.poll(0.2)
    assert second.param1 == 31.0
    s.on_message(ack(511, 0), 0.3)
    s.on_message(ack(400, 0), 0.3)
    assert [r.handle for r in s.results()] == [h1, h2, h3]


def test_cancel() -> None:
    s = sender()
    h = s.submit(CommandLong(1, 1, 400))
    assert s.cancel(h) and not s.busy and s.poll(0.0) == []
    assert not s.cancel(h)


def test_command_helpers() -> None:
    assert arm_disarm(1, 1, arm=True, force=True).param2 == ARM_FORCE_MAGIC == 21196.0
    assert arm_disarm(1, 1, arm=False).param1 == 0.0
    c = set_message_interval(1, 1, 32, 50.0)
    assert (c.command, c.param1, c.param2) == (511, 32.0, 20000.0)
    assert set_message_interval(1, 1, 32, 0.0).param2 == -1.0
    assert reset_message_interval(1, 1, 32).param2 == 0.0
    r = request_message(1, 1, 148)
    assert (r.command, r.param1, r.param7) == (512, 148.0, 0.0)
    with pytest.raises(ValueError):
        set_message_interval(1, 1, 32, -1.0)
    with pytest.raises(ConfigError):
        CommandSender(own_system=255, own_component=190, tries=0)


# ---------------------------------------------------------------------- modes


def test_px4_mode_encoding() -> None:
    p = Px4Profile()
    cmd = p.offboard_command(1)
    assert (cmd.command, cmd.param1, cmd.param2, cmd.param3) == (176, 1.0, 6.0, 0.0)
    assert px4_custom_mode(6) == 393216 == 6 << 16
    assert px4_mode_parts(px4_custom_mode(4, 6)) == (4, 6)
    assert p.mode_name(px4_hb("OFFBOARD")) == "OFFBOARD"
    assert p.mode_name(px4_hb("AUTO.LAND")) == "AUTO.LAND"
    assert p.is_offboard(px4_hb("OFFBOARD")) and not p.is_offboard(px4_hb())
    assert p.is_mode(px4_hb("AUTO.LAND"), "auto.land")
    assert not p.is_mode(px4_hb("AUTO.LOITER"), "AUTO.LAND")
    # Without CUSTOM_MODE_ENABLED the custom_mode field means nothing.
    assert not p.is_offboard(Heartbeat(2, 12, 0, 393216, 4))
    assert p.is_armed(px4_hb(armed=True)) and not p.is_armed(px4_hb())
    assert p.mode_name(Heartbeat(2, 12, 1, 99 << 16, 4)) == f"UNKNOWN({99 << 16})"
    assert p.thrust_semantics is ThrustSemantics.NORMALIZED_THRUST
    arm = p.arm_command(1, force=True)
    assert (arm.command, arm.param1, arm.param2) == (400, 1.0, 21196.0)
    with pytest.raises(ConfigError, match="OFFBORD"):
        p.mode_command("OFFBORD", 1)


def test_ardupilot_mode_encoding() -> None:
    a = ArduPilotProfile()
    cmd = a.offboard_command(1)
    assert (cmd.command, cmd.param1, cmd.param2) == (176, 1.0, 20.0)
    hb = Heartbeat(type=2, autopilot=3, base_mode=1, custom_mode=20, system_status=4)
    assert a.is_offboard(hb) and a.mode_name(hb) == "GUIDED_NOGPS"
    assert a.thrust_semantics is ThrustSemantics.CLIMB_RATE
    assert ArduPilotProfile(thrust_is_thrust=True).thrust_semantics is (
        ThrustSemantics.NORMALIZED_THRUST
    )


def test_profile_detection_and_names() -> None:
    assert isinstance(detect_profile(px4_hb()), Px4Profile)
    assert isinstance(detect_profile(Heartbeat(2, 3, 0, 0, 4)), ArduPilotProfile)
    assert detect_profile(gcs_heartbeat()) is None
    assert isinstance(profile_by_name("quadii"), QuadiiProfile)
    assert profile_by_name("quadii").offboard_mode == "OFFBOARD"
    assert isinstance(profile_by_name("PX4"), Px4Profile)
    assert isinstance(profile_by_name("ardupilot"), ArduPilotProfile)
    with pytest.raises(ConfigError, match="betaflight"):
        profile_by_name("betaflight")


def changer() -> ModeChanger:
    return ModeChanger(Px4Profile(), 1, 1, own_system=255, own_component=190, timeout=5.0)


def test_mode_confirmed_only_by_heartbeat() -> None:
    m = changer()
    m.request_offboard(0.0)
    (cmd,) = m.poll(0.0)
    assert cmd.command == 176 and cmd.param2 == 6.0
    m.on_message(ack(176, MavResult.ACCEPTED), 0.1)
    assert m.results() == [] and m.busy  # ACCEPTED is not enough
    m.on_message(deliver(px4_hb("POSCTL")), 0.5)  # heartbeat still shows the old mode
    assert m.results() == []
    m.on_message(deliver(px4_hb("OFFBOARD")), 1.0)
    (r,) = m.results()
    assert r.status is ChangeStatus.CONFIRMED and r.confirmed and r.what == "mode OFFBOARD"
    assert r.ack is not None and r.ack.accepted
    assert m.current_mode() == "OFFBOARD" and not m.busy


def test_ack_accepted_but_heartbeat_never_shows_it_times_out() -> None:
    """PX4 ACKs a mis-encoded mode change as ACCEPTED and does nothing."""
    m = changer()
    m.request_offboard(0.0)
    m.poll(0.0)
    m.on_message(ack(176, MavResult.ACCEPTED), 0.1)
    for t in range(1, 5):
        m.on_message(deliver(px4_hb("POSCTL")), float(t))
        assert m.poll(float(t)) == []  # no resend after the ACK
    assert m.results() == []
    m.poll(5.0)
    (r,) = m.results()
    assert r.status is ChangeStatus.TIMED_OUT
    assert "ACCEPTED" in r.detail and "HEARTBEAT never showed" in r.detail


def test_mode_denied_is_rejected_at_once() -> None:
    m = changer()
    m.request_offboard(0.0)
    m.poll(0.0)
    m.on_message(ack(176, MavResult.DENIED), 0.1)
    (r,) = m.results()
    assert r.status is ChangeStatus.REJECTED and "DENIED" in r.detail


def test_heartbeat_before_ack_confirms_and_stops_retries() -> None:
    m = changer()
    m.request_offboard(0.0)
    m.poll(0.0)
    m.on_message(deliver(px4_hb("OFFBOARD")), 0.3)  # ACK lost, mode changed anyway
    (r,) = m.results()
    assert r.confirmed and r.ack is None
    assert m.poll(1.5) == []  # the pending command was cancelled


def test_no_ack_no_heartbeat_times_out_after_retries() -> None:
    m = changer()
    m.request_offboard(0.0)
    sent = sum(len(m.poll(t / 10)) for t in range(0, 60))
    assert sent == 3
    (r,) = m.results()
    assert r.status is ChangeStatus.TIMED_OUT and "no ACK" in r.detail


def test_arm_confirmed_by_heartbeat_and_one_change_at_a_time() -> None:
    m = changer()
    m.request_arm(0.0)
    with pytest.raises(ProtocolError):
        m.request_offboard(0.0)
    (cmd,) = m.poll(0.0)
    assert (cmd.command, cmd.param1) == (400, 1.0)
    m.on_message(ack(400, MavResult.ACCEPTED), 0.1)
    m.on_message(deliver(px4_hb(armed=False)), 0.2)
    m.on_message(deliver(px4_hb(armed=False), sender=(2, 1)), 0.2)
    assert m.results() == []
    m.on_message(deliver(px4_hb(armed=True)), 0.9)
    (r,) = m.results()
    assert r.confirmed and r.what == "arm"
    m.request_arm(1.0, arm=False)
    m.on_message(deliver(px4_hb(armed=False)), 1.1)
    assert m.results()[0].what == "disarm"


# ------------------------------------------------------------------ setpoints


def test_setpoint_streamer_rate_and_missed_slots() -> None:
    s = SetpointStreamer(100.0)
    # Poll at 1 kHz for 1 s: exactly 100 setpoints, on the 10 ms grid.
    sent = [k for k in range(1000) if s.poll(k / 1000.0)]
    assert len(sent) == 100 and sent[:3] == [0, 10, 20]
    assert s.next_due == pytest.approx(1.0)
    # A 55 ms stall: one setpoint now, missed slots skipped, not bursted.
    assert s.poll(1.055)
    assert not s.poll(1.056)
    assert s.missed == 5
    assert s.next_due == pytest.approx(1.06)


def test_setpoint_streamer_offboard_readiness() -> None:
    s = SetpointStreamer(20.0)
    for k in range(0, 21):
        s.poll(k * 0.05)
    assert s.streaming_for(1.0) == pytest.approx(1.0) and not s.ready_for_offboard(1.0)
    s.poll(1.05)
    assert s.ready_for_offboard(1.05)
    assert not s.ready_for_offboard(1.7)  # stopped streaming for > 0.5 s
    s.poll(2.0)  # a new stream starts
    assert s.streaming_for(2.0) == 0.0
    s.stop()
    assert s.next_due is None
    with pytest.raises(ConfigError):
        SetpointStreamer(0.0)


# ------------------------------------------------------------------- timesync


def test_timesync_maths() -> None:
    # Peer clock 5 s ahead, 20 ms each way.
    ts1 = 1_000_000_000
    tc1 = ts1 + 20_000_000 + 5_000_000_000
    now = ts1 + 40_000_000
    offset, rtt = timesync_offset_rtt(tc1, ts1, now)
    assert offset == 5_000_000_000 and rtt == 40_000_000


def test_timesync_exchange_between_ground_and_simulator() -> None:
    ground = TimeSync(own_sysid=255, window=5, rtt_threshold=0.1)
    sim = TimeSync(own_sysid=1, send_requests=False)
    vehicle_clock_offset = 100.0  # the vehicle booted 100 s "later" on its own clock
    delays = [0.03, 0.01, 0.2, 0.05, 0.012]  # one-way delay of each exchange, s
    t = 10.0
    for d in delays:
        (req,) = ground.poll(t)
        assert req.tc1 == 0
        (answer,) = sim.on_message(deliver(req, sender=GROUND), t + d + vehicle_clock_offset)
        assert ground.on_message(deliver(answer), t + 2 * d) == []
        t += 1.0
    samples = ground.samples()
    assert len(samples) == 5
    assert [s.over_threshold for s in samples] == [False, False, True, False, False]
    assert ground.counters.over_threshold == 1 and ground.counters.responses == 5
    # Minimum-RTT filter: the 10 ms sample wins.
    assert ground.rtt_ns == 20_000_000
    assert ground.offset_ns == pytest.approx(100e9, abs=1e3)
    assert ground.to_peer_time(50.0) == pytest.approx(150.0)


def test_recent_rtt_is_the_median_of_the_latest_samples_not_the_fastest() -> None:
    ground = TimeSync(own_sysid=255, window=10)
    assert ground.recent_rtt_ns() is None
    t = 0.0
    for rtt_ms in (10, 12, 11, 200, 105, 110, 98):       # one late answer, then the link slows down
        (req,) = ground.poll(t)
        ground.on_message(deliver(Timesync(tc1=1, ts1=req.ts1)), t + rtt_ms / 1000.0)
        if rtt_ms == 10:
            assert ground.recent_rtt_ns() == 10_000_000          # one sample: itself
        if rtt_ms == 200:
            assert ground.recent_rtt_ns() == 12_000_000          # one late answer does not count
        t += 1.0
    assert ground.recent_rtt_ns() == 105_000_000                 # median of 105, 110, 98 ms
    assert ground.recent_rtt_ns(1) == 98_000_000
    assert ground.rtt_ns == 10_000_000                           # the offset filter still takes the fastest
    with pytest.raises(ValueError, match="recent_rtt_ns"):
        ground.recent_rtt_ns(0)


def test_timesync_slow_radio_samples_are_kept() -> None:
    ground = TimeSync(own_sysid=255, rtt_threshold=0.05)
    (req,) = ground.poll(0.0)
    ground.on_message(deliver(Timesync(tc1=5_000_000_000, ts1=req.ts1)), 0.4)  # 400 ms RTT
    assert ground.rtt_ns == 400_000_000  # flagged, counted, still used
    assert ground.offset_ns == pytest.approx(5e9 - 0.2e9)
    assert ground.counters.over_threshold == 1


def test_timesync_unmatched_echo_and_period() -> None:
    ground = TimeSync(own_sysid=255, period=1.0)
    assert len(ground.poll(0.0)) == 1 and ground.poll(0.5) == [] and len(ground.poll(1.0)) == 1
    ground.on_message(deliver(Timesync(tc1=7, ts1=123)), 1.1)  # nobody asked
    assert ground.counters.unmatched == 1 and ground.offset_ns is None
    (req,) = ground.poll(2.0)
    # Our own request echoed back (broadcast UDP) is not answered.
    assert ground.on_message(deliver(req, sender=GROUND), 2.0) == []
    # A request from the vehicle (PX4 sends them) is answered with our time.
    (answer,) = ground.on_message(deliver(Timesync(tc1=0, ts1=42)), 2.5)
    assert answer == Timesync(tc1=2_500_000_000, ts1=42)


# ----------------------------------------------------------------- statustext


def test_statustext_event_and_log_line(caplog: pytest.LogCaptureFixture) -> None:
    a = StatusTextAssembler()
    (ev,) = a.on_message(deliver(StatusText(MavSeverity.CRITICAL, "Arming denied: no offboard")))
    assert ev.severity_name == "CRITICAL" and ev.level == logging.CRITICAL
    assert ev.line == "[1/1 CRITICAL] Arming denied: no offboard"
    with caplog.at_level(logging.INFO):
        log_statustext(ev)
    assert "Arming denied" in caplog.text
    assert severity_level(MavSeverity.INFO) == logging.INFO
    assert severity_level(99) == logging.WARNING
    assert a.on_message(deliver(px4_hb())) == []


def test_statustext_chunks_round_trip() -> None:
    text = "Preflight Fail: " + "accel 0 inconsistent, check calibration; " * 3 + "°C end"
    chunks = statustext_chunks(MavSeverity.WARNING, text, text_id=9)
    assert len(chunks) > 1 and all(c.id == 9 for c in chunks)
    assert all(len(c.text.encode()) == 50 for c in chunks[:-1])
    a = StatusTextAssembler()
    events = [e for c in chunks for e in a.on_message(deliver(c))]
    (ev,) = events
    assert ev.text.replace(" ", "") == text.replace(" ", "") and not ev.incomplete
    exactly_50 = statustext_chunks(6, "z" * 100, text_id=2)
    assert [len(c.text) for c in exactly_50] == [50, 50, 0]
    assert statustext_chunks(6, "short") == [StatusText(6, "short")]


def test_statustext_missing_chunk_is_flagged() -> None:
    chunks = statustext_chunks(MavSeverity.ERROR, "q" * 120, text_id=3)
    a = StatusTextAssembler()
    events = [e for c in (chunks[0], chunks[2]) for e in a.on_message(deliver(c))]
    (ev,) = events
    assert ev.incomplete and len(ev.text) == 70
    # A new text interrupting an unfinished one flushes it.
    b = StatusTextAssembler()
    assert b.on_message(deliver(chunks[0])) == []
    out = b.on_message(deliver(StatusText(6, "hello")))
    assert [e.incomplete for e in out] == [True, False] and out[1].text == "hello"
