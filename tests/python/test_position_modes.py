"""Position holding, go-to and return home against the real processes (``sil up``), from
pymavlink: MAV_CMD_DO_REPOSITION accepted and refused (each refusal names the field and the
reason, and the vehicle keeps doing what it was doing), MAV_CMD_NAV_RETURN_TO_LAUNCH landing
near home, POSCTL holding through a 30 % motor loss, and GCS link loss returning home."""

import math

from pymavlink import mavutil

from conftest import free_udp_port
from ftquad_gcs import Vehicle, mavlink, text_of

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
#: Home (docs/ground-station.md): PX4 SITL's, degE7 and m AMSL.
HOME_LAT_E7, HOME_LON_E7, HOME_ALT_M = 473977420, 85455940, 488.0
EARTH_RADIUS_M = 6_371_000.0
NAN = math.nan


def north_east_to_e7(north_m: float, east_m: float) -> tuple[int, int]:
    """A point north/east of home as degE7 (the flat-earth map the autopilot uses)."""
    lat = HOME_LAT_E7 + math.degrees(north_m / EARTH_RADIUS_M) * 1e7
    lon = HOME_LON_E7 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_E7 * 1e-7)))) * 1e7
    return round(lat), round(lon)


def reposition_int(v: Vehicle, north_m: float, east_m: float, alt_amsl_m: float, timeout: float = 3.0) -> int:
    """MAV_CMD_DO_REPOSITION as COMMAND_INT in MAV_FRAME_GLOBAL (what MAVSDK's goto_location
    sends): change-mode flag set, speed and yaw default."""
    lat, lon = north_east_to_e7(north_m, east_m)
    mark = v.mark()
    v.send("command_int_send", v.target_system, v.target_component, mavlink.MAV_FRAME_GLOBAL,
           mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, NAN, lat, lon, alt_amsl_m)
    ack = v.wait("COMMAND_ACK", timeout, lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION, since=mark)
    return ack.result


def position_ne(v: Vehicle) -> tuple[float, float]:
    m = v.latest("LOCAL_POSITION_NED")
    return m.x, m.y


def airborne(v: Vehicle, alt_m: float = 3.0) -> None:
    v.arm()
    v.takeoff(alt_m)
    v.wait_mode("ALTCTL", timeout=60)


def test_reposition_refusals_then_goto_then_rtl_lands_near_home(vehicle):
    v = vehicle
    # Disarmed: refused, as every position target is until the vehicle flies.
    m = v.mark()
    assert reposition_int(v, 10.0, 0.0, HOME_ALT_M + 3.0) == DENIED
    assert "refused: not armed" in v.wait_statustext("not armed", since=m)
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == DENIED
    v.wait_statustext("not armed", since=m)

    airborne(v)
    assert v.param_set("GF_MAX_HOR_DIST", 30.0) == 30.0
    cases = [
        # (COMMAND_LONG params, the STATUSTEXT that must name the field and the reason)
        ((-1, 1, 0, NAN, 95.0, 8.5, HOME_ALT_M + 3), "param5 (latitude) = 95"),
        ((-1, 1, 0, NAN, 47.39, 200.0, HOME_ALT_M + 3), "param6 (longitude) = 200"),
        ((-1, 1, 0, NAN, NAN, 8.5455940, HOME_ALT_M + 3), "both or neither NaN"),
        ((-1, 1, 0, NAN, 47.3977420, 8.5455940, math.inf), "param7 (altitude) = inf"),
        ((-1, 1, 0, NAN, 47.3977420, 8.5455940, HOME_ALT_M - 2), "altitude 2.0 m below home"),
        ((-1, 0, 0, NAN, 47.3977420, 8.5455940, HOME_ALT_M + 3), "not in AUTO.LOITER"),
    ]
    lat50, lon50 = north_east_to_e7(50.0, 0.0)
    cases.append(((-1, 1, 0, NAN, lat50 * 1e-7, lon50 * 1e-7, HOME_ALT_M + 3),
                  "50 m from home > GF_MAX_HOR_DIST 30 m"))
    for params, want in cases:
        m = v.mark()
        assert v.command(mavlink.MAV_CMD_DO_REPOSITION, *params) == DENIED, params
        text = v.wait_statustext(want, since=m)
        assert want in text, (params, text)
        assert v.mode() == "ALTCTL", "a refused reposition changes nothing"

    # Accepted: COMMAND_INT, exact degE7, AMSL altitude; AUTO.LOITER flies there and holds.
    m = v.mark()
    assert reposition_int(v, 10.0, 5.0, HOME_ALT_M + 4.0) == ACCEPTED
    v.wait_mode("AUTO.LOITER", since=m, timeout=5)
    v.sleep_sim(10.0)
    n, e = position_ne(v)
    # Measured: within 2 cm of the point and of 4 m after 10 s (a 11.2 m leg at 5 m/s takes ≈ 5 s);
    # bound 0.1 m (the flat-earth map of the test and the autopilot agree to < 1 cm here).
    assert math.hypot(n - 10.0, e - 5.0) < 0.1, (n, e)
    assert abs(v.altitude_m() - 4.0) < 0.1
    # NaN latitude and longitude keep the point; only the altitude changes (as PX4 reads NaN).
    assert v.command(mavlink.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, HOME_ALT_M + 5.0) == ACCEPTED
    v.sleep_sim(6.0)
    n, e = position_ne(v)
    assert math.hypot(n - 10.0, e - 5.0) < 0.1 and abs(v.altitude_m() - 5.0) < 0.1, (n, e, v.altitude_m())

    # Return: climbs to RTL_RETURN_ALT (6 m), flies home, lands, disarms.
    assert v.param_set("RTL_RETURN_ALT", 6.0) == 6.0
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
    v.wait_mode("AUTO.RTL", since=m, timeout=5)
    v.wait_statustext("RTL: returning", since=m, timeout=30)
    v.wait_statustext("RTL: landing", since=m, timeout=60)
    v.wait_disarmed(timeout=120, since=m)
    top = max(-p.z for p in v.since(m, "LOCAL_POSITION_NED"))
    n, e = position_ne(v)
    d = math.hypot(n, e)
    print(f"RTL: landed {d:.3f} m from home, highest {top:.2f} m")
    # The goal is 0.5 m; measured 0.00 m here (no wind, no sensor noise in this vehicle).
    assert d < 0.5, (n, e)
    assert abs(top - 6.0) < 0.2, top


def test_posctl_holds_position_through_a_30_percent_motor_loss(vehicle):
    v = vehicle
    airborne(v)
    m = v.mark()
    assert v.set_mode("POSCTL") == ACCEPTED
    v.wait_mode("POSCTL", since=m, timeout=5)
    v.sleep_sim(2.0)
    n0, e0 = position_ne(v)
    m = v.mark()
    v.inject_failure(1, 0.3)
    v.sleep_sim(8.0)
    df = v.df()
    drift = max(math.hypot(p.x - n0, p.y - e0) for p in v.since(m, "LOCAL_POSITION_NED"))
    print(f"POSCTL: DF {df}, drift {drift:.4f} m")
    # Felt: motor 1's estimated loss (30 % of its force; measured −2.11 N, the others < 1e-6 N).
    assert df[0] < -1.0 and all(abs(x) < 0.5 for x in df[1:]), df
    # Handled: measured drift 2.0 cm over the 8 s after the loss (as in the fcs closed-loop
    # test); bound 10 cm.
    assert drift < 0.10, drift
    assert v.mode() == "POSCTL"


def test_gcs_link_loss_returns_home(start_sim):
    port = free_udp_port()
    sim = start_sim([f"udpout:127.0.0.1:{port}"])
    v = Vehicle.connect(f"udpin:127.0.0.1:{port}")
    try:
        v.wait_heartbeat(timeout=20)
        v.wait("SYS_STATUS", 20, lambda m: m.onboard_control_sensors_health & 1)
        assert v.param_get("NAV_DLL_ACT") == 2.0, "default: return"
        v.param_set("COM_DL_LOSS_T", 2.0)
        v.param_set("RTL_RETURN_ALT", 4.0)
        airborne(v)
        assert reposition_int(v, 6.0, 0.0, HOME_ALT_M + 3.0) == ACCEPTED
        v.sleep_sim(6.0)
    finally:
        v.close()
    # Only listen from now on: the ground station is silent, the autopilot still sends.
    listen = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        modes, texts, last_pos, disarmed = set(), [], None, False
        import time
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not disarmed:
            msg = listen.recv_match(blocking=True, timeout=1.0)
            if msg is None:
                continue
            t = msg.get_type()
            if t == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
                modes.add((msg.custom_mode >> 16) & 0xFF | ((msg.custom_mode >> 24) & 0xFF) << 8)
                if "RTL: landing" in " ".join(texts) and not msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                    disarmed = True
            elif t == "STATUSTEXT":
                texts.append(text_of(msg.text))
            elif t == "LOCAL_POSITION_NED":
                last_pos = (msg.x, msg.y)
        assert any("failsafe: GCS link lost, returning" in x for x in texts), texts
        assert 4 | 5 << 8 in modes, "AUTO.RTL seen in the heartbeat"
        assert disarmed, (texts, sim.log()[-2000:])
        assert math.hypot(*last_pos) < 0.5, last_pos
    finally:
        listen.close()
