"""Every command gets a COMMAND_ACK: accepted, denied with a reason, or unsupported; frames for
other systems are ignored; broadcast is accepted."""

import math
import time
import zlib

import pytest

from conftest import free_udp_port
from ftquad_gcs import MODES, Vehicle, mavlink, text_of

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED


def test_commands_on_the_ground_are_answered_and_refusals_say_why(vehicle):
    v = vehicle
    # Takeoff and land need the motors armed: denied, with the reason in a STATUSTEXT.
    m = v.mark()
    assert v.takeoff(3.0, check=False) == DENIED
    assert "refused: not armed" in v.wait_statustext("not armed", since=m)
    assert v.land(check=False) == DENIED
    # Bad parameters are denied (and say so); the vehicle does not move.
    m = v.mark()
    assert v.takeoff(-5.0, check=False) == DENIED
    assert "NAV_TAKEOFF" in v.wait_statustext("param7", since=m)
    assert v.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.5) == DENIED
    assert v.command(mavlink.MAV_CMD_DO_SET_MODE, 0, 6, 0) == DENIED, "custom-mode flag missing"
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9, 0) == DENIED
    assert "mode 9/0 is not supported" in v.wait_statustext("not supported", since=m)
    # OFFBOARD needs a setpoint stream first (as PX4).
    m = v.mark()
    assert v.set_mode("OFFBOARD", check=False) == DENIED
    v.wait_statustext("no offboard setpoint stream", since=m)
    # Modes that exist are accepted, and the heartbeat follows.
    m = v.mark()
    assert v.set_mode("AUTO.LOITER") == ACCEPTED
    v.wait_mode("AUTO.LOITER", since=m, timeout=5)
    assert v.set_mode("ALTCTL") == ACCEPTED

    # Message requests and intervals.
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    av = v.wait("AUTOPILOT_VERSION", 5, since=m)
    for cap in ("MAVLINK2", "COMMAND_INT", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "PARAM_ENCODE_C_CAST"):
        assert av.capabilities & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{cap}"), cap
    assert av.capabilities & 2, "PARAM_FLOAT"
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == ACCEPTED
    home = v.wait("HOME_POSITION", 5, since=m)
    # Home is PX4 SITL's (docs/ground-station.md).
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
    assert v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 12345) == DENIED
    assert v.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 100_000) == ACCEPTED
    assert v.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000) == DENIED
    assert v.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -7) == DENIED

    # Failure injection is forwarded to the plant and its answer relayed.
    assert v.clear_failure(motor=1) == ACCEPTED
    assert v.inject_failure(motor=7, fraction=0.3, check=False) == DENIED
    assert v.command(mavlink.MAV_CMD_INJECT_FAILURE, 101, mavlink.FAILURE_TYPE_SLOW, 1, 1.5) == DENIED, "fraction > 1"
    assert v.command(mavlink.MAV_CMD_INJECT_FAILURE, 0, 1, 1) == UNSUPPORTED, "only motors are simulated"

    # Commands the autopilot does not implement.
    for cmd in (mavlink.MAV_CMD_DO_SET_SERVO, mavlink.MAV_CMD_DO_MOTOR_TEST,
                mavlink.MAV_CMD_PREFLIGHT_CALIBRATION, mavlink.MAV_CMD_DO_SET_ROI_LOCATION):
        assert v.command(cmd, 0, 0, 0, 0, 0, 0, 0) == UNSUPPORTED, cmd
    # A command id MAVLink's common dialect does not define (the Rust decoder cannot name it):
    # still answered, by number.
    assert v.command(42_999) == UNSUPPORTED

    # Arm, disarm.
    m = v.mark()
    assert v.arm() == ACCEPTED
    v.wait_armed(True, since=m, timeout=5)
    m = v.mark()
    assert v.disarm() == ACCEPTED
    v.wait_armed(False, since=m, timeout=5)


def test_command_int_broadcast_and_other_targets(vehicle):
    v = vehicle
    # COMMAND_INT is handled like COMMAND_LONG.
    m = v.mark()
    v.send("command_int_send", 1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0,
           0, 0, 0, math.nan, 0, 0, 3.0)
    ack = v.wait("COMMAND_ACK", 3, lambda a: a.command == mavlink.MAV_CMD_NAV_TAKEOFF, since=m)
    assert ack.result == DENIED  # disarmed
    # Broadcast (target component 0, as pymavlink sends by default) is accepted.
    m = v.mark()
    v.send("command_long_send", 1, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
           0, 0, 0, 0, 0, 0)
    v.wait("AUTOPILOT_VERSION", 3, since=m)
    # Frames for another system or component are ignored: no answer, nothing happens.
    m = v.mark()
    v.send("command_long_send", 2, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    v.send("command_long_send", 1, 154, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    v.sleep_sim(2.0)
    assert not [a for a in v.since(m, "COMMAND_ACK") if a.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert not v.armed()


def test_mission_protocol_empty_lists_and_refused_fence_upload(vehicle):
    """What QGroundControl and MAVProxy do on connect (download the mission, fence and rally
    lists) gets an answer: each list is empty. A fence upload is refused at once with
    MAV_MISSION_UNSUPPORTED and a STATUSTEXT, and no item is requested (missions:
    test_mission_protocol.py)."""
    v = vehicle
    for mission_type in (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE,
                         mavlink.MAV_MISSION_TYPE_RALLY):
        m = v.mark()
        v.send("mission_request_list_send", 1, 1, mission_type)
        count = v.wait("MISSION_COUNT", 3, since=m)
        assert (count.count, count.mission_type) == (0, mission_type)
    m = v.mark()
    v.send("mission_count_send", 1, 1, 2, mavlink.MAV_MISSION_TYPE_FENCE)
    ack = v.wait("MISSION_ACK", 3, since=m)
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED
    assert "no mission storage" in v.wait_statustext("mission upload refused", since=m)
    assert not v.since(m, "MISSION_REQUEST_INT") and not v.since(m, "MISSION_REQUEST")
    m = v.mark()
    v.send("mission_clear_all_send", 1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    assert v.wait("MISSION_ACK", 3, since=m).type == mavlink.MAV_MISSION_ACCEPTED


def test_a_refusal_longer_than_one_statustext_arrives_whole(vehicle):
    """STATUSTEXT holds 50 bytes; a longer text goes as MAVLink 2 chunks sharing an id (as
    QGroundControl reassembles them). This 53-byte refusal used to arrive cut at "...is not fin"."""
    v = vehicle
    m = v.mark()
    v.send("set_attitude_target_send", 0, 1, 1, 0, [math.nan, 0, 0, 0], 0, 0, 0, 0.5)
    text = v.wait_statustext("is not finite", since=m)
    assert text == "SET_ATTITUDE_TARGET refused: q[0] = NaN is not finite"
    chunks = v.since(m, "STATUSTEXT")
    assert len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert [c.chunk_seq for c in chunks] == [0, 1]


def params_file(values: dict) -> str:
    """A parameter file as the autopilot writes it (fcs::params::ParamStore::to_text)."""
    body = "# ftquad parameters v1\n" + "".join(f"{k} {v}\n" for k, v in values.items())
    return body + f"# crc32 {zlib.crc32(body.encode()):08x}\n"


def test_prearm_refusal_says_why(start_sim, tmp_path):
    # Parameters valid one by one but inconsistent together (the shaper's tilt limit above
    # the failsafe's): the GCS refuses such a PARAM_SET, so write the file directly.
    params = tmp_path / "bad-params.txt"
    params.write_text(params_file({"MPC_TILTMAX_AIR": 1.2, "FS_TILT_MAX": 1.0}))
    port = free_udp_port()
    start_sim([f"udpout:127.0.0.1:{port}"], params=params)
    with Vehicle.connect(f"udpin:127.0.0.1:{port}") as v:
        v.wait_heartbeat(timeout=20)
        v.wait("SYS_STATUS", 20, lambda s: s.onboard_control_sensors_health & 1)
        status = v.latest("SYS_STATUS")
        assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
        m = v.mark()
        assert v.arm(check=False) == DENIED
        text = v.wait_statustext("prearm", since=m)
        assert "MPC_TILTMAX_AIR must be < FS_TILT_MAX" in text, text
        assert not v.armed()
