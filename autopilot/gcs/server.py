"""The ground-station server: routes every message from a ground station or API client to
its protocol (commands, parameters, missions, offboard, signing, time sync, ping) and sends
telemetry, events (STATUSTEXT) and mission progress (the mission server announces what the
navigator marked reached in the shared mission store).

Nothing a ground station sends can stop the vehicle: ``poll`` and ``tick`` survive any error of
a handler or a socket (counted in ``errors``, said on stderr at most every few seconds), so the
flight stack keeps being served whatever arrives.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

from pymavlink.dialects.v20 import common as M

from autopilot.commander.events import Severity
from autopilot.commander.interface import CommandPort, Mode
from autopilot.gcs.calibration import (
    BOARD_NAMES,
    OFFSET_NAMES,
    GyroCalibration,
    LevelCalibration,
)
from autopilot.gcs.commands import CommandHandler
from autopilot.gcs.ftp import FtpServer
from autopilot.gcs.link import GcsLink, Peer, addressed_to_us
from autopilot.gcs.logs import LogServer
from autopilot.gcs.telemetry import Telemetry, VehicleView

ERROR_REPORT_INTERVAL = 5.0  # s between two stderr lines about ground-station errors
MAV_SEVERITY = {
    Severity.EMERGENCY: M.MAV_SEVERITY_EMERGENCY,
    Severity.ALERT: M.MAV_SEVERITY_ALERT,
    Severity.CRITICAL: M.MAV_SEVERITY_CRITICAL,
    Severity.ERROR: M.MAV_SEVERITY_ERROR,
    Severity.WARNING: M.MAV_SEVERITY_WARNING,
    Severity.NOTICE: M.MAV_SEVERITY_NOTICE,
    Severity.INFO: M.MAV_SEVERITY_INFO,
    Severity.DEBUG: M.MAV_SEVERITY_DEBUG,
}
FTP_NAK = 129
FTP_ERROR_FILE_NOT_FOUND = 10
PARAM_MESSAGES = {M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
                  M.MAVLINK_MSG_ID_PARAM_SET}
MISSION_MESSAGES = {
    M.MAVLINK_MSG_ID_MISSION_COUNT, M.MAVLINK_MSG_ID_MISSION_ITEM,
    M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST,
    M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
    M.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
}
LOG_MESSAGES = {M.MAVLINK_MSG_ID_LOG_REQUEST_LIST, M.MAVLINK_MSG_ID_LOG_REQUEST_DATA,
                M.MAVLINK_MSG_ID_LOG_REQUEST_END, M.MAVLINK_MSG_ID_LOG_ERASE}


class GcsServer:
    """The ground-station face: it reads the vehicle through ``view`` (its status, events and
    estimate) and commands it through ``commands`` (the commander's command port)."""

    def __init__(self, link: GcsLink, commands: CommandPort, view: VehicleView,
                 params: Any, missions: Any, capabilities: int,
                 param_storage: Callable[[bool], str | None] | None = None,
                 logs: LogServer | None = None, ftp: FtpServer | None = None) -> None:
        self.link = link
        self.logs = logs or LogServer(None, link)  # the log protocol (an empty list: no logs)
        self.ftp = ftp  # MAVLink FTP of the log folder (None: every request NAKed)
        self.view = view
        self.params = params
        self.missions = missions
        extra = {M.MAVLINK_MSG_ID_MISSION_CURRENT: lambda v: missions.mission_current_message()}
        self.telemetry = Telemetry(view, extra)
        self.telemetry.intervals[M.MAVLINK_MSG_ID_MISSION_CURRENT] = 1.0
        self.commands = CommandHandler(commands, self.telemetry, link, view.home,
                                       missions.set_current, param_storage)
        self.commands.capabilities = capabilities
        self.calibration = GyroCalibration(view.status, partial(self._store, OFFSET_NAMES),
                                           self._say, self.telemetry.imu.set_calibrating)
        self.commands.calibration = self.calibration
        self.level_calibration = LevelCalibration(view.status, partial(self._store, BOARD_NAMES),
                                                  self._say, self.telemetry.imu.set_calibrating)
        self.commands.level_calibration = self.level_calibration
        self.commands.unmute = self._unmute
        self._start_ns = time.monotonic_ns()
        self.errors = 0  # exceptions caught in poll and tick
        self._reported_at = -ERROR_REPORT_INTERVAL

    def poll(self) -> None:
        """Handle everything the ground stations sent (never blocks, never raises)."""
        now = time.monotonic()
        try:
            received = self.link.poll()
        except Exception as exc:  # a socket error must not stop the vehicle
            self._failed("receiving", exc, now)
            return
        for msg, peer in received:
            try:
                self._dispatch(msg, peer, now)
            except Exception as exc:  # a message we cannot digest must not stop the vehicle
                self._failed(f"handling {msg.get_type()}", exc, now)
                self._say(M.MAV_SEVERITY_ERROR, f"Rejected {msg.get_type()}: internal error")

    def _failed(self, what: str, exc: Exception, now: float) -> None:
        """Count an error; say it on stderr unless one was said in the last few seconds."""
        self.errors += 1
        if now - self._reported_at >= ERROR_REPORT_INTERVAL:
            self._reported_at = now
            print(f"autopilot: ground-station link: error {what}: {exc!r} "
                  f"({self.errors} so far)", file=sys.stderr, flush=True)

    def _say(self, severity: int, text: str) -> None:
        try:
            self.link.statustext(severity, text)
        except Exception as exc:
            self._failed("sending STATUSTEXT", exc, time.monotonic())

    def _dispatch(self, msg: M.MAVLink_message, peer: Peer, now: float) -> None:
        msg_id = msg.get_msgId()
        if msg_id in MISSION_MESSAGES:  # checks its own addressing (PX4 also takes compid 190)
            self.missions.handle(msg, peer, now)
            return
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT or not addressed_to_us(msg):
            return
        if msg_id in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            self.commands.handle_command(msg, peer)
        elif msg_id == M.MAVLINK_MSG_ID_SET_MODE:
            self.commands.handle_set_mode(msg, peer)
        elif msg_id == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            self.commands.handle_offboard(msg, peer, now)
        elif msg_id == M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
            self.commands.handle_attitude_target(msg, peer, now)
        elif msg_id == M.MAVLINK_MSG_ID_MANUAL_CONTROL:
            self.commands.handle_manual_control(msg, peer, now)
        elif msg_id == M.MAVLINK_MSG_ID_SETUP_SIGNING:
            self._setup_signing(msg)
        elif msg_id in PARAM_MESSAGES:
            self.params.handle(msg, peer)
        elif msg_id in LOG_MESSAGES:
            self.logs.handle(msg, peer)
        elif msg_id == M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
            if self.ftp is not None:
                self.ftp.handle(msg, peer, now)
            else:
                self._refuse_ftp(msg, peer)
        elif msg_id == M.MAVLINK_MSG_ID_FOLLOW_TARGET:
            self.commands.handle_follow_target(msg, now)
        elif msg_id == M.MAVLINK_MSG_ID_TIMESYNC:
            if msg.tc1 == 0:
                self.link.reply(peer, M.MAVLink_timesync_message(
                    time.monotonic_ns() - self._start_ns, msg.ts1))
        elif msg_id == M.MAVLINK_MSG_ID_PING:
            if msg.target_system == 0 and msg.target_component == 0:
                self.link.reply(peer, M.MAVLink_ping_message(
                    msg.time_usec, msg.seq, peer.system_id, peer.component_id))

    def _store(self, names: tuple[str, ...], values: tuple[float, ...]) -> str | None:
        """A calibration's result as its parameters, announced as PX4 announces a change
        (PARAM_VALUE); None, or why the table refused them."""
        reason: str | None = self.params.table.set_many(dict(zip(names, values, strict=True)))
        if reason is None:
            for name in names:
                self.params.announce(name)
        return reason

    def _setup_signing(self, msg: M.MAVLink_message) -> None:
        """SETUP_SIGNING as PX4 handles it (``autopilot.gcs.signing``); MAVLink has no
        acknowledgement for it, so the outcome is a STATUSTEXT."""
        signing = self.link.signing
        if signing is None:
            self.link.statustext(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING ignored: signing is "
                                 "not configured (start the autopilot with --signing-key FILE)")
            return
        self.link.statustext(M.MAV_SEVERITY_NOTICE, signing.setup(msg))

    def _refuse_ftp(self, msg: M.MAVLink_message, peer: Peer) -> None:
        """Without a log folder MAVLink FTP is not offered: answer every request with NAK
        "file not found" at once, so clients (MAVProxy fetches parameters by FTP first) fall
        back without a timeout."""
        request = bytes(msg.payload)
        seq = int.from_bytes(request[0:2], "little")
        nak = bytearray(251)
        nak[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        nak[2] = request[2]  # session
        nak[3] = FTP_NAK
        nak[4] = 1  # size of data: one error code
        nak[5] = request[3]  # the opcode refused
        nak[12] = FTP_ERROR_FILE_NOT_FOUND
        self.link.reply(peer, M.MAVLink_file_transfer_protocol_message(
            0, peer.system_id, peer.component_id, list(nak)))

    def tick(self) -> None:
        """Telemetry that is due, events as STATUSTEXT, mission progress, protocol timeouts,
        silent peers forgotten (never raises)."""
        now = time.monotonic()
        try:
            self._tick(now)
        except Exception as exc:  # telemetry must not stop the vehicle either
            self._failed("in the periodic tick", exc, now)

    def _unmute(self) -> None:
        self.link.muted = False

    def _tick(self, now: float) -> None:
        self.link.muted = self.view.stack.faults.link_off  # from the tick after the ACK
        self.link.expire(now)
        for msg in self.telemetry.due(now):
            self.link.broadcast(msg)
        self.calibration.feed(self.telemetry.imu_samples)
        self.level_calibration.feed(self.telemetry.imu_samples)
        self.missions.in_mission_mode = self.view.status.mode is Mode.MISSION
        for event in self.view.events.drain():
            self.link.statustext(MAV_SEVERITY[event.severity], event.text)
        self.params.tick(now)
        self.missions.tick(now)
        self.logs.tick(now)
        if self.ftp is not None:
            self.ftp.tick(now)
