//! Snapshot → MAVLink telemetry messages, and the other messages the autopilot sends on GCS
//! links. Units are converted here and only here (rad, m, m/s inside; MAVLink's degE7, mm,
//! cm/s, cdeg on the wire where the message wants them).

use super::mode::Px4Mode;
use super::streams::Stream;
use super::types::{LandedState, Severity, Snapshot, SystemState};
use crate::sim::GeoOrigin;
use mavlink::dialects::common::{
    ACTUATOR_OUTPUT_STATUS_DATA, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, ATTITUDE_TARGET_DATA,
    AUTOPILOT_VERSION_DATA, AttitudeTargetTypemask, EXTENDED_SYS_STATE_DATA,
    GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavProtocolCapability,
    MavSeverity, MavState, MavSysStatusSensor, MavSysStatusSensorExtended, MavType, MavVtolState,
    NAMED_VALUE_FLOAT_DATA, NAMED_VALUE_INT_DATA, POSITION_TARGET_LOCAL_NED_DATA,
    PositionTargetTypemask, STATUSTEXT_DATA, SYS_STATUS_DATA,
};
use nalgebra::{UnitQuaternion, Vector3};

/// Names of the fault-estimate telemetry, motors 1..4.
pub const FAULT_ESTIMATE_NAMES: [&str; 4] = ["DF1", "DF2", "DF3", "DF4"];

/// Name of the recovery's `NAMED_VALUE_INT`, sent with the fault estimate when the vehicle has
/// a recovery ([`super::types::RecoveryState::value`]).
pub const RECOVERY_NAME: &str = "RECOVERY";

/// `flight_sw_version` of `AUTOPILOT_VERSION`: the crate version as PX4 encodes it
/// (major << 24 | minor << 16 | patch << 8 | type, type 0 = development).
pub fn flight_sw_version() -> u32 {
    let part = |s: &str| s.parse::<u32>().unwrap_or(0) & 0xFF;
    (part(env!("CARGO_PKG_VERSION_MAJOR")) << 24)
        | (part(env!("CARGO_PKG_VERSION_MINOR")) << 16)
        | (part(env!("CARGO_PKG_VERSION_PATCH")) << 8)
}

/// Capabilities announced in `AUTOPILOT_VERSION`.
pub fn capabilities() -> MavProtocolCapability {
    // PARAM_FLOAT (2) is deprecated in the XML but still what QGroundControl reads for float
    // parameters; set it by value rather than by its deprecated name.
    MavProtocolCapability::from_bits_retain(2)
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        // The mission protocol (gcs::mission): MISSION_ITEM_INT, and the legacy float items.
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
}

/// The autopilot's `HEARTBEAT`: quadrotor, generic autopilot, PX4 custom mode.
pub fn heartbeat_for(armed: bool, mode: Px4Mode, state: SystemState) -> MavMessage {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode,
        system_status: mav_state(state),
        mavlink_version: 3,
    })
}

/// `HEARTBEAT` from only the armed flag and the custom mode (the sim link's announcement).
pub fn heartbeat(armed: bool, custom_mode: u32) -> MavMessage {
    let state = if armed {
        SystemState::Active
    } else {
        SystemState::Standby
    };
    heartbeat_for(armed, Px4Mode::from_custom_mode(custom_mode), state)
}

fn mav_state(s: SystemState) -> MavState {
    match s {
        SystemState::Boot => MavState::MAV_STATE_BOOT,
        SystemState::Standby => MavState::MAV_STATE_STANDBY,
        SystemState::Active => MavState::MAV_STATE_ACTIVE,
        SystemState::Critical => MavState::MAV_STATE_CRITICAL,
        SystemState::Emergency => MavState::MAV_STATE_EMERGENCY,
    }
}

/// MAVLink severity of a [`Severity`].
pub fn mav_severity(s: Severity) -> MavSeverity {
    match s {
        Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
    }
}

/// `STATUSTEXT` of a text of at most 50 bytes (longer ones are truncated at a character
/// boundary; [`statustexts`] sends them whole).
pub fn statustext(severity: Severity, text: &str) -> MavMessage {
    statustext_chunk(severity, text, 0, 0)
}

fn statustext_chunk(severity: Severity, text: &str, id: u16, chunk_seq: u8) -> MavMessage {
    let t = fcs::text::Text::from_str_truncated(text);
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: mav_severity(severity),
        text: (*t.as_bytes_padded()).into(),
        id,
        chunk_seq,
    })
}

/// Chunk ids of long texts: unique per process (wrapping, never 0, which means "one chunk").
static NEXT_CHUNK_ID: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(1);

/// `STATUSTEXT`s of a text of any length, as MAVLink 2 chunks: a text of at most 50 bytes is
/// one message with `id` 0, exactly as [`statustext`]; a longer one is cut at character
/// boundaries into chunks of at most 50 bytes sharing a fresh non-zero `id`, numbered by
/// `chunk_seq`, and ends with a chunk shorter than 50 bytes (NUL-padded), adding an empty one
/// when the text fills its last chunk, so that ground stations that reassemble (QGroundControl)
/// show it whole. At most 256 chunks (12.8 kB); the rest is dropped.
pub fn statustexts(severity: Severity, text: &str) -> Vec<MavMessage> {
    const CHUNK: usize = fcs::text::TEXT_CAPACITY;
    if text.len() <= CHUNK {
        return vec![statustext(severity, text)];
    }
    let id = loop {
        let id = NEXT_CHUNK_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if id != 0 {
            break id;
        }
    };
    let mut out = Vec::new();
    let mut rest = text;
    while out.len() < 256 {
        let mut cut = rest.len().min(CHUNK);
        while !rest.is_char_boundary(cut) {
            cut -= 1;
        }
        let (chunk, tail) = rest.split_at(cut);
        out.push(statustext_chunk(severity, chunk, id, out.len() as u8));
        rest = tail;
        if chunk.len() < CHUNK {
            break; // NUL-padded: the last chunk
        }
    }
    out
}

/// `NAMED_VALUE_FLOAT` `name` = `value` at `time_boot_ms` (autopilot clock).
pub fn named_value_float(name: &str, value: f64, time_boot_ms: u32) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: value as f32,
        name: name.into(),
    })
}

/// The MAVLink command id of `MAV_CMD_INJECT_FAILURE`, for matching relayed acks.
pub fn inject_failure_command_id() -> u16 {
    mavlink::dialects::common::MavCmd::MAV_CMD_INJECT_FAILURE as u16
}

/// The name of a MAVLink command id, for logs.
pub fn command_name(command: u16) -> String {
    use num_traits::FromPrimitive;
    mavlink::dialects::common::MavCmd::from_u16(command)
        .map_or_else(|| format!("command {command}"), |c| format!("{c:?}"))
}

/// `time_boot_ms` of an autopilot time in µs (wraps after 49 days, as the field does).
pub fn time_boot_ms(time_us: u64) -> u32 {
    (time_us / 1000) as u32
}

fn f(v: f64) -> f32 {
    v as f32
}

fn sat_i16(v: f64) -> i16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

fn sat_i32(v: f64) -> i32 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}

/// The sensors and controllers SYS_STATUS reports as present and enabled.
fn sensors_present() -> MavSysStatusSensor {
    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | MavSysStatusSensor::MAV_SYS_STATUS_AHRS
        | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK
}

/// `SYS_STATUS` health bits of a snapshot: the motor-outputs bit drops while the fault
/// detector flags a motor; sensor bits drop while the plant's state is stale; the prearm bit
/// is healthy when arming would be accepted. The geofence, which does not exist, is reported
/// not present and healthy (as ArduPilot does for what it lacks): a clear bit reads as a
/// breach to MAVProxy's fence module ("fence breach" on every connect).
pub fn sys_status_health(s: &Snapshot) -> MavSysStatusSensor {
    let mut health = sensors_present() | MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
    if !s.motors_healthy() {
        health.remove(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS);
    }
    if !s.sensors_ok {
        health.remove(
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | MavSysStatusSensor::MAV_SYS_STATUS_AHRS,
        );
    }
    if !s.prearm_ok {
        health.remove(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
    }
    health
}

/// Link-quality figures SYS_STATUS carries (MAVLink: `drop_rate_comm` in c%, `errors_comm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CommFigures {
    /// Dropped incoming frames per 10 000 received, last period (SYS_STATUS `drop_rate_comm`).
    pub drop_rate_c_percent: u16,
    /// Dropped incoming frames in total, saturating (SYS_STATUS `errors_comm`).
    pub errors: u16,
}

/// The message of `stream` for snapshot `s`; `push` receives one message (four for the fault
/// estimate).
pub fn telemetry(
    stream: Stream,
    s: &Snapshot,
    home: &GeoOrigin,
    comm: CommFigures,
    mut push: impl FnMut(MavMessage),
) {
    let t_ms = time_boot_ms(s.time_us);
    let [roll, pitch, yaw] = s.euler_rad;
    let [p, q, r] = s.rates_frd_rad_s;
    let [x, y, z] = s.position_ned_m;
    let [vx, vy, vz] = s.velocity_ned_m_s;
    match stream {
        Stream::Attitude => push(MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t_ms,
            roll: f(roll),
            pitch: f(pitch),
            yaw: f(yaw),
            rollspeed: f(p),
            pitchspeed: f(q),
            yawspeed: f(r),
        })),
        Stream::AttitudeQuaternion => {
            let [w, i, j, k] = s.attitude_q_wxyz;
            push(MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: t_ms,
                q1: f(w),
                q2: f(i),
                q3: f(j),
                q4: f(k),
                rollspeed: f(p),
                pitchspeed: f(q),
                yawspeed: f(r),
                repr_offset_q: [0.0; 4],
            }))
        }
        Stream::AttitudeTarget => {
            let [rd, pd, yd] = s.target_euler_rad;
            let qd = UnitQuaternion::from_euler_angles(rd, pd, yd);
            let [drd, dpd, dyd] = s.target_euler_rate_rad_s;
            let body =
                dobc::kinematics::body_rates_from_euler(rd, pd, &Vector3::new(drd, dpd, dyd));
            let total: f64 = s.force_cmd_n.iter().sum();
            let thrust = if s.force_max_n > 0.0 {
                (total / (4.0 * s.force_max_n)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            push(MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA {
                time_boot_ms: t_ms,
                q: [f(qd.w), f(qd.i), f(qd.j), f(qd.k)],
                body_roll_rate: f(body.x),
                body_pitch_rate: f(body.y),
                body_yaw_rate: f(body.z),
                thrust: f(thrust),
                type_mask: AttitudeTargetTypemask::empty(),
            }))
        }
        Stream::LocalPositionNed => push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t_ms,
            x: f(x),
            y: f(y),
            z: f(z),
            vx: f(vx),
            vy: f(vy),
            vz: f(vz),
        })),
        Stream::GlobalPositionInt => {
            let (lat, lon, alt) = home.from_ned_m(&Vector3::new(x, y, z));
            let hdg_cdeg = yaw.to_degrees().rem_euclid(360.0) * 100.0;
            push(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: t_ms,
                lat,
                lon,
                alt,
                relative_alt: sat_i32(-z * 1000.0),
                vx: sat_i16(vx * 100.0),
                vy: sat_i16(vy * 100.0),
                vz: sat_i16(vz * 100.0),
                hdg: (hdg_cdeg.round() as u32 % 36_000) as u16,
            }))
        }
        Stream::PositionTargetLocalNed => {
            // h and ψ are always targets; x, y (with their rates and accelerations) only while
            // the position loop flies (a position-holding mode, a mission): else ignored.
            let horizontal_ignored = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
                | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE;
            let (x, y, vx, vy, ax, ay, mask) = match &s.target_horizontal {
                Some(h) => (
                    f(h.pos_ne_m[0]),
                    f(h.pos_ne_m[1]),
                    f(h.vel_ne_m_s[0]),
                    f(h.vel_ne_m_s[1]),
                    f(h.acc_ne_m_s2[0]),
                    f(h.acc_ne_m_s2[1]),
                    PositionTargetTypemask::empty(),
                ),
                None => (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, horizontal_ignored),
            };
            push(MavMessage::POSITION_TARGET_LOCAL_NED(
                POSITION_TARGET_LOCAL_NED_DATA {
                    time_boot_ms: t_ms,
                    x,
                    y,
                    z: f(-s.target_altitude_m),
                    vx,
                    vy,
                    vz: f(-s.target_climb_rate_m_s),
                    afx: ax,
                    afy: ay,
                    afz: 0.0,
                    yaw: f(s.target_euler_rad[2]),
                    yaw_rate: f(s.target_euler_rate_rad_s[2]),
                    type_mask: mask | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
                    coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                },
            ))
        }
        Stream::SysStatus => push(MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors_present(),
            onboard_control_sensors_enabled: sensors_present(),
            onboard_control_sensors_health: sys_status_health(s),
            load: 0,
            voltage_battery: u16::MAX,
            current_battery: -1,
            drop_rate_comm: comm.drop_rate_c_percent,
            errors_comm: comm.errors,
            errors_count1: 0,
            errors_count2: 0,
            errors_count3: 0,
            errors_count4: 0,
            battery_remaining: -1,
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
        })),
        Stream::ExtendedSysState => push(MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: match s.landed {
                LandedState::Undefined => MavLandedState::MAV_LANDED_STATE_UNDEFINED,
                LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
            },
        })),
        Stream::ActuatorOutputStatus => {
            let mut actuator = [0.0f32; 32];
            for (a, v) in actuator.iter_mut().zip(s.force_cmd_n) {
                *a = f(v);
            }
            push(MavMessage::ACTUATOR_OUTPUT_STATUS(
                ACTUATOR_OUTPUT_STATUS_DATA {
                    time_usec: s.time_us,
                    active: 0b1111,
                    actuator,
                },
            ))
        }
        Stream::FaultEstimate => {
            for (name, v) in FAULT_ESTIMATE_NAMES.iter().zip(s.df_hat_n) {
                push(named_value_float(name, v, t_ms));
            }
            if let Some(value) = s.recovery.value() {
                push(MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
                    time_boot_ms: t_ms,
                    value,
                    name: RECOVERY_NAME.into(),
                }));
            }
        }
        Stream::HomePosition => push(home_position(home, s.time_us)),
    }
}

/// `HOME_POSITION`: the geodetic origin of the local frame (home is NED (0, 0, 0)).
pub fn home_position(home: &GeoOrigin, time_us: u64) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: home.lat_e7,
        longitude: home.lon_e7,
        altitude: home.alt_mm,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: time_us,
    })
}

/// `AUTOPILOT_VERSION`.
pub fn autopilot_version() -> MavMessage {
    let mut custom = [0u8; 8];
    for (c, b) in custom.iter_mut().zip(b"ftquad".iter()) {
        *c = *b;
    }
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
        uid: 0x6674_7175_6164_0001, // "ftquad" + 1: one simulated vehicle
        flight_sw_version: flight_sw_version(),
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: custom,
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunks(ms: &[MavMessage]) -> Vec<(u16, u8, String)> {
        ms.iter()
            .map(|m| match m {
                MavMessage::STATUSTEXT(t) => (
                    t.id,
                    t.chunk_seq,
                    String::from_utf8(t.text.iter().copied().take_while(|b| *b != 0).collect())
                        .unwrap(),
                ),
                _ => panic!("{m:?}"),
            })
            .collect()
    }

    #[test]
    fn long_status_texts_go_as_mavlink_chunks_and_short_ones_as_before() {
        let short = "motor 2: thrust loss 30 % (2.1 N)";
        assert_eq!(
            statustexts(Severity::Warning, short),
            [statustext(Severity::Warning, short)]
        );
        assert_eq!(chunks(&statustexts(Severity::Warning, short))[0].0, 0);

        // 53 bytes: two chunks, one id, the second short (so it ends the text).
        let long = "SET_ATTITUDE_TARGET refused: q[0] = NaN is not finite";
        let c = chunks(&statustexts(Severity::Warning, long));
        assert_eq!(c.len(), 2);
        assert!(c[0].0 != 0 && c[0].0 == c[1].0);
        assert_eq!((c[0].1, c[1].1), (0, 1));
        assert_eq!(c[0].2.len(), 50);
        assert_eq!(format!("{}{}", c[0].2, c[1].2), long);
        // The next long text gets another id.
        let again = chunks(&statustexts(Severity::Warning, long));
        assert_ne!(again[0].0, c[0].0);

        // Exactly 100 bytes: two full chunks and an empty one that ends it.
        let hundred = "x".repeat(100);
        let c = chunks(&statustexts(Severity::Info, &hundred));
        assert_eq!(c.iter().map(|x| x.2.len()).collect::<Vec<_>>(), [50, 50, 0]);
        assert_eq!(c.iter().map(|x| x.1).collect::<Vec<_>>(), [0, 1, 2]);

        // Multi-byte characters are never split.
        let wide = "é".repeat(40); // 80 bytes
        let c = chunks(&statustexts(Severity::Info, &wide));
        assert_eq!(c.iter().map(|x| x.2.as_str()).collect::<String>(), wide);
        assert!(c.iter().all(|x| x.2.len() <= 50));
    }

    #[test]
    fn global_position_converts_units_and_heading() {
        let home = GeoOrigin::PX4_SITL_HOME;
        let s = Snapshot {
            position_ned_m: [0.0, 0.0, -5.0],
            velocity_ned_m_s: [0.0, 0.0, -1.25],
            euler_rad: [0.0, 0.0, -std::f64::consts::FRAC_PI_2],
            ..Snapshot::default()
        };
        let mut out = Vec::new();
        telemetry(
            Stream::GlobalPositionInt,
            &s,
            &home,
            CommFigures::default(),
            |m| out.push(m),
        );
        let MavMessage::GLOBAL_POSITION_INT(g) = &out[0] else {
            panic!()
        };
        assert_eq!((g.lat, g.lon), (home.lat_e7, home.lon_e7));
        assert_eq!(g.relative_alt, 5000);
        assert_eq!(g.alt, home.alt_mm + 5000);
        assert_eq!(g.vz, -125);
        assert_eq!(g.hdg, 27_000);
    }

    #[test]
    fn fault_estimate_is_four_named_values_and_motor_fault_clears_the_health_bit() {
        let mut s = Snapshot {
            df_hat_n: [0.0, -1.5, 0.0, 0.25],
            time_us: 12_345_678,
            ..Snapshot::default()
        };
        let mut out = Vec::new();
        telemetry(
            Stream::FaultEstimate,
            &s,
            &GeoOrigin::PX4_SITL_HOME,
            CommFigures::default(),
            |m| out.push(m),
        );
        let named: Vec<(String, f32, u32)> = out
            .iter()
            .map(|m| match m {
                MavMessage::NAMED_VALUE_FLOAT(d) => {
                    (d.name.to_str().unwrap().to_owned(), d.value, d.time_boot_ms)
                }
                _ => panic!(),
            })
            .collect();
        assert_eq!(named[1], ("DF2".to_owned(), -1.5, 12_345));
        assert_eq!(named.len(), 4);
        let motor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        assert!(sys_status_health(&s).contains(motor));
        s.motor_fault[1] = true;
        assert!(!sys_status_health(&s).contains(motor));
        // With a recovery: RECOVERY after the four estimates, 0 watching, N without motor N.
        for (state, value) in [
            (super::super::types::RecoveryState::Watching, 0),
            (
                super::super::types::RecoveryState::ThreeRotors { lost_motor: 2 },
                3,
            ),
        ] {
            s.recovery = state;
            let mut out = Vec::new();
            telemetry(
                Stream::FaultEstimate,
                &s,
                &GeoOrigin::PX4_SITL_HOME,
                CommFigures::default(),
                |m| out.push(m),
            );
            assert_eq!(out.len(), 5);
            match &out[4] {
                MavMessage::NAMED_VALUE_INT(d) => {
                    assert_eq!(d.name.to_str().unwrap(), RECOVERY_NAME);
                    assert_eq!((d.value, d.time_boot_ms), (value, 12_345));
                }
                m => panic!("{m:?}"),
            }
        }
        // No geofence: not present, not enabled, healthy (whatever else fails).
        let fence = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
        assert!(sys_status_health(&s).contains(fence) && !sensors_present().contains(fence));
    }

    #[test]
    fn attitude_target_is_the_reference_as_a_quaternion() {
        let s = Snapshot {
            target_euler_rad: [0.1, -0.05, 0.3],
            ..Snapshot::default()
        };
        let mut out = Vec::new();
        telemetry(
            Stream::AttitudeTarget,
            &s,
            &GeoOrigin::PX4_SITL_HOME,
            CommFigures::default(),
            |m| out.push(m),
        );
        let MavMessage::ATTITUDE_TARGET(t) = &out[0] else {
            panic!()
        };
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(t.q[0]),
            f64::from(t.q[1]),
            f64::from(t.q[2]),
            f64::from(t.q[3]),
        ));
        let (r, p, y) = q.euler_angles();
        assert!((r - 0.1).abs() < 1e-6 && (p + 0.05).abs() < 1e-6 && (y - 0.3).abs() < 1e-6);
    }
}
