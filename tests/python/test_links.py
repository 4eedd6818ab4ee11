"""GCS links: stream rates on the autopilot clock and SET_MESSAGE_INTERVAL, a udpin link serving
two peers, and the .tlog of a link read back by pymavlink and mavlogdump.py."""

import os
import subprocess
import sys
import time
from pathlib import Path

from conftest import SPEED, free_udp_port
from ftquad_gcs import Vehicle, mavlink

ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
NAMED_VALUE_FLOAT = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT


def sim_rate_hz(msgs) -> float:
    """Rate of messages on the autopilot clock (their time_boot_ms)."""
    t = [m.time_boot_ms / 1000.0 for m in msgs]
    assert len(t) >= 3, len(t)
    return (len(t) - 1) / (t[-1] - t[0])


def window(v: Vehicle, types, sim_s: float):
    m = v.mark()
    v.sleep_sim(sim_s)
    return v.since(m, types)


def test_default_rates_and_set_message_interval(vehicle):
    v = vehicle
    v.sleep_sim(0.5)
    # Defaults (docs/ground-station.md): ATTITUDE 20 Hz, DF1..DF4 50 Hz each, on the autopilot
    # clock; the lockstep runs at SPEED x real time, so the wall rate is SPEED times that.
    t0 = time.monotonic()
    msgs = window(v, "ATTITUDE", 4.0)
    wall = time.monotonic() - t0
    assert abs(sim_rate_hz(msgs) - 20.0) < 0.5, sim_rate_hz(msgs)
    assert len(msgs) / wall > 0.5 * SPEED * 20.0, "times in messages are sim time, not wall time"
    df2 = [m for m in window(v, "NAMED_VALUE_FLOAT", 2.0) if m.name == "DF2"]
    assert abs(sim_rate_hz(df2) - 50.0) < 1.0, sim_rate_hz(df2)

    assert v.set_message_interval(ATTITUDE, 100.0) == mavlink.MAV_RESULT_ACCEPTED
    v.sleep_sim(0.2)
    assert abs(sim_rate_hz(window(v, "ATTITUDE", 2.0)) - 100.0) < 2.0
    # Off (-1), then back to the default (0).
    assert v.set_message_interval(NAMED_VALUE_FLOAT, -1) == mavlink.MAV_RESULT_ACCEPTED
    v.sleep_sim(0.2)
    assert window(v, "NAMED_VALUE_FLOAT", 1.0) == []
    assert v.set_message_interval(NAMED_VALUE_FLOAT, 0) == mavlink.MAV_RESULT_ACCEPTED
    v.sleep_sim(0.2)
    df1 = [m for m in window(v, "NAMED_VALUE_FLOAT", 2.0) if m.name == "DF1"]
    assert abs(sim_rate_hz(df1) - 50.0) < 1.0
    # MESSAGE_INTERVAL answers what is in force.
    m = v.mark()
    v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL, ATTITUDE)
    assert v.wait("MESSAGE_INTERVAL", 3, since=m).interval_us == 10_000


def test_udpin_link_serves_every_peer_that_has_spoken(start_sim):
    port = free_udp_port()
    sim = start_sim([f"udpin:127.0.0.1:{port}"])
    # Two ground stations talk to the same udpin link (each heartbeats at 1 Hz).
    with Vehicle.connect(f"udpout:127.0.0.1:{port}") as a, Vehicle.connect(f"udpout:127.0.0.1:{port}") as b:
        for v in (a, b):
            v.wait_heartbeat(timeout=20)
            v.wait("ATTITUDE", 5)
            v.wait("NAMED_VALUE_FLOAT", 5)
        # Both keep getting telemetry, not only the latest sender.
        ma, mb = a.mark(), b.mark()
        a.sleep_sim(2.0)
        na, nb = len(a.since(ma, "ATTITUDE")), len(b.since(mb, "ATTITUDE"))
        assert na >= 30 and nb >= 30, (na, nb)
        # An answer goes to the peer that asked.
        ma, mb = a.mark(), b.mark()
        assert a.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        a.sleep_sim(1.0)
        assert a.since(ma, "AUTOPILOT_VERSION") and not b.since(mb, "AUTOPILOT_VERSION")
    assert sim.alive()


def test_tlog_of_a_link_reads_back_with_pymavlink_and_mavlogdump(start_sim):
    port = free_udp_port()
    started = time.time()
    sim = start_sim([f"udpout:127.0.0.1:{port}"])
    with Vehicle.connect(f"udpin:127.0.0.1:{port}") as v:
        v.wait_heartbeat(timeout=20)
        v.arm()
        v.param_set("DOBC_A4", 11.0)
        v.sleep_sim(1.0)
    assert sim.stop() == 0
    tlogs = sorted(Path(sim.log_dir).glob("*.tlog"))
    assert [p.name for p in tlogs] == [f"gcs0-udpout-{port}.tlog"]

    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlogs[0]))
    seen, sent_by_us, stamps = {}, set(), []
    while True:
        m = log.recv_match()
        if m is None:
            break
        seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
        stamps.append(m._timestamp)
        if m.get_srcSystem() == 255:
            sent_by_us.add(m.get_type())
    # Both directions: what the autopilot sent and what the ground station sent.
    for t in ("HEARTBEAT", "ATTITUDE", "NAMED_VALUE_FLOAT", "COMMAND_ACK", "PARAM_VALUE", "SYS_STATUS"):
        assert seen.get(t), (t, seen)
    assert {"HEARTBEAT", "COMMAND_LONG", "PARAM_SET"} <= sent_by_us, sent_by_us
    assert seen.get("BAD_DATA", 0) == 0
    # Unix-time stamps of the wall clock, in order.
    assert started - 1 <= stamps[0] <= stamps[-1] <= time.time() + 1
    assert all(a <= b for a, b in zip(stamps, stamps[1:]))

    dump = Path(sys.executable).with_name("mavlogdump.py")
    out = subprocess.run([sys.executable, str(dump), "--types", "COMMAND_ACK", str(tlogs[0])],
                         capture_output=True, text=True, timeout=60, env={**os.environ, "MAVLINK20": "1"})
    assert out.returncode == 0, out.stderr
    assert "COMMAND_ACK" in out.stdout and "MAV_CMD_COMPONENT_ARM_DISARM" in out.stdout or "command : 400" in out.stdout


def pids_of(log: str) -> list[int]:
    """The children's PIDs from sil up's start-up lines."""
    import re
    m = re.search(r"\(pid (\d+)\), autopilot pid (\d+)", log)
    assert m, log
    return [int(m.group(1)), int(m.group(2))]


def test_sil_up_stops_both_processes_on_sigint_and_sigterm(start_sim):
    import signal
    for sig in (signal.SIGINT, signal.SIGTERM):
        port = free_udp_port()
        sim = start_sim([f"udpout:127.0.0.1:{port}"])
        with Vehicle.connect(f"udpin:127.0.0.1:{port}") as v:
            v.wait_heartbeat(timeout=20)
        pids = pids_of(sim.log())
        os.kill(sim.proc.pid, sig)
        assert sim.proc.wait(10) == 0, sim.log()
        for pid in pids:
            try:
                os.kill(pid, 0)
                alive = not Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
            except (ProcessLookupError, FileNotFoundError):
                alive = False
            assert not alive, f"{sig!r}: pid {pid} still running"
        assert "Signal" in (Path(sim.log_dir) / "autopilot.log").read_text(), "the autopilot stopped on its signal"
