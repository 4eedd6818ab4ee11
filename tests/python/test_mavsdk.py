"""MAVSDK 4 (the native binding on PyPI, package `mavsdk`) against real processes: connect,
telemetry, arm, take off, offboard position, attitude and velocity setpoints, parameters, the
failure plugin, land. What works and what does not is summarised in docs/ground-station.md."""

import json
import math
import time

import pytest

from conftest import free_udp_port

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
from mavsdk.plugins.failure import Failure, FailureError, FailureType, FailureUnit  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.offboard import (  # noqa: E402
    Attitude,
    Offboard,
    PositionNedYaw,
    VelocityBodyYawspeed,
    VelocityNedYaw,
)
from mavsdk.plugins.param import Param, ParamError  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)


def until(pred, timeout: float, what: str, period: float = 0.05):
    """Polls ``pred`` (MAVSDK's getters return the latest value) until true."""
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        last = pred()
        if last:
            return last
        time.sleep(period)
    raise AssertionError(f"timed out waiting for {what() if callable(what) else what} (last: {last})")


@pytest.fixture
def system(start_sim):
    port = free_udp_port()
    start_sim([f"udpout:127.0.0.1:{port}"])
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"udpin://127.0.0.1:{port}")
    s = m.first_autopilot(20.0)
    assert s is not None, "MAVSDK found no autopilot"
    yield s
    m.destroy()


def test_connect_and_telemetry_on_the_ground(system):
    tel = Telemetry(system)
    pos = until(lambda: (p := tel.position()) and abs(p.latitude_deg) > 1 and p, 10, "a position")
    assert abs(pos.latitude_deg - HOME[0]) < 1e-5 and abs(pos.longitude_deg - HOME[1]) < 1e-5
    assert abs(pos.absolute_altitude_m - HOME[2]) < 0.05 and abs(pos.relative_altitude_m) < 0.05
    until(lambda: tel.landed_state() == LandedState.ON_GROUND, 10, "landed state")
    assert tel.armed() is False
    until(lambda: tel.flight_mode() == FlightMode.ALTCTL, 10, "ALTCTL decoded from custom_mode")
    e = tel.attitude_euler()
    assert abs(e.roll_deg) < 0.5 and abs(e.pitch_deg) < 0.5
    assert tel.in_air() is False
    home = until(lambda: (h := tel.home()) and abs(h.latitude_deg) > 1 and h, 10, "home")
    assert abs(home.latitude_deg - HOME[0]) < 1e-6
    health = until(lambda: (h := tel.health()) and h.is_armable and h, 10, "armable (SYS_STATUS prearm bit)")
    assert health.is_gyrometer_calibration_ok and health.is_home_position_ok


def test_fly_arm_takeoff_offboard_params_failure_land(system):
    tel, action, param, offboard, failure = (Telemetry(system), Action(system), Param(system),
                                             Offboard(system), Failure(system))
    until(lambda: tel.health().is_armable, 10, "armable")

    # Parameters.
    assert param.get_param_float("DOBC_EN") == 1.0
    param.set_param_float("DOBC_A1", 12.0)
    assert param.get_param_float("DOBC_A1") == 12.0
    with pytest.raises(ParamError):
        param.set_param_float("DOBC_A1", 1e6)  # refused: the old value comes back
    assert param.get_param_float("DOBC_A1") == 12.0
    # MAVSDK's takeoff altitude is PX4's MIS_TAKEOFF_ALT, which we have.
    action.set_takeoff_altitude(3.0)
    assert abs(action.get_takeoff_altitude() - 3.0) < 1e-6

    action.arm()
    until(tel.armed, 5, "armed")
    action.takeoff()
    until(lambda: tel.flight_mode() == FlightMode.TAKEOFF, 5, "TAKEOFF")
    until(lambda: tel.in_air(), 20, "in air")
    until(lambda: tel.flight_mode() == FlightMode.ALTCTL, 30, "ALTCTL after takeoff")
    assert abs(tel.position().relative_altitude_m - 3.0) < 0.05

    # Offboard: a position (altitude) setpoint, then an attitude setpoint.
    offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -4.0, 0.0))
    offboard.start()
    until(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "OFFBOARD")
    until(lambda: abs(tel.position().relative_altitude_m - 4.0) < 0.03, 30, "4 m in OFFBOARD")
    offboard.set_attitude(Attitude(5.0, 0.0, 0.0, 0.5))
    until(lambda: abs(tel.attitude_euler().roll_deg - 5.0) < 0.3, 20,
          lambda: f"5 deg roll in OFFBOARD: {tel.attitude_euler()}, mode {tel.flight_mode()}")
    assert abs(tel.position().relative_altitude_m - 4.0) < 0.1, "altitude held while rolled"
    offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
    until(lambda: abs(tel.attitude_euler().roll_deg) < 0.3, 20, "level again")
    assert offboard.is_active()
    offboard.stop()  # MAVSDK switches to Hold: AUTO.LOITER, which holds like ALTCTL
    until(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "HOLD after offboard stop")

    action.land()
    until(lambda: tel.flight_mode() == FlightMode.LAND, 5, "LAND")
    until(lambda: not tel.armed(), 40, "disarmed on touchdown")
    assert tel.landed_state() == LandedState.ON_GROUND
    assert abs(tel.position().relative_altitude_m) < 0.05
    # Disarmed: takeoff is refused.
    with pytest.raises(ActionError):
        action.takeoff()

    # The failure plugin sends MAV_CMD_INJECT_FAILURE with unit, type and instance, and NaN
    # in param4/param5: OFF (a total loss), SLOW (NaN size: the default 50 % loss, abrupt)
    # and OK (clear) work; for another size use pymavlink (ftquad_gcs.Vehicle.inject_failure);
    # other types and units are unsupported.
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 2)
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 2)
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.SLOW, 2)
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 2)
    for unit, kind, result in ((FailureUnit.SYSTEM_MOTOR, FailureType.STUCK, "UNSUPPORTED"),
                               (FailureUnit.SENSOR_GPS, FailureType.OFF, "UNSUPPORTED")):
        with pytest.raises(FailureError) as e:
            failure.inject(unit, kind, 2)
        assert result in str(e.value), (unit, kind, str(e.value))


def test_offboard_velocity_climbs_at_the_rate_then_holds_and_turns_at_a_yaw_rate(system):
    """``set_velocity_ned`` (z masked, vz used) climbs at the rate, a zero velocity holds where
    the climb stops, and ``set_velocity_body`` (MAV_FRAME_BODY_NED, yaw masked, yaw rate used)
    turns at the yaw rate. Telemetry velocity is ``GLOBAL_POSITION_INT`` (int16 cm/s)."""
    tel, action, offboard = Telemetry(system), Action(system), Offboard(system)
    until(lambda: tel.health().is_armable, 10, "armable")
    action.set_takeoff_altitude(3.0)
    action.arm()
    until(tel.armed, 5, "armed")
    action.takeoff()
    until(lambda: tel.flight_mode() == FlightMode.ALTCTL and tel.in_air(), 40, "ALTCTL after takeoff")

    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -1.0, 0.0))
    offboard.start()
    until(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "OFFBOARD")
    # Felt first: the vehicle reaches the commanded climb rate (1 s of S-curve, sim time).
    until(lambda: tel.velocity_ned().down_m_s < -0.95, 20, lambda: f"climbing at 1 m/s: {tel.velocity_ned()}")
    h0, t0 = tel.position().relative_altitude_m, time.monotonic()
    samples = []
    while time.monotonic() - t0 < 1.5:
        samples.append(tel.velocity_ned().down_m_s)
        time.sleep(0.05)
    h1 = tel.position().relative_altitude_m
    # Measured: every sample −1.00 or −0.99 m/s (one cm/s quantum); 7.6 m climbed in the
    # 1.5 s of wall time at --speed 5 (1.5 m if the sim only kept real time).
    assert all(abs(v + 1.0) <= 0.02 for v in samples), samples
    assert h1 - h0 > 1.0, f"climbed {h1 - h0} m"
    assert tel.flight_mode() == FlightMode.OFFBOARD

    # Zero velocity: the climb brakes and the altitude holds (MAVSDK keeps streaming).
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    until(lambda: abs(tel.velocity_ned().down_m_s) < 0.01, 20, lambda: f"stopped: {tel.velocity_ned()}")
    time.sleep(0.5)
    h_stop = tel.position().relative_altitude_m
    time.sleep(1.5)
    h_later = tel.position().relative_altitude_m
    # Measured: 0 mm of drift (relative_alt is in mm).
    assert abs(h_later - h_stop) < 0.01, (h_stop, h_later)
    assert tel.flight_mode() == FlightMode.OFFBOARD

    # Body frame: turn at 10 deg/s (inside MC_YAWRATE_MAX, 0.2 rad/s), altitude held.
    offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 10.0))
    rate = math.radians(10.0)
    until(lambda: abs(tel.attitude_angular_velocity_body().yaw_rad_s - rate) < 0.005, 30,
          lambda: f"turning at 10 deg/s: {tel.attitude_angular_velocity_body()}")
    y0 = tel.attitude_euler().yaw_deg
    time.sleep(0.5)
    y1 = tel.attitude_euler().yaw_deg
    # Measured: yaw rate 0.17450 rad/s (0.174533 asked); 25 deg turned in 0.5 s of wall time
    # (2.5 s of sim time); the altitude unchanged to the mm.
    assert (y1 - y0) % 360.0 > 5.0, (y0, y1)
    assert abs(tel.position().relative_altitude_m - h_stop) < 0.01
    offboard.stop()
    until(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "HOLD after offboard stop")


def test_goto_location_offboard_north_east_then_return_to_launch(system):
    """Action.goto_location (DO_REPOSITION: AUTO.LOITER at the point), offboard set_position_ned
    with north/east and set_velocity_ned with vx/vy (the position loop), then
    Action.return_to_launch (AUTO.RTL): lands near home and disarms."""
    action, tel, offboard = Action(system), Telemetry(system), Offboard(system)
    until(lambda: tel.health().is_armable, 10, "armable")
    action.set_takeoff_altitude(3.0)
    action.arm()
    until(tel.armed, 5, "armed")
    action.takeoff()
    until(lambda: tel.flight_mode() == FlightMode.ALTCTL and tel.in_air(), 40, "ALTCTL after takeoff")

    def ne():
        p = tel.position_velocity_ned().position
        return p.north_m, p.east_m

    def near(n, e, tol):
        return lambda: math.hypot(ne()[0] - n, ne()[1] - e) < tol

    # 8 m north of home at 4 m (AMSL altitude, as MAVSDK sends it).
    lat = HOME[0] + math.degrees(8.0 / 6_371_000.0)
    action.goto_location(lat, HOME[1], HOME[2] + 4.0, float("nan"))
    until(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "HOLD (AUTO.LOITER) after goto_location")
    # Tolerance 0.1 m: the pymavlink go-to ends within 2 cm (docs/ground-station.md).
    until(near(8.0, 0.0, 0.1), 60, lambda: f"at 8 m north: {ne()}")
    until(lambda: abs(tel.position().relative_altitude_m - 4.0) < 0.1, 30, "4 m")

    offboard.set_position_ned(PositionNedYaw(2.0, 6.0, -4.0, 0.0))
    offboard.start()
    until(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "OFFBOARD")
    until(near(2.0, 6.0, 0.1), 60, lambda: f"at (2, 6): {ne()}")
    offboard.set_velocity_ned(VelocityNedYaw(0.0, -1.0, 0.0, 0.0))
    until(lambda: abs(tel.velocity_ned().east_m_s + 1.0) < 0.05, 30, lambda: f"1 m/s west: {tel.velocity_ned()}")
    offboard.stop()
    until(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "HOLD after offboard stop")

    action.return_to_launch()
    until(lambda: tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5, "RETURN_TO_LAUNCH")
    until(lambda: not tel.armed(), 120, "disarmed after the return")
    n, e = ne()
    # The goal is 0.5 m from home; the pymavlink RTL test measures < 1 cm.
    assert math.hypot(n, e) < 0.5, (n, e)


def test_mission_upload_start_progress_finished_and_return(system):
    """Mission: a 20 m square at 5 m, 5 m/s, 0.5 m acceptance radius, return to launch after
    it (MAVSDK appends NAV_RETURN_TO_LAUNCH); uploaded, downloaded back, started from the
    ground (the first waypoint's climb takes off), progress counted up to the total, finished,
    landed home and disarmed, through a 30 % loss of motor 1 injected on the second side.
    MAVSDK's failure plugin can only ask for the default 50 % (param4 NaN), so the 30 % goes as
    a COMMAND_LONG through the MavlinkDirect plugin; DF1 is read the same way."""
    mission, action, tel, direct = Mission(system), Action(system), Telemetry(system), MavlinkDirect(system)
    df1 = []
    direct.subscribe_message("NAMED_VALUE_FLOAT", lambda msg, _: (
        (f := json.loads(msg.fields_json)).get("name", "").rstrip("\x00") == "DF1" and df1.append(f["value"])))
    until(lambda: tel.health().is_armable, 10, "armable")
    corners = [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]
    r = 6_378_137.0  # the autopilot's flat earth (docs/ground-station.md)

    def at(n, e):
        lat = HOME[0] + math.degrees(n / r)
        lon = HOME[1] + math.degrees(e / (r * math.cos(math.radians(HOME[0]))))
        return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=5.0, speed_m_s=5.0,
                           is_fly_through=False, acceptance_radius_m=0.5)

    mission.set_return_to_launch_after_mission(True)
    mission.upload_mission(MissionPlan([at(n, e) for n, e in corners]))
    back = mission.download_mission()
    assert len(back.mission_items) == 4
    assert abs(back.mission_items[1].longitude_deg - at(20.0, 20.0).longitude_deg) < 1e-7
    assert mission.is_mission_finished() is False

    action.arm()
    until(tel.armed, 5, "armed")
    mission.start_mission()
    until(lambda: tel.flight_mode() == FlightMode.MISSION, 5, "MISSION")
    until(lambda: mission.mission_progress().current >= 2, 120, lambda: f"item 2: {mission.mission_progress()}")
    inject = {"target_system": 1, "target_component": 1, "command": 420, "confirmation": 0, "param1": 101.0,
              "param2": 5.0, "param3": 1.0, "param4": 0.3, "param5": 0.0, "param6": 0.0, "param7": 0.0}
    n_before = len(df1)
    direct.send_message(MavlinkMessage(message_name="COMMAND_LONG", system_id=245, component_id=190,
                                       target_system_id=1, target_component_id=1, fields_json=json.dumps(inject)))
    until(mission.is_mission_finished, 120, lambda: f"finished: {mission.mission_progress()}")
    progress = mission.mission_progress()
    assert progress.current == progress.total == 4, (progress.current, progress.total)
    # Felt: DF1 after the injection reaches the loss (30 % of ≈ 4.4 N at hover ≈ −1.3 N).
    assert min(df1[n_before:], default=0.0) < -1.0, f"DF1 only {min(df1[n_before:], default=0.0):.2f} N"
    until(lambda: not tel.armed(), 120, "disarmed after the return")
    p = tel.position_velocity_ned().position
    assert math.hypot(p.north_m, p.east_m) < 0.5, (p.north_m, p.east_m)
