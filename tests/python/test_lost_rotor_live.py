"""A rotor lost in flight, live: ``sil up`` with the lost-rotor vehicle (its
``[recovery]`` section on, no scheduled fault, on the ground at home), a take-off to 5 m in
ALTCTL, then ``MAV_CMD_INJECT_FAILURE`` with ``FAILURE_TYPE_OFF`` on motor 1, sent by pymavlink
and by MAVSDK's failure plugin. First that the loss was felt (the observer's DF1 reaches the
whole command, the vehicle spins up), then that the ground station is told (the STATUSTEXT, the
SYS_STATUS motor bit, ``NAMED_VALUE_INT`` ``RECOVERY`` = 1) and that the relaxed hover holds the
altitude and the position (docs/ground-station.md, "A lost rotor")."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from conftest import ROOT, SPEED, free_udp_port
from ftquad_gcs import Vehicle, text_of

MOTOR_BIT = mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
HOVER_N = 1.0 * 9.81 / 4  # m g / 4 of the lost-rotor vehicle
TAKEOFF_M = 5.0


def live_scenario(tmp: Path) -> Path:
    """``scenarios/lost-rotor.toml`` for ``sil up``: on the ground (h 0), its scheduled
    fault, its timed land command and the criteria about them cut (the fault comes from the
    ground station)."""
    text = (ROOT / "scenarios" / "lost-rotor.toml").read_text()
    assert "[initial]\nh_m = 5.0\n" in text and "[[fault]]" in text and "[recovery]" in text
    text = text.replace("[initial]\nh_m = 5.0\n", "[initial]\nh_m = 0.0\n")
    text = text[: text.index("[[fault]]")]
    # The scenario's timeline lands 12 s after its scheduled loss; live, the pilot decides.
    assert "\nland_at_s = " in text
    text = "\n".join(l for l in text.split("\n") if not l.startswith("land_at_s = "))
    path = tmp / "lost-rotor-live.toml"
    path.write_text(text)
    return path


def named_int(m) -> tuple[str, int]:
    return text_of(m.name), m.value


@pytest.fixture
def rotor_vehicle(start_sim, tmp_path):
    port = free_udp_port()
    sim = start_sim([f"udpout:127.0.0.1:{port}"], extra=[str(live_scenario(tmp_path))])
    v = Vehicle.connect(f"udpin:127.0.0.1:{port}")
    try:
        v.wait_heartbeat(timeout=20)
        v.wait("SYS_STATUS", 20, lambda m: m.onboard_control_sensors_health & 1)
    except Exception:
        v.close()
        raise AssertionError(f"vehicle did not come up; sil up said:\n{sim.log()}")
    v.sim = sim
    yield v
    v.close()


def take_off(v: Vehicle) -> None:
    v.arm()
    v.takeoff(TAKEOFF_M)
    v.wait_mode("ALTCTL", 60)
    v.wait_altitude(TAKEOFF_M, 0.05, 60)
    v.sleep_sim(2.0)


def test_pymavlink_off_injection_is_survived_on_three_rotors(rotor_vehicle):
    v = rotor_vehicle
    # Before: four rotors, the recovery watching, the motors healthy.
    v.wait("NAMED_VALUE_INT", 10, lambda m: named_int(m) == ("RECOVERY", 0))
    take_off(v)
    assert v.latest("SYS_STATUS").onboard_control_sensors_health & MOTOR_BIT
    p0 = v.latest("LOCAL_POSITION_NED")
    h0, t0 = -p0.z, v.time_s()

    mark = v.mark()
    v.inject_failure(motor=1, fraction=1.0)  # FAILURE_TYPE_OFF
    text = v.wait_statustext("motor 1: lost", 20, since=mark)
    assert "yaw given up" in text, text
    v.wait("NAMED_VALUE_INT", 10, lambda m: named_int(m) == ("RECOVERY", 1), since=mark)
    v.wait("SYS_STATUS", 10, lambda m: not m.onboard_control_sensors_health & MOTOR_BIT, since=mark)
    assert v.latest("HEARTBEAT").system_status == mavlink.MAV_STATE_CRITICAL
    v.sleep_sim(10.0)

    after = v.since(mark, ("NAMED_VALUE_FLOAT", "ATTITUDE", "LOCAL_POSITION_NED"))
    df1 = min(m.value for m in after if m.get_type() == "NAMED_VALUE_FLOAT" and text_of(m.name) == "DF1")
    yaw_rate = [m.yawspeed for m in after if m.get_type() == "ATTITUDE"]
    pos = [m for m in after if m.get_type() == "LOCAL_POSITION_NED"]
    dev = max(abs(-m.z - h0) for m in pos)
    drift = max(math.hypot(m.x - p0.x, m.y - p0.y) for m in pos)
    late = [m for m in pos if m.time_boot_ms / 1000.0 >= t0 + 5.0]
    late_drift = max(math.hypot(m.x - p0.x, m.y - p0.y) for m in late)
    print(f"after OFF: altitude deviation {dev:.3f} m, drift {drift:.3f} m, drift after 5 s {late_drift:.3f} m, "
          f"DF1 min {df1:.2f} N, yaw rate min {min(yaw_rate):.1f} rad/s")
    # Felt: the observer saw motor 1's whole command go (about m g / 4; measured −10.6 N: after
    # the switch the law's observer is fed forces no rotor is asked for), the vehicle spins (the
    # CW pair left turns it to negative yaw; measured −20.3 rad/s) and the altitude moved
    # (measured 0.296 m, a climb while the spin builds, as sil batch has it).
    assert df1 < -0.9 * HOVER_N, f"DF1 min {df1} N"
    assert min(yaw_rate) < -15.0, f"yaw rate min {min(yaw_rate)} rad/s"
    assert dev > 0.1, f"altitude deviation {dev} m: the loss was not felt"
    # Handled: still armed, the altitude and the position held. Measured here (debug build,
    # --speed 5): altitude deviation 0.296 m, drift 2.036 m, 0.855 m from 5 s after the last
    # sample before the injection on; sil batch has 0.30 m and 2.03 m. Bounds: the scenario's
    # criteria for the first two (0.5 m, 2.5 m), 1.5 m for the late drift.
    assert v.armed()
    assert dev <= 0.5, f"altitude deviation {dev} m"
    assert drift <= 2.5, f"horizontal drift {drift} m"
    assert late_drift <= 1.5, f"drift after 5 s {late_drift} m"


def test_mavsdk_failure_plugin_off_is_survived_on_three_rotors(start_sim, tmp_path):
    pytest.importorskip("mavsdk")  # here, so that the pymavlink test runs without it
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.failure import Failure, FailureType, FailureUnit
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    port, watch_port = free_udp_port(), free_udp_port()
    start_sim([f"udpout:127.0.0.1:{port}", f"udpout:127.0.0.1:{watch_port}"],
              extra=[str(live_scenario(tmp_path))])
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"udpin://127.0.0.1:{port}")
    # A pymavlink listener beside MAVSDK for what MAVSDK does not decode (RECOVERY, the text).
    watch = Vehicle.connect(f"udpin:127.0.0.1:{watch_port}")
    try:
        s = m.first_autopilot(20.0)
        assert s is not None, "MAVSDK found no autopilot"
        tel, action, failure = Telemetry(s), Action(s), Failure(s)
        watch.wait_heartbeat(timeout=20)
        deadline = time.monotonic() + 20
        while not tel.health().is_armable:
            assert time.monotonic() < deadline, "not armable"
            time.sleep(0.05)
        action.set_takeoff_altitude(TAKEOFF_M)
        action.arm()
        action.takeoff()
        deadline = time.monotonic() + 60
        while not (tel.flight_mode() == FlightMode.ALTCTL and abs(tel.position().relative_altitude_m - TAKEOFF_M) < 0.05):
            assert time.monotonic() < deadline, "5 m in ALTCTL"
            time.sleep(0.05)
        watch.sleep_sim(2.0)
        h0 = tel.position().relative_altitude_m

        mark = watch.mark()
        failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        watch.wait_statustext("motor 1: lost", 20, since=mark)
        watch.wait("NAMED_VALUE_INT", 10, lambda msg: named_int(msg) == ("RECOVERY", 1), since=mark)
        # Felt: the spin, as MAVSDK reads it.
        deadline = time.monotonic() + 20
        while tel.attitude_angular_velocity_body().yaw_rad_s > -15.0:
            assert time.monotonic() < deadline, f"spin: {tel.attitude_angular_velocity_body()}"
            time.sleep(0.02)
        # Handled: 10 s of sim time on three rotors from the moment the spin passed 15 rad/s,
        # sampled as MAVSDK sees the altitude (relative_altitude_m, mm). Measured 0.033 m (the
        # climb of the first second is past by then); bound 0.15 m.
        t_end = watch.time_s() + 10.0
        worst = 0.0
        while watch.time_s() < t_end:
            worst = max(worst, abs(tel.position().relative_altitude_m - h0))
            time.sleep(0.2 / SPEED)
        print(f"MAVSDK: altitude deviation {worst:.3f} m on three rotors")
        assert tel.armed()
        assert worst <= 0.15, f"altitude deviation {worst} m"
    finally:
        watch.close()
        m.destroy()
