"""The scripted mission of docs/ground-station.md, with pymavlink against real processes:
take off, hold, lose 30 % of motor 2's force, watch DF2 converge while the altitude holds and
the detector names motor 2, clear the fault, land, disarm on touchdown."""

from ftquad_gcs import mavlink, text_of

#: The paper's vehicle (Table I): m = 2 kg, g = 9.81 m/s², four rotors.
HOVER_FORCE_N = 2.0 * 9.81 / 4.0
MOTOR_OUTPUTS = mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
ALTITUDE_M = 2.5


def test_motor2_loss_is_estimated_isolated_reported_and_cleared_while_altitude_holds(vehicle):
    v = vehicle
    v.arm()
    m = v.mark()
    v.takeoff(ALTITUDE_M)
    v.wait_mode("AUTO.TAKEOFF", timeout=5, since=m)
    v.wait_mode("ALTCTL", timeout=60, since=m)  # "takeoff complete": the shaper reached the target
    v.wait_altitude(ALTITUDE_M, tol_m=0.02, timeout=30)
    v.sleep_sim(2.0)
    healthy_df = v.df()
    # Healthy hover, no noise: the estimate is zero to rounding (measured |DF| < 1e-4 N).
    assert max(abs(x) for x in healthy_df) < 0.05, healthy_df

    mark = v.mark()
    v.inject_failure(motor=2, fraction=0.3)
    v.sleep_sim(3.0)

    # The fault was felt: motor 2's estimate moved to a loss, the others did not.
    df = v.df()
    assert df[1] < -1.0, f"the injected loss was not felt: DF = {df}"
    assert all(abs(df[i]) < 0.05 for i in (0, 2, 3)), f"isolation: DF = {df}"
    # ΔF = -fraction x the commanded force (docs/interface.md: param4 is the fraction of the
    # commanded force lost). The DOBC raises motor 2's command until the applied force is the
    # hover force again: F2 = F_hover / 0.7 = 7.01 N, so DF2 -> -0.3 x 7.01 = -2.10 N, i.e.
    # -0.43 x F_hover. Measured after 3 s: -2.104 N; the observer's time constant 1/a = 0.1 s.
    out = v.latest("ACTUATOR_OUTPUT_STATUS")
    assert abs(df[1] - (-0.3 * out.actuator[1])) < 0.02 * 0.3 * out.actuator[1], (df, out.actuator[:4])
    assert abs(df[1] - (-0.3 * HOVER_FORCE_N / 0.7)) < 0.05, df

    # Altitude held through the onset: measured dip 0.019 m (2.481 m); 0.05 m allowed.
    alts = [-m.z for m in v.since(mark, "LOCAL_POSITION_NED")]
    assert len(alts) > 20
    assert max(abs(h - ALTITUDE_M) for h in alts) < 0.05, (min(alts), max(alts))

    # Reported: a STATUSTEXT names motor 2 and the SYS_STATUS motor-outputs bit dropped.
    texts = [text_of(m.text) for m in v.since(mark, "STATUSTEXT")]
    assert any(t.startswith("motor 2: thrust loss") for t in texts), texts
    assert not any(t.startswith(("motor 1", "motor 3", "motor 4")) for t in texts), texts
    statuses = v.since(mark, "SYS_STATUS")
    assert any(not (s.onboard_control_sensors_health & MOTOR_OUTPUTS) for s in statuses)
    assert statuses[-1].onboard_control_sensors_present & MOTOR_OUTPUTS
    assert v.latest("HEARTBEAT").system_status == mavlink.MAV_STATE_CRITICAL

    # Cleared: the estimate returns to zero, the bit comes back, a text says so.
    mark = v.mark()
    v.clear_failure(motor=2)
    v.wait_statustext("motor 2: thrust recovered", timeout=20, since=mark)
    v.wait("SYS_STATUS", 10, lambda s: s.onboard_control_sensors_health & MOTOR_OUTPUTS)
    assert abs(v.df()[1]) < 0.3, v.df()

    # Land and disarm on touchdown.
    m = v.mark()
    v.land()
    v.wait_mode("AUTO.LAND", timeout=5, since=m)
    v.wait_disarmed(timeout=60, since=m)
    assert v.altitude_m() < 0.05
    v.wait("EXTENDED_SYS_STATE", 5, lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND)
    texts = [text_of(m.text) for m in v.since(mark, "STATUSTEXT")]
    assert "touchdown" in texts and "landed, disarmed" in texts, texts
