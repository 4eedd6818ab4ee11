"""MAVProxy (PyPI ``MAVProxy``, no GUI modules) against real processes, typed at its ``MAV>``
prompt through stdin as a user would: heartbeat and mode, the parameter list, a parameter set
(and a refused one), arm, take off, a mode change, a motor fault and DF1..DF4, land.

What MAVProxy shows is checked in its own output; what the vehicle did is checked beside it on a
second GCS link with pymavlink (``ftquad_gcs.Vehicle``). The MAVProxy section of
docs/ground-station.md lists the same commands and what does not work (and why).
"""

from __future__ import annotations

import codecs
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import free_udp_port, listen_url
from ftquad_gcs import MODES, Vehicle, mavlink

#: The ``mavproxy.py`` script installed beside this interpreter (tests/python/requirements.txt).
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def custom_mode(name: str) -> int:
    """``HEARTBEAT.custom_mode`` of a PX4 mode: what MAVProxy prints as ``Mode(N)``."""
    main, sub = MODES[name]
    return main << 16 | sub << 24


class MavProxy:
    """``mavproxy.py`` in its own session, commands written to its stdin (read as typed lines;
    EOF quits), everything it prints kept by line (its ``Mode(N)>`` prompt has no newline, so
    it starts the line of whatever is printed next)."""

    def __init__(self, master: str, state_dir: Path, extra: list[str]):
        if not MAVPROXY.exists():
            pytest.fail(f"{MAVPROXY} not found: pip install -r tests/python/requirements.txt")
        state_dir.mkdir(parents=True, exist_ok=True)
        # HOME in the temporary directory: no user ~/.mavinit.scr or ~/.mavproxy/ is read.
        env = dict(os.environ, PYTHONUNBUFFERED="1", HOME=str(state_dir))
        args = [sys.executable, str(MAVPROXY), f"--master={master}", "--mav20",
                f"--state-basedir={state_dir}"] + extra
        self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, bufsize=0, env=env, cwd=state_dir,
                                     start_new_session=True)
        self.state_dir = state_dir
        self.lines: list[str] = []
        #: When each line of :attr:`lines` was read (``time.monotonic()``).
        self.line_times: list[float] = []
        self.last_read = time.monotonic()
        #: The line being printed: the prompt "Mode(N)> " stays here until something follows.
        self.partial = ""
        #: The output position of the line :meth:`expect` last matched (a mode's prompt may share
        #: that line with the text announcing it).
        self.at = 0
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, name="mavproxy-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        fd = self.proc.stdout.fileno()
        while True:
            chunk = os.read(fd, 65536)
            text = decoder.decode(chunk, final=not chunk)
            now = time.monotonic()
            with self._cond:
                *done, self.partial = (self.partial + text).split("\n")
                self.lines.extend(done)
                self.line_times.extend([now] * len(done))
                self.last_read = now
                self._cond.notify_all()
            if not chunk:
                return

    def mark(self) -> int:
        with self._cond:
            return len(self.lines)

    def send(self, command: str) -> int:
        """Types ``command`` at the prompt; returns the output position before it."""
        m = self.mark()
        self.proc.stdin.write(command.encode() + b"\n")
        return m

    def expect(self, pattern: str, timeout: float = 5.0, since: int = 0) -> re.Match:
        """The first output line after ``since`` that ``pattern`` (a regex) is found in
        (:attr:`at` is then that line's position)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            i = since
            while True:
                for k in range(i, len(self.lines) + 1):
                    m = rx.search(self.lines[k] if k < len(self.lines) else self.partial)
                    if m:
                        self.at = k
                        return m
                i = len(self.lines)
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    tail = "\n".join((self.lines + [self.partial])[-40:])
                    raise AssertionError(f"MAVProxy printed no {pattern!r} within {timeout} s; last lines:\n{tail}")
                self._cond.wait(min(left, 0.1))

    def time_at(self, k: int) -> float:
        """When output line ``k`` was read (``time.monotonic()``; for the line still being
        printed, :attr:`partial`, when its last part was)."""
        with self._cond:
            return self.line_times[k] if k < len(self.line_times) else self.last_read

    def output(self, since: int = 0) -> list[str]:
        with self._cond:
            return self.lines[since:] + ([self.partial] if self.partial else [])

    def stop(self, timeout: float = 5.0) -> int | None:
        """EOF on stdin (MAVProxy exits as at the end of a piped script), then SIGTERM, then
        SIGKILL of its process group."""
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        kills = [lambda: None, lambda: os.kill(self.proc.pid, signal.SIGTERM),
                 lambda: os.killpg(self.proc.pid, signal.SIGKILL)]
        for kill in kills:
            if self.proc.poll() is None:
                try:
                    kill()
                except ProcessLookupError:
                    pass
            try:
                self.proc.wait(timeout)
                break
            except subprocess.TimeoutExpired:
                continue
        self._reader.join(timeout=2)
        return self.proc.returncode


@pytest.fixture
def mavproxy_and_vehicle(start_sim, tmp_path):
    """``sil up`` with two GCS links: MAVProxy listens on one, a pymavlink ground station on the
    other; both stopped (by PID) at teardown."""
    mp_url, gcs_url = (f"udpout:127.0.0.1:{free_udp_port()}" for _ in range(2))
    sim = start_sim([mp_url, gcs_url])
    v = Vehicle.connect(listen_url(gcs_url))
    mp = None
    try:
        v.wait_heartbeat(timeout=20)
        v.wait("SYS_STATUS", 20, lambda m: m.onboard_control_sensors_health & 1)
        # MAVProxy's defaults: it first asks for the parameters over MAVFTP, which the
        # autopilot answers with a NAK (no file service), then falls back to PARAM_REQUEST_LIST.
        mp = MavProxy(listen_url(mp_url), tmp_path / "mavproxy", [])
        yield mp, v
    finally:
        if mp is not None:
            mp.stop()
            # What a user would have seen at the prompt, for a failing run.
            (tmp_path / "mavproxy" / "transcript.txt").write_text("\n".join(mp.output()) + "\n")
        v.close()
        assert sim.alive(), f"sil up died:\n{sim.log()}"


def named_values(lines: list[str]) -> dict[str, float]:
    """``status NAMED_VALUE_FLOAT*`` lines → {name: value} (the latest of each name)."""
    out = {}
    for line in lines:
        m = re.search(r"NAMED_VALUE_FLOAT \{time_boot_ms : \d+, name : (\w+), value : (\S+)\}", line)
        if m:
            out[m.group(1)] = float(m.group(2))
    return out


def test_mavproxy_connects_fetches_params_arms_flies_shows_df_and_lands(mavproxy_and_vehicle):
    mp, v = mavproxy_and_vehicle

    # Heartbeat and mode. The heartbeat says MAV_AUTOPILOT_GENERIC (docs/interface.md), and pymavlink
    # names PX4 modes only for MAV_AUTOPILOT_PX4: MAVProxy prints the number, ALTCTL = 2 << 16.
    mp.expect(r"Detected vehicle 1:1 on link 0", timeout=15)
    detected = mp.time_at(mp.at)
    mp.expect(r"online system 1")
    mp.expect(rf"Mode Mode\({custom_mode('ALTCTL')}\)")
    # No geofence is reported as absent and healthy: MAVProxy's fence module stays quiet (with
    # the health bit clear it said "fence breach" on every connect).
    m = mp.send("status HEARTBEAT")
    mp.expect(rf"HEARTBEAT \{{type : 2, autopilot : 0, base_mode : 1, custom_mode : {custom_mode('ALTCTL')},",
              since=m)

    # The parameter list: MAVProxy fetches it on connect; it holds as many as the autopilot
    # lists on the other link.
    count = int(mp.expect(r"Received (\d+) parameters", timeout=10).group(1))
    assert not [line for line in mp.output() if "fence breach" in line], mp.output()
    took = mp.time_at(mp.at) - detected
    assert count == len(v.param_list()) > 40, count
    # MAVFTP first: its OpenFileRO of @PARAM/param.pck got the autopilot's NAK (FileNotFound)
    # and the message protocol took over at once. Measured 1.45-1.64 s from "Detected vehicle"
    # to "Received N parameters" (8 runs; the extra ~1 s over `set param_ftp false`, 0.49 s,
    # is MAVProxy's 1 Hz fetch check after the FTP callback fails). Before the NAK it waited
    # for its FTP timeout: 11.4 s after starting MAVProxy (measured then; 2.4-2.5 s now).
    open_ro, nak = ftp_param_exchange(mp)
    assert open_ro.startswith(b"@PARAM/param.pck"), open_ro
    assert nak == {"opcode": 129, "req_opcode": 4, "size": 1, "error": 10}, nak
    assert took < 5.0, f"parameters {took:.2f} s after connecting (FTP fallback too slow?)"
    m = mp.send("param show DOBC_EN")
    mp.expect(r"DOBC_EN\s+1\.0\b", since=m)

    # A set: the vehicle has it (seen on the other link), MAVProxy reads it back by name.
    mark = v.mark()
    mp.send("param set MIS_TAKEOFF_ALT 3.0")
    v.wait("PARAM_VALUE", 5, lambda p: p.param_id == "MIS_TAKEOFF_ALT" and p.param_value == 3.0, since=mark)
    assert v.param_get("MIS_TAKEOFF_ALT") == 3.0
    m = mp.send("param fetch MIS_TAKEOFF_ALT")
    mp.expect(r"MIS_TAKEOFF_ALT = 3\.0000000", since=m)

    # Arm.
    m = mp.send("arm throttle")
    mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", since=m)
    mp.expect(r"^ARMED$|> ARMED$", since=m)
    v.wait_armed(timeout=5)

    # Take off: `takeoff 0` sends MAV_CMD_NAV_TAKEOFF with param7 = 0, i.e. MIS_TAKEOFF_ALT,
    # the 3.0 m set above (the set was felt).
    mark = v.mark()
    m = mp.send("takeoff 0")
    mp.expect(r"Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED", since=m)
    mp.expect(r"AP: mode AUTO\.TAKEOFF", since=m)
    # The mode as MAVProxy shows it: its prompt "Mode(N)>" (and a "Mode Mode(N)" line, not
    # always printed for a mode that lasts under a second, as this climb does at --speed 5).
    mp.expect(rf"Mode\({custom_mode('AUTO.TAKEOFF')}\)", since=mp.at)
    mp.expect(r"AP: takeoff complete", timeout=15, since=m)
    mp.expect(r"AP: mode ALTCTL", since=mp.at)
    mp.expect(rf"Mode\({custom_mode('ALTCTL')}\)", since=mp.at)
    v.wait_altitude(3.0, tol_m=0.02, timeout=15, since=mark)
    m = mp.send("status LOCAL_POSITION_NED")
    z = float(mp.expect(r"LOCAL_POSITION_NED \{time_boot_ms : \d+, x : \S+, y : \S+, z : (\S+),", since=m).group(1))
    # The shaper ends the climb within 0.02 m of the target (test_mission.py measures 2.5 m to
    # within 0.02 m); the MAVProxy sample is the latest at 10 Hz.
    assert abs(-z - 3.0) < 0.02, z

    # Modes: `mode NAME` uses ArduCopter's table for a generic quadrotor, so PX4 names are
    # unknown to it and a number is sent as param2 of DO_SET_MODE (the main mode): both fail.
    # `long MAV_CMD_DO_SET_MODE 1 MAIN SUB` works.
    m = mp.send("mode ALTCTL")
    mp.expect(r"Unknown mode ALTCTL", since=m)
    m = mp.send(f"mode {custom_mode('AUTO.LOITER')}")
    mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: DENIED", since=m)
    main, sub = MODES["AUTO.LOITER"]
    m = mp.send(f"long MAV_CMD_DO_SET_MODE 1 {main} {sub}")
    mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", since=m)
    mp.expect(r"AP: mode AUTO\.LOITER", since=m)
    mp.expect(rf"Mode\({custom_mode('AUTO.LOITER')}\)", since=mp.at)
    v.wait_mode("AUTO.LOITER", timeout=5)

    # A 30 % loss on motor 2 and the observer's DF1..DF4, as MAVProxy holds them.
    m = mp.send("long MAV_CMD_INJECT_FAILURE 101 5 2 0.3 0")
    mp.expect(r"Got COMMAND_ACK: INJECT_FAILURE: ACCEPTED", since=m)
    mp.expect(r"AP: motor 2: thrust loss \d+ %", timeout=5, since=m)
    v.sleep_sim(3.0)
    m = mp.send("status NAMED_VALUE_FLOAT*")
    mp.expect(r"name : DF4,", since=m)
    df = named_values(mp.output(m))
    assert sorted(df) == ["DF1", "DF2", "DF3", "DF4"], mp.output(m)
    # The fault was felt: DF2 -> -0.3 x F_hover / 0.7 = -2.10 N (measured -2.104 N after 3 s,
    # test_mission.py); the healthy motors' estimates stay at zero (measured |DF| < 1e-5 N).
    assert abs(df["DF2"] - (-0.3 * 2.0 * 9.81 / 4.0 / 0.7)) < 0.05, df
    assert all(abs(df[k]) < 0.05 for k in ("DF1", "DF3", "DF4")), df
    # What MAVProxy holds is what the vehicle sends (the other link, sampled a moment apart).
    assert all(abs(a - b) < 0.05 for a, b in zip((df[k] for k in ("DF1", "DF2", "DF3", "DF4")), v.df())), (df, v.df())
    m = mp.send("long MAV_CMD_INJECT_FAILURE 101 0 2")
    mp.expect(r"Got COMMAND_ACK: INJECT_FAILURE: ACCEPTED", since=m)
    mp.expect(r"AP: motor 2: thrust recovered", timeout=10, since=m)

    # Land: MAVProxy's `land` sends ArduPilot's DO_LAND_START (unsupported here); NAV_LAND lands
    # and the vehicle disarms on touchdown.
    m = mp.send("land")
    mp.expect(r"Got COMMAND_ACK: DO_LAND_START: UNSUPPORTED", since=m)
    mark = v.mark()
    m = mp.send("long MAV_CMD_NAV_LAND")
    mp.expect(r"Got COMMAND_ACK: NAV_LAND: ACCEPTED", since=m)
    mp.expect(r"AP: mode AUTO\.LAND", since=m)
    mp.expect(rf"Mode\({custom_mode('AUTO.LAND')}\)", since=mp.at)
    mp.expect(r"AP: touchdown", timeout=20, since=m)
    mp.expect(r"AP: landed, disarmed", timeout=10, since=m)
    mp.expect(r"DISARMED", since=mp.at)
    v.wait_disarmed(timeout=5, since=mark)
    assert v.altitude_m() < 0.05
    v.wait("EXTENDED_SYS_STATE", 5, lambda e: e.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND)

    # MAVProxy kept up with the default streams at --speed 5 (about 1000 frames/s) and saw no
    # gap in the sequence numbers (measured: 0 lost of about 10 000); its commands are sent
    # once, without retries, so a loss would have shown above as a missing ACK.
    packets, lost = link_counts(mp)
    assert packets > 2000 and lost == 0, (packets, lost)


def ftp_param_exchange(mp: MavProxy, timeout: float = 5.0) -> tuple[bytes, dict[str, int]]:
    """From MAVProxy's own ``mav.tlog``: the file name of its first FTP OpenFileRO and the
    autopilot's answer to it (opcode, req_opcode, size, data[0]), matched by sequence number."""
    from pymavlink import mavutil

    deadline = time.monotonic() + timeout
    while True:
        request = answer = None
        log = mavutil.mavlink_connection(str(mp.state_dir / "mav.tlog"))
        try:
            while (m := log.recv_match(type="FILE_TRANSFER_PROTOCOL")) is not None:
                p = bytes(m.payload)
                seq, opcode, size, req_opcode = int.from_bytes(p[0:2], "little"), p[3], p[4], p[5]
                if request is None and m.get_srcSystem() != 1 and opcode == 4:
                    request = (seq, p[12:12 + size])
                elif request is not None and m.get_srcSystem() == 1 and seq == (request[0] + 1) % 65536:
                    answer = {"opcode": opcode, "req_opcode": req_opcode, "size": size, "error": p[12]}
                    break
        finally:
            log.close()
        if answer is not None:
            return request[1], answer
        if time.monotonic() > deadline:
            raise AssertionError(f"no FTP OpenFileRO and answer in MAVProxy's tlog: {request}")
        time.sleep(0.2)


def link_counts(mp: MavProxy) -> tuple[int, int]:
    """MAVProxy's ``link`` command: (frames received, frames it counts as lost from gaps in
    the sequence numbers) on its one link."""
    m = mp.send("link")
    link = mp.expect(r"link 1 OK \((\d+) packets, \d+ bytes, \S+ delay, (\d+) lost", since=m)
    return int(link.group(1)), int(link.group(2))


def test_mavproxy_refused_param_set_and_frame_order(mavproxy_and_vehicle):
    mp, v = mavproxy_and_vehicle
    mp.expect(r"Received \d+ parameters", timeout=15)

    # A refused set: the autopilot answers the old value and says why; MAVProxy retries (3
    # tries, 1 s apart on the wall clock) and then gives up, naming the value it got back.
    a2 = v.param_get("DOBC_A2")
    m = mp.send("param set DOBC_A2 1000000")
    mp.expect(r"AP: DOBC_A2=1000000 refused: outside \[0\.1, 500\]", since=m)
    mp.expect(rf"Failed to set DOBC_A2 to 1000000 \(invalid returned value {re.escape(str(a2))}\)", timeout=10,
              since=m)
    assert v.param_get("DOBC_A2") == a2
    m = mp.send("param show DOBC_A2")
    mp.expect(rf"DOBC_A2\s+{re.escape(str(a2))}\b", since=m)

    # Frame order on the wire: the refusal's PARAM_VALUE (in the datagram for the asking peer)
    # and its STATUSTEXT (link-wide) must arrive in sequence order. Before the hub sent the
    # other datagram first, the answer was overtaken and MAVProxy counted 256 frames "lost" per
    # refusal (768 for its 3 tries, in every run); since then 0.
    packets, lost = link_counts(mp)
    assert packets > 500, packets
    assert lost == 0, (packets, lost)


def test_mavproxy_wp_load_then_mission_start_flies_the_square(mavproxy_and_vehicle):
    """``wp load scenarios/square.waypoints`` (QGC WPL 110, as MAVProxy writes it), ``arm
    throttle``, then the mission started with MAV_CMD_MISSION_START, a 30 % loss of motor 1
    injected on the way: every item reached, landed at home, disarmed. (``mode AUTO`` is ArduCopter's number 3 for a generic autopilot, which
    PX4's numbering reads as POSCTL: docs/ground-station.md.)"""
    mp, v = mavproxy_and_vehicle
    mp.expect(r"Detected vehicle 1:1 on link 0", timeout=15)
    mp.expect(r"Received (\d+) parameters", timeout=20)
    wpl = Path(__file__).resolve().parents[2] / "scenarios" / "square.waypoints"
    m = mp.send(f"wp load {wpl}")
    mp.expect(r"Loaded (\d+) waypoints", timeout=10, since=m)
    mp.expect(r"Sent all (\d+) waypoints", timeout=20, since=m)
    cur = v.wait("MISSION_CURRENT", 10, lambda c: c.total > 0)
    m = mp.send("arm throttle")
    mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", since=m)
    mark = v.mark()
    m = mp.send("long MAV_CMD_MISSION_START")
    mp.expect(r"Got COMMAND_ACK: MISSION_START: ACCEPTED", since=m)
    mp.expect(rf"Mode\({custom_mode('AUTO.MISSION')}\)", since=m)
    # On the second side (item 4 of MAVProxy's numbering, which counts the home row): 30 % of
    # motor 1 lost; the detector's STATUSTEXT shows it was felt.
    mp.expect(r"AP: mission: item 4", timeout=60, since=m)
    f = mp.send("long MAV_CMD_INJECT_FAILURE 101 5 1 0.3 0")
    mp.expect(r"Got COMMAND_ACK: INJECT_FAILURE: ACCEPTED", since=f)
    mp.expect(r"AP: motor 1: thrust loss \d+ %", timeout=10, since=f)
    mp.expect(r"AP: mission complete", timeout=120, since=m)
    mp.expect(r"AP: landed, disarmed", timeout=30, since=m)
    v.wait_disarmed(timeout=10, since=mark)
    reached = [r.seq for r in v.since(mark, "MISSION_ITEM_REACHED")]
    assert reached == list(range(cur.total)), (reached, cur.total)
    p = v.latest("LOCAL_POSITION_NED")
    assert math.hypot(p.x, p.y) < 0.5, (p.x, p.y)
