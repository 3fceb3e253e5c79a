"""COMMAND_LONG with COMMAND_ACK matching and retries (MAVLink command protocol).

Sans-I/O, ``now`` in seconds from the runner's monotonic clock::

    sender = CommandSender(own_system=255, own_component=190)
    handle = sender.submit(arm_disarm(1, 1, arm=True))
    for cmd in sender.poll(now):              # first transmission and retries
        transport.send(codec.encode(cmd))
    for rx in codec.feed(data):
        sender.on_message(rx, now)
    for result in sender.results():           # CommandResult(handle, status=ACCEPTED, ...)
        ...

Protocol (https://mavlink.io/en/services/command.html):

* a try that gets no COMMAND_ACK within ``timeout`` is resent with ``confirmation``
  incremented (0 for the first transmission), up to ``tries`` transmissions in all;
* an ACK matches when its ``command`` equals ours, it comes from the target
  (any component if we sent to component 0) and its ``target_system/component`` are ours
  or 0 (autopilots that do not fill them in);
* MAV_RESULT_IN_PROGRESS stops the retries (resending would restart the action) and waits
  up to ``in_progress_timeout`` after each progress update for the final ACK;
* every command ends with exactly one final result: ACCEPTED, REJECTED (with the MAV_RESULT:
  DENIED, TEMPORARILY_REJECTED, UNSUPPORTED, FAILED, ...) or TIMED_OUT.

Only one command per (target, command id) is in flight at a time, because an ACK names
only the command id; a second submission of the same id waits for the first to finish.
"""

from __future__ import annotations

import enum
import logging
from collections import deque
from dataclasses import dataclass, replace

from link.errors import ConfigError
from link.messages import (
    CommandAck,
    CommandLong,
    MavCmd,
    MavResult,
    Received,
)

__all__ = [
    "ARM_FORCE_MAGIC",
    "CommandResult",
    "CommandSender",
    "CommandStatus",
    "arm_disarm",
    "request_message",
    "reset_message_interval",
    "set_message_interval",
]

logger = logging.getLogger(__name__)

#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces arming/disarming (skips checks).
ARM_FORCE_MAGIC = 21196.0


class CommandStatus(enum.Enum):
    ACCEPTED = "accepted"  # final: MAV_RESULT_ACCEPTED
    REJECTED = "rejected"  # final: any other final MAV_RESULT (see CommandResult.result)
    TIMED_OUT = "timed_out"  # final: no (final) ACK after all tries
    IN_PROGRESS = "in_progress"  # not final: MAV_RESULT_IN_PROGRESS with progress


@dataclass(frozen=True, slots=True)
class CommandResult:
    """The outcome (or a progress update) of a submitted command.

    Attributes:
        handle: what :meth:`CommandSender.submit` returned.
        command: the MAV_CMD id.
        target_system, target_component: where it was sent.
        status: see :class:`CommandStatus`.
        result: MAV_RESULT of the ACK, None if timed out.
        progress: ACK progress (percent for IN_PROGRESS, 255 unknown), None if timed out.
        result_param2: ACK result_param2, None if timed out.
        transmissions: how many times the command went out.
        t: ``now`` when the result was determined, s.
    """

    handle: int
    command: int
    target_system: int
    target_component: int
    status: CommandStatus
    result: int | None
    progress: int | None
    result_param2: int | None
    transmissions: int
    t: float

    @property
    def final(self) -> bool:
        return self.status is not CommandStatus.IN_PROGRESS

    @property
    def accepted(self) -> bool:
        return self.status is CommandStatus.ACCEPTED

    @property
    def result_name(self) -> str:
        """MAV_RESULT name, or TIMED_OUT."""
        if self.result is None:
            return "TIMED_OUT"
        try:
            return MavResult(self.result).name
        except ValueError:
            return f"RESULT_{self.result}"


@dataclass(slots=True)
class _Pending:
    handle: int
    command: CommandLong
    timeout: float
    tries: int
    transmissions: int = 0
    deadline: float = 0.0
    in_progress: bool = False

    @property
    def key(self) -> tuple[int, int, int]:
        c = self.command
        return (c.target_system, c.target_component, c.command)


class CommandSender:
    """Sends COMMAND_LONGs reliably.

    Args:
        own_system, own_component: our ids, to ignore ACKs addressed to another GCS.
        timeout: seconds to wait for an ACK per transmission (default 1.0: slow radios
            at 57600 baud with queued telemetry need more than MAVSDK's 0.5 s).
        tries: transmissions in all, including the first (default 3).
        in_progress_timeout: seconds to wait after an IN_PROGRESS ACK for the next ACK.
    """

    def __init__(
        self,
        *,
        own_system: int,
        own_component: int,
        timeout: float = 1.0,
        tries: int = 3,
        in_progress_timeout: float = 3.0,
    ) -> None:
        _check_timeout("command timeout", timeout)
        _check_timeout("command in_progress_timeout", in_progress_timeout)
        _check_tries(tries)
        self.own_system = own_system
        self.own_component = own_component
        self.timeout = timeout
        self.tries = tries
        self.in_progress_timeout = in_progress_timeout
        self._next_handle = 1
        self._queue: deque[_Pending] = deque()
        self._active: dict[tuple[int, int, int], _Pending] = {}
        self._results: deque[CommandResult] = deque()

    @property
    def busy(self) -> bool:
        """True while any command is queued or waiting for its ACK."""
        return bool(self._queue or self._active)

    def submit(
        self,
        command: CommandLong,
        *,
        timeout: float | None = None,
        tries: int | None = None,
    ) -> int:
        """Queue a command; it goes out at the next :meth:`poll`. Returns its handle.

        ``command.confirmation`` is ignored: the sender numbers the transmissions.
        """
        if timeout is not None:
            _check_timeout("command timeout", timeout)
        if tries is not None:
            _check_tries(tries)
        handle = self._next_handle
        self._next_handle += 1
        self._queue.append(
            _Pending(
                handle=handle,
                command=replace(command, confirmation=0),
                timeout=self.timeout if timeout is None else timeout,
                tries=self.tries if tries is None else tries,
            )
        )
        return handle

    def cancel(self, handle: int) -> bool:
        """Stop retrying a command and forget it, without a result. False if unknown.

        Local only: MAVLink has COMMAND_CANCEL for long-running commands, not used here.
        """
        for p in self._queue:
            if p.handle == handle:
                self._queue.remove(p)
                return True
        for key, p in self._active.items():
            if p.handle == handle:
                del self._active[key]
                return True
        return False

    def poll(self, now: float) -> list[CommandLong]:
        """COMMAND_LONGs to transmit at ``now``: first tries and retries. Also times out."""
        out: list[CommandLong] = []
        for key, p in list(self._active.items()):
            if now < p.deadline:
                continue
            if p.in_progress or p.transmissions >= p.tries:
                del self._active[key]
                self._finish(p, CommandStatus.TIMED_OUT, None, now)
                continue
            out.append(self._transmit(p, now))
        # Start queued commands whose (target, id) slot is free, in submission order.
        waiting: deque[_Pending] = deque()
        while self._queue:
            p = self._queue.popleft()
            if p.key in self._active:
                waiting.append(p)
                continue
            self._active[p.key] = p
            out.append(self._transmit(p, now))
        self._queue = waiting
        return out

    def on_message(self, rx: Received, now: float) -> None:
        """Feed every received frame; matching COMMAND_ACKs complete commands."""
        ack = rx.message
        if not isinstance(ack, CommandAck):
            return
        if ack.target_system not in (0, self.own_system):
            return
        if ack.target_component not in (0, self.own_component):
            return
        p = self._match(ack.command, rx.sysid, rx.compid)
        if p is None:
            logger.debug(
                "unmatched COMMAND_ACK %d (%s) from %d/%d",
                ack.command,
                ack.result_name,
                rx.sysid,
                rx.compid,
            )
            return
        if ack.result == MavResult.IN_PROGRESS:
            p.in_progress = True
            p.deadline = now + self.in_progress_timeout
            self._results.append(self._result(p, CommandStatus.IN_PROGRESS, ack, now))
            return
        del self._active[p.key]
        status = (
            CommandStatus.ACCEPTED if ack.result == MavResult.ACCEPTED else (CommandStatus.REJECTED)
        )
        self._finish(p, status, ack, now)

    def results(self) -> list[CommandResult]:
        """Results and progress updates since the last call, oldest first."""
        out = list(self._results)
        self._results.clear()
        return out

    # --------------------------------------------------------------- internal

    def _match(self, command: int, sysid: int, compid: int) -> _Pending | None:
        for p in self._active.values():
            c = p.command
            if c.command != command:
                continue
            if c.target_system not in (0, sysid):
                continue
            if c.target_component not in (0, compid):
                continue
            return p
        return None

    def _transmit(self, p: _Pending, now: float) -> CommandLong:
        # confirmation: 0 for the first transmission, then 1, 2, ... (uint8).
        cmd = replace(p.command, confirmation=min(p.transmissions, 255))
        p.transmissions += 1
        p.deadline = now + p.timeout
        if p.transmissions > 1:
            logger.info(
                "no ACK for command %d, retry %d of %d",
                cmd.command,
                p.transmissions - 1,
                p.tries - 1,
            )
        return cmd

    def _result(
        self, p: _Pending, status: CommandStatus, ack: CommandAck | None, now: float
    ) -> CommandResult:
        c = p.command
        return CommandResult(
            handle=p.handle,
            command=c.command,
            target_system=c.target_system,
            target_component=c.target_component,
            status=status,
            result=None if ack is None else ack.result,
            progress=None if ack is None else ack.progress,
            result_param2=None if ack is None else ack.result_param2,
            transmissions=p.transmissions,
            t=now,
        )

    def _finish(
        self, p: _Pending, status: CommandStatus, ack: CommandAck | None, now: float
    ) -> None:
        r = self._result(p, status, ack, now)
        if status is not CommandStatus.ACCEPTED:
            logger.warning(
                "command %d to %d/%d: %s after %d transmission(s)",
                r.command,
                r.target_system,
                r.target_component,
                r.result_name,
                r.transmissions,
            )
        self._results.append(r)


def _check_timeout(name: str, value: float) -> None:
    if not value > 0.0:
        raise ConfigError(f"{name} = {value}: expected a number > 0 (s)")


def _check_tries(tries: int) -> None:
    if tries < 1:
        raise ConfigError(f"command tries = {tries}: expected an integer >= 1")


# -------------------------------------------------------------------- helpers


def arm_disarm(
    target_system: int,
    target_component: int = 1,
    *,
    arm: bool,
    force: bool = False,
) -> CommandLong:
    """MAV_CMD_COMPONENT_ARM_DISARM (400): param1 1 arm / 0 disarm, param2 21196 forces."""
    return CommandLong(
        target_system=target_system,
        target_component=target_component,
        command=int(MavCmd.COMPONENT_ARM_DISARM),
        param1=1.0 if arm else 0.0,
        param2=ARM_FORCE_MAGIC if force else 0.0,
    )


def set_message_interval(
    target_system: int,
    target_component: int,
    message_id: int,
    rate_hz: float,
) -> CommandLong:
    """MAV_CMD_SET_MESSAGE_INTERVAL (511): stream ``message_id`` at ``rate_hz``.

    param1 = message id, param2 = interval in microseconds (1e6 / rate_hz);
    ``rate_hz == 0`` stops the stream (interval -1). See :func:`reset_message_interval`.
    """
    if rate_hz < 0.0 or rate_hz != rate_hz:
        raise ValueError(f"rate_hz = {rate_hz}: expected a number >= 0 (Hz)")
    interval_us = -1.0 if rate_hz == 0.0 else 1e6 / rate_hz
    return CommandLong(
        target_system=target_system,
        target_component=target_component,
        command=int(MavCmd.SET_MESSAGE_INTERVAL),
        param1=float(message_id),
        param2=interval_us,
    )


def reset_message_interval(
    target_system: int, target_component: int, message_id: int
) -> CommandLong:
    """MAV_CMD_SET_MESSAGE_INTERVAL with interval 0: back to the autopilot's default rate."""
    return CommandLong(
        target_system=target_system,
        target_component=target_component,
        command=int(MavCmd.SET_MESSAGE_INTERVAL),
        param1=float(message_id),
        param2=0.0,
    )


def request_message(
    target_system: int,
    target_component: int,
    message_id: int,
    *params: float,
) -> CommandLong:
    """MAV_CMD_REQUEST_MESSAGE (512): send ``message_id`` once (e.g. 148 AUTOPILOT_VERSION,
    242 HOME_POSITION). ``params`` are the optional param2..param6 (message specific);
    param7 (response target) is 0 = default address."""
    if len(params) > 5:
        raise ValueError(f"request_message takes at most 5 extra params, got {len(params)}")
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0][:5]
    return CommandLong(
        target_system=target_system,
        target_component=target_component,
        command=int(MavCmd.REQUEST_MESSAGE),
        param1=float(message_id),
        param2=p[0],
        param3=p[1],
        param4=p[2],
        param5=p[3],
        param6=p[4],
    )
