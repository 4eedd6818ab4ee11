"""MAVLink 2 signing with pymavlink's ``setup_signing`` on the other end (docs/reliability.md).

``sil up --signing-key FILE``: every frame the autopilot sends verifies with the key; commands,
setpoints and parameter writes that are unsigned, signed with another key, or replayed get no
answer and have no effect; signed ones work. The autopilot's counters say what it refused.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from conftest import free_udp_port  # noqa: E402
from ftquad_gcs import _enlarge_receive_buffer  # noqa: E402

KEY = bytes.fromhex("00112233445566778899aabbccddeeff0123456789abcdeffedcba9876543210")
OTHER_KEY = bytes(32)

ARM = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def connect(port: int, key: bytes, source_system: int = 255, link_id: int = 0):
    """A pymavlink ground station listening on ``port``, signing with ``key`` and counting what
    it refuses (unsigned frames are refused, not accepted by a callback)."""
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=source_system,
                                      source_component=190)
    conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: False,
                       link_id=link_id)
    _enlarge_receive_buffer(conn)  # telemetry at 5x must not overflow it while we look away
    return conn


def drain(conn) -> None:
    seen = conn.__dict__.setdefault("seen", [])
    while (m := conn.recv_match(blocking=False)) is not None:
        seen.append(m)


def recv(conn, type_: str, timeout: float, cond=lambda m: True):
    """The next message of ``type_`` satisfying ``cond`` within ``timeout``; every message read
    on the way is kept in ``conn.seen``."""
    seen = conn.__dict__.setdefault("seen", [])
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = conn.recv_match(blocking=True, timeout=max(0.01, end - time.monotonic()))
        if m is None:
            continue
        seen.append(m)
        if m.get_type() == type_ and cond(m):
            return m
    return None


def command_ack(conn, command: int, params, timeout: float = 1.0):
    conn.mav.command_long_send(1, 1, command, 0, *params)
    m = recv(conn, "COMMAND_ACK", timeout, lambda m: m.command == command)
    return None if m is None else m.result


def send_raw_from(vehicle, buf: bytes) -> None:
    """Sends ``buf`` to the vehicle from a fresh socket (an attacker replaying a capture)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(buf, vehicle)


def test_a_signed_vehicle_talks_only_to_a_ground_station_with_its_key(start_sim, tmp_path):
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex() + "\n")
    port = free_udp_port()
    sim = start_sim([f"udpout:127.0.0.1:{port}"], extra=["--signing-key", str(key_file)])
    gcs = connect(port, KEY)
    try:
        hb = recv(gcs, "HEARTBEAT", 20)
        assert hb is not None, f"no heartbeat verified with the key; sil up said:\n{sim.log()}"
        assert hb.get_signed()
        assert recv(gcs, "SYS_STATUS", 20, lambda m: m.onboard_control_sensors_health & 1), sim.log()
        vehicle = next(iter(gcs.clients))  # the autopilot's GCS-link address, learnt by pymavlink

        # Everything the autopilot sent so far verified: no bad signature, no unsigned frame.
        time.sleep(1.0)
        drain(gcs)
        signing = gcs.mav.signing
        assert signing.goodsig_count > 50, vars(signing)
        assert signing.badsig_count == 0 and signing.reject_count == 0, vars(signing)

        # Unsigned: an arm command and a parameter write (from another socket, as any host on
        # the network could) get no answer and no effect.
        plain = mavutil.mavlink_connection(f"udpout:{vehicle[0]}:{vehicle[1]}", source_system=254,
                                           source_component=190)
        plain.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        plain.mav.param_set_send(1, 1, b"MPC_LAND_SPEED", 0.9, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        plain.mav.set_position_target_local_ned_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1011,
                                                     0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
        assert recv(plain, "COMMAND_ACK", 1.0) is None, "an unsigned command was answered"

        # Signed with another key: the same.
        other = mavutil.mavlink_connection(f"udpout:{vehicle[0]}:{vehicle[1]}", source_system=253,
                                           source_component=190)
        other.setup_signing(OTHER_KEY, sign_outgoing=True, link_id=0)
        other.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert recv(other, "COMMAND_ACK", 1.0) is None, "a command signed with another key was answered"

        # The parameter is as it was (read back over the signed link).
        drain(gcs)
        gcs.mav.param_request_read_send(1, 1, b"MPC_LAND_SPEED", -1)
        pv = recv(gcs, "PARAM_VALUE", 3, lambda m: m.param_id == "MPC_LAND_SPEED")
        assert pv is not None and abs(pv.param_value - 0.9) > 1e-6, pv

        # Signed: arm works. The signed frame is captured as it goes out ...
        msg = gcs.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        captured = msg.pack(gcs.mav)
        gcs.write(captured)
        ack = recv(gcs, "COMMAND_ACK", 3, lambda m: m.command == ARM)
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED, ack
        assert command_ack(gcs, ARM, (0, 0, 0, 0, 0, 0, 0), 3) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        # ... and replayed, from the ground station's own socket and from another one: refused.
        drain(gcs)
        gcs.write(captured)
        send_raw_from(vehicle, captured)
        assert recv(gcs, "COMMAND_ACK", 1.0, lambda m: m.command == ARM) is None, "a replay was answered"
        hb = recv(gcs, "HEARTBEAT", 3)
        assert hb is not None and not (hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED), "the replay armed it"

        # Counted by reason, in telemetry (sent within a second of a change).
        recv(gcs, "NAMED_VALUE_INT", 2.5, lambda m: m.name == "RX_SIGFAIL" and m.value >= 6)
        fails = [m.value for m in gcs.seen if m.get_type() == "NAMED_VALUE_INT" and m.name == "RX_SIGFAIL"]
        assert fails and max(fails) >= 6, fails
    finally:
        gcs.close()
    sim.stop()
    log = (sim.log_dir / "autopilot.log").read_text(errors="replace") if (sim.log_dir / "autopilot.log").exists() else sim.log()
    line = [l for l in log.splitlines() if "GCS links rx:" in l]
    assert line, log[-2000:]
    counts = {part.split(" ", 1)[1]: int(part.split(" ", 1)[0]) for part in line[-1].split("; ")[1].split(", ")
              if part.split(" ", 1)[0].isdigit()}
    assert counts.get("unsigned", 0) >= 3 and counts.get("bad signature", 0) >= 1 and counts.get("replayed", 0) >= 2, line[-1]
