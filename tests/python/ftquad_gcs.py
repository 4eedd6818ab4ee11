"""A small pymavlink ground station for ftquad, for scripts and tests.

Run the simulator with ``sil up`` (the autopilot then sends to udp 14550 and 14540), then::

    from ftquad_gcs import Vehicle
    with Vehicle.connect("udpin:127.0.0.1:14550") as v:
        v.wait_heartbeat()
        v.arm()
        v.takeoff(2.5)                      # AUTO.TAKEOFF, then ALTCTL hold
        v.wait_altitude(2.5, tol_m=0.1)
        v.inject_failure(motor=2, fraction=0.3)
        v.sleep_sim(3.0)
        print(v.df())                       # DF1..DF4 [N]; DF2 ≈ -0.3 x hover force
        v.clear_failure(motor=2)
        v.land()
        v.wait_disarmed()

Everything the autopilot sends is read by one background thread; the methods below wait on
what it saw. Times are the autopilot's clock (``time_boot_ms``, sim time in lockstep) where a
message carries it; timeouts are wall-clock seconds. MAVLink 2 from the first frame
(``MAVLINK20=1`` is set before pymavlink is imported).

``python ftquad_gcs.py [URL]`` flies the mission above and prints what it sees.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, Optional

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

#: PX4 custom modes as (main, sub): what ``HEARTBEAT.custom_mode`` encodes as
#: ``main << 16 | sub << 24`` and ``MAV_CMD_DO_SET_MODE`` takes as param2, param3.
MODES = {
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "OFFBOARD": (6, 0),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.LOITER": (4, 3),
    "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
}

#: ``MAV_CMD_INJECT_FAILURE`` numbers (docs/interface.md).
FAILURE_UNIT_SYSTEM_MOTOR = 101
FAILURE_TYPE_OK = 0
FAILURE_TYPE_OFF = 1
FAILURE_TYPE_SLOW = 5


def mode_name(custom_mode: int) -> str:
    """PX4's name of a ``HEARTBEAT.custom_mode`` ("ALTCTL", "AUTO.LAND", ...)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    for name, (m, s) in MODES.items():
        if m == main and (s == sub or m != 4):
            return name
    return f"{main}/{sub}"


class GcsError(RuntimeError):
    """A command was refused or an expected message did not come."""


@dataclass
class Seen:
    """A received message with the wall time it arrived."""

    wall_s: float
    msg: object


class Vehicle:
    """One autopilot seen over one MAVLink connection."""

    def __init__(self, conn, target_system: int = 1, target_component: int = 1, history: int = 200_000):
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self._lock = threading.Condition()
        self._send_lock = threading.Lock()
        self._latest: dict[str, Seen] = {}
        self._history: deque[Seen] = deque(maxlen=history)
        self._count = 0
        self._statustexts: list[Seen] = []
        self._chunks: dict[int, list[str]] = {}  # long STATUSTEXTs being joined, by id
        self._df = [math.nan] * 4
        self._stop = threading.Event()
        self._setpoint_stop: Optional[threading.Event] = None
        self._reader = threading.Thread(target=self._read, name="ftquad-gcs-reader", daemon=True)
        self._beater = threading.Thread(target=self._beat, name="ftquad-gcs-heartbeat", daemon=True)
        self._reader.start()
        self._beater.start()

    # -- connection ------------------------------------------------------------------------

    @classmethod
    def connect(cls, url: str = "udpin:127.0.0.1:14550", source_system: int = 255, **kw) -> "Vehicle":
        """Opens ``url`` (pymavlink syntax: ``udpin:HOST:PORT`` to listen for an autopilot that
        sends there, ``udpout:HOST:PORT`` to talk to an autopilot's ``udpin`` link)."""
        conn = mavutil.mavlink_connection(url, source_system=source_system, source_component=190)
        conn.mav.robust_parsing = True
        _enlarge_receive_buffer(conn)
        return cls(conn, **kw)

    def close(self) -> None:
        """Stops streaming and the background threads, closes the socket."""
        self.stop_setpoints()
        self._stop.set()
        self._reader.join(timeout=2)
        self._beater.join(timeout=2)
        self.conn.close()

    def __enter__(self) -> "Vehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            if msg is None:
                continue
            t = msg.get_type()
            if t == "BAD_DATA":
                continue
            if t == "STATUSTEXT":
                self._join_chunks(msg)
            seen = Seen(time.monotonic(), msg)
            with self._lock:
                self._latest[t] = seen
                self._history.append(seen)
                self._count += 1
                if t == "STATUSTEXT":
                    self._statustexts.append(seen)
                elif t == "NAMED_VALUE_FLOAT":
                    name = msg.name.rstrip("\x00") if isinstance(msg.name, str) else msg.name.decode().rstrip("\x00")
                    if name in ("DF1", "DF2", "DF3", "DF4"):
                        self._df[int(name[2]) - 1] = msg.value
                self._lock.notify_all()

    def _join_chunks(self, msg) -> None:
        """MAVLink 2 long STATUSTEXT: chunks share a non-zero ``id``; the last is shorter than 50
        bytes. The last chunk's ``text`` is replaced by the whole text (as QGroundControl shows
        it); the earlier chunks stay as they came."""
        msg_id = getattr(msg, "id", 0)
        if not msg_id:
            return
        chunk = text_of(msg.text)
        self._chunks.setdefault(msg_id, []).append(chunk)
        if len(chunk.encode()) < 50:
            msg.text = "".join(self._chunks.pop(msg_id))

    def _beat(self) -> None:
        # A ground station announces itself at 1 Hz (so a udpin link learns our address).
        while not self._stop.is_set():
            self.send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._stop.wait(1.0)

    def send(self, method: str, *args) -> None:
        """Calls ``conn.mav.<method>(*args)`` (thread-safe)."""
        with self._send_lock:
            try:
                getattr(self.conn.mav, method)(*args)
            except OSError:
                pass  # udpout before the peer exists, or closing

    # -- waiting on what arrived -----------------------------------------------------------

    def wait(self, types: str | Iterable[str], timeout: float = 5.0,
             cond: Callable[[object], bool] = lambda m: True, since: Optional[int] = None):
        """The first message of ``types`` satisfying ``cond`` that arrives after this call (or
        after history index ``since``); raises :class:`GcsError` after ``timeout`` s."""
        if isinstance(types, str):
            types = {types}
        types = set(types)
        deadline = time.monotonic() + timeout
        with self._lock:
            start = self._count if since is None else since
            while True:
                # Scan what arrived since `start` (bounded by the history length).
                first = max(start, self._count - len(self._history))
                for k in range(first, self._count):
                    s = self._history[k - (self._count - len(self._history))]
                    if s.msg.get_type() in types and cond(s.msg):
                        return s.msg
                start = self._count
                left = deadline - time.monotonic()
                if left <= 0:
                    raise GcsError(f"no {sorted(types)} matching within {timeout} s")
                self._lock.wait(min(left, 0.1))

    def mark(self) -> int:
        """A position in the stream of received messages, for :meth:`wait` and :meth:`since`."""
        with self._lock:
            return self._count

    def since(self, mark: int, types: str | Iterable[str]) -> list:
        """Messages of ``types`` received after ``mark`` (still in the history)."""
        if isinstance(types, str):
            types = {types}
        types = set(types)
        with self._lock:
            base = self._count - len(self._history)
            return [s.msg for s in list(self._history)[max(0, mark - base):] if s.msg.get_type() in types]

    def latest(self, type_: str):
        """The last message of a type, or None."""
        with self._lock:
            s = self._latest.get(type_)
            return s.msg if s else None

    def wait_heartbeat(self, timeout: float = 10.0):
        """Waits for the autopilot's heartbeat (system 1, component 1), then announces this
        ground station at once (a pymavlink ``udpin`` connection can only answer once it has
        heard the autopilot, so the first 1 Hz heartbeat may have gone nowhere)."""
        hb = self.wait("HEARTBEAT", timeout, lambda m: m.get_srcSystem() == self.target_system
                       and m.get_srcComponent() == self.target_component, since=0)
        self.send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        return hb

    def heartbeat(self):
        """The last heartbeat of the autopilot."""
        with self._lock:
            for s in reversed(self._history):
                m = s.msg
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == self.target_system:
                    return m
        return None

    def armed(self) -> bool:
        hb = self.heartbeat()
        return bool(hb and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def mode(self) -> str:
        hb = self.heartbeat()
        return mode_name(hb.custom_mode) if hb else "?"

    def wait_mode(self, name: str, timeout: float = 10.0, since: Optional[int] = None):
        """Waits for a heartbeat in mode ``name`` (after ``since``, default: now)."""
        main, sub = MODES[name]
        want = (main << 16) | (sub << 24)
        return self.wait("HEARTBEAT", timeout, lambda m: m.get_srcSystem() == self.target_system
                         and m.custom_mode == want, since=since)

    def wait_armed(self, armed: bool = True, timeout: float = 10.0, since: Optional[int] = None):
        return self.wait("HEARTBEAT", timeout, lambda m: m.get_srcSystem() == self.target_system
                         and bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == armed, since=since)

    def wait_disarmed(self, timeout: float = 30.0, since: Optional[int] = None):
        return self.wait_armed(False, timeout, since)

    def statustexts(self) -> list[str]:
        """Every STATUSTEXT received so far."""
        with self._lock:
            return [text_of(s.msg.text) for s in self._statustexts]

    def wait_statustext(self, contains: str, timeout: float = 10.0, since: Optional[int] = None) -> str:
        m = self.wait("STATUSTEXT", timeout, lambda m: contains in text_of(m.text), since=since)
        return text_of(m.text)

    # -- telemetry -------------------------------------------------------------------------

    def time_s(self) -> float:
        """Autopilot time of the latest ATTITUDE or DF sample [s]."""
        best = 0.0
        for t in ("ATTITUDE", "NAMED_VALUE_FLOAT", "LOCAL_POSITION_NED"):
            m = self.latest(t)
            if m is not None:
                best = max(best, m.time_boot_ms / 1000.0)
        return best

    def altitude_m(self) -> float:
        """Altitude above home h = -z [m] (LOCAL_POSITION_NED)."""
        m = self.wait("LOCAL_POSITION_NED", 5.0) if self.latest("LOCAL_POSITION_NED") is None else self.latest("LOCAL_POSITION_NED")
        return -m.z

    def wait_altitude(self, h_m: float, tol_m: float = 0.1, timeout: float = 30.0, since: Optional[int] = None):
        """Waits until LOCAL_POSITION_NED puts h within ``tol_m`` of ``h_m``."""
        return self.wait("LOCAL_POSITION_NED", timeout, lambda m: abs(-m.z - h_m) <= tol_m, since=since)

    def df(self) -> list[float]:
        """The latest DF1..DF4 (observer estimate of lost force per motor, N; negative = lost)."""
        with self._lock:
            return list(self._df)

    def sleep_sim(self, seconds: float, timeout: Optional[float] = None) -> None:
        """Waits until the autopilot clock has advanced by ``seconds``."""
        t0 = self.time_s()
        limit = timeout if timeout is not None else 10.0 + 5.0 * seconds
        self.wait(("ATTITUDE", "NAMED_VALUE_FLOAT"), limit, lambda m: m.time_boot_ms / 1000.0 >= t0 + seconds)

    def set_message_interval(self, message_id: int, hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``hz`` > 0 a rate, 0 the default, < 0 off."""
        us = -1 if hz < 0 else (0 if hz == 0 else 1e6 / hz)
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, us)

    # -- commands --------------------------------------------------------------------------

    def command(self, command: int, *params: float, timeout: float = 3.0, retries: int = 3,
                check: bool = False) -> int:
        """Sends COMMAND_LONG and returns the COMMAND_ACK result (retrying as MAVSDK does);
        with ``check``, raises :class:`GcsError` unless MAV_RESULT_ACCEPTED."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries):
            mark = self.mark()
            self.send("command_long_send", self.target_system, self.target_component, command, attempt, *p)
            try:
                ack = self.wait("COMMAND_ACK", timeout, lambda m: m.command == command, since=mark)
            except GcsError:
                continue
            if check and ack.result != mavlink.MAV_RESULT_ACCEPTED:
                raise GcsError(f"command {command} refused: result {ack.result}; texts {self.statustexts()[-3:]}")
            return ack.result
        raise GcsError(f"no COMMAND_ACK for command {command} after {retries} tries")

    def arm(self, force: bool = False, check: bool = True) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0, check=check)

    def disarm(self, force: bool = False, check: bool = True) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0, check=check)

    def takeoff(self, altitude_m: float = math.nan, check: bool = True) -> int:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home (NaN: the MIS_TAKEOFF_ALT parameter)."""
        return self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude_m,
                            check=check)

    def land(self, check: bool = True) -> int:
        return self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan, check=check)

    def set_mode(self, name: str, check: bool = True) -> int:
        main, sub = MODES[name]
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub,
                            check=check)

    def inject_failure(self, motor: int, fraction: float = 1.0, ramp_s: float = 0.0, check: bool = True) -> int:
        """Loses ``fraction`` of motor ``motor``'s (1..4, 0 all) commanded force, ramped in over
        ``ramp_s``; fraction 1 is FAILURE_TYPE_OFF."""
        kind = FAILURE_TYPE_OFF if fraction >= 1.0 else FAILURE_TYPE_SLOW
        return self.command(mavlink.MAV_CMD_INJECT_FAILURE, FAILURE_UNIT_SYSTEM_MOTOR, kind, motor, fraction,
                            ramp_s, check=check)

    def clear_failure(self, motor: int = 0, check: bool = True) -> int:
        return self.command(mavlink.MAV_CMD_INJECT_FAILURE, FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OK, motor,
                            check=check)

    # -- setpoints -------------------------------------------------------------------------

    def send_position_setpoint(self, altitude_m: float, yaw_rad: float = math.nan) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED: z = -altitude_m (and yaw when given)."""
        mask = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                | mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        if math.isnan(yaw_rad):
            mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
            yaw_rad = 0.0
        self.send("set_position_target_local_ned_send", 0, self.target_system, self.target_component,
                  mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, -altitude_m, 0, 0, 0, 0, 0, 0, yaw_rad, 0)

    def send_attitude_setpoint(self, roll_rad: float, pitch_rad: float, yaw_rad: float, thrust: float = 0.5) -> None:
        """One SET_ATTITUDE_TARGET (body rates ignored)."""
        q = euler_to_quaternion(roll_rad, pitch_rad, yaw_rad)
        mask = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        self.send("set_attitude_target_send", 0, self.target_system, self.target_component, mask, q, 0, 0, 0, thrust)

    def stream_setpoints(self, make: Callable[[], None], rate_hz: float = 20.0) -> None:
        """Calls ``make()`` (e.g. ``lambda: v.send_position_setpoint(3.0)``) at ``rate_hz`` wall
        rate in a background thread until :meth:`stop_setpoints` (OFFBOARD needs a stream)."""
        self.stop_setpoints()
        stop = threading.Event()
        self._setpoint_stop = stop

        def loop():
            while not stop.is_set():
                make()
                stop.wait(1.0 / rate_hz)

        threading.Thread(target=loop, name="ftquad-gcs-setpoints", daemon=True).start()

    def stop_setpoints(self) -> None:
        if self._setpoint_stop is not None:
            self._setpoint_stop.set()
            self._setpoint_stop = None

    # -- parameters ------------------------------------------------------------------------

    def param_get(self, name: str, timeout: float = 2.0, retries: int = 3) -> float:
        """PARAM_REQUEST_READ by name → the PARAM_VALUE's value."""
        for _ in range(retries):
            mark = self.mark()
            self.send("param_request_read_send", self.target_system, self.target_component, name.encode(), -1)
            try:
                return self.wait("PARAM_VALUE", timeout, lambda m: text_of(m.param_id) == name, since=mark).param_value
            except GcsError:
                continue
        raise GcsError(f"no PARAM_VALUE for {name}")

    def param_set(self, name: str, value: float, timeout: float = 2.0, retries: int = 3) -> float:
        """PARAM_SET → the value the autopilot answers with (the old one when it refuses)."""
        for _ in range(retries):
            mark = self.mark()
            self.send("param_set_send", self.target_system, self.target_component, name.encode(), value,
                      mavlink.MAV_PARAM_TYPE_REAL32)
            try:
                return self.wait("PARAM_VALUE", timeout, lambda m: text_of(m.param_id) == name, since=mark).param_value
            except GcsError:
                continue
        raise GcsError(f"no PARAM_VALUE answering PARAM_SET {name}")

    def param_list(self, timeout: float = 5.0) -> dict[str, float]:
        """PARAM_REQUEST_LIST → every parameter (re-asking by index for any that were lost)."""
        mark = self.mark()
        self.send("param_request_list_send", self.target_system, self.target_component)
        first = self.wait("PARAM_VALUE", timeout, since=mark)
        count = first.param_count
        deadline = time.monotonic() + timeout
        values: dict[int, tuple[str, float]] = {}
        while time.monotonic() < deadline:
            for m in self.since(mark, "PARAM_VALUE"):
                values[m.param_index] = (text_of(m.param_id), m.param_value)
            if len(values) >= count:
                break
            time.sleep(0.05)
        for i in range(count):
            if i not in values:
                mark2 = self.mark()
                self.send("param_request_read_send", self.target_system, self.target_component, b"", i)
                m = self.wait("PARAM_VALUE", 2.0, lambda m: m.param_index == i, since=mark2)
                values[i] = (text_of(m.param_id), m.param_value)
        return {name: v for name, v in values.values()}


def _enlarge_receive_buffer(conn, size: int = 8 << 20) -> None:
    """A faster-than-real-time sim sends hundreds of datagrams a second; give the socket room
    for a second or more of them in case this process is slow to read (best effort: capped by
    net.core.rmem_max unless allowed to force it)."""
    sock = getattr(conn, "port", None)
    if not isinstance(sock, socket.socket):
        return
    for opt in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, size)
            return
        except OSError:
            continue


def text_of(field) -> str:
    """A MAVLink char[] field as str (pymavlink gives str or bytes, NUL-padded)."""
    if isinstance(field, bytes):
        field = field.decode(errors="replace")
    return field.rstrip("\x00")


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    """ZYX Euler angles → quaternion (w, x, y, z), body FRD → NED."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def fly_mission(v: Vehicle, altitude_m: float = 2.5, motor: int = 2, fraction: float = 0.3,
                log: Callable[[str], None] = print) -> dict:
    """Take off, hold, inject a loss on ``motor``, watch DFn converge while altitude holds, clear
    it, land and wait for the disarm on touchdown. Returns what was measured."""
    v.wait_heartbeat()
    log(f"connected: mode {v.mode()}, armed {v.armed()}")
    v.arm()
    v.takeoff(altitude_m)
    v.wait_altitude(altitude_m, tol_m=0.05, timeout=60)
    v.wait_mode("ALTCTL", timeout=30)
    v.sleep_sim(2.0)
    log(f"holding at {v.altitude_m():.2f} m, DF = {[round(x, 2) for x in v.df()]}")
    mark = v.mark()
    v.inject_failure(motor, fraction)
    v.sleep_sim(3.0)
    df = v.df()
    alts = [-m.z for m in v.since(mark, "LOCAL_POSITION_NED")]
    texts = [text_of(m.text) for m in v.since(mark, "STATUSTEXT")]
    log(f"after 3 s: DF = {[round(x, 2) for x in df]}, altitude {min(alts):.2f}..{max(alts):.2f} m, texts {texts}")
    v.clear_failure(motor)
    v.sleep_sim(2.0)
    v.land()
    v.wait_disarmed(timeout=60)
    log(f"landed and disarmed at {v.altitude_m():.2f} m")
    return {"df_n": df, "altitude_min_m": min(alts), "altitude_max_m": max(alts), "texts": texts}


if __name__ == "__main__":
    url = sys.argv[1] if len(sys.argv) > 1 else "udpin:127.0.0.1:14550"
    with Vehicle.connect(url) as vehicle:
        fly_mission(vehicle)
