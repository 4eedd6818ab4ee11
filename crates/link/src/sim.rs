//! The sim link (autopilot ⇄ plant-sim), PX4's simulator protocol: codecs between the project's
//! types and MAVLink messages, and the two typed ends ([`PlantLink`], [`AutopilotLink`]) over a
//! [`BlockingLink`]. `docs/sim-link.md` describes the protocol as implemented.
//!
//! Frames and units, fixed here once:
//! - `ODOMETRY`: `frame_id = MAV_FRAME_LOCAL_NED` (position NED [m]), quaternion `q = (w, x,
//!   y, z)` rotating body FRD into NED, body rates FRD [rad/s]. MAVLink defines
//!   `child_frame_id` as the frame of the velocity: we send the velocity in NED and say so with
//!   `child_frame_id = MAV_FRAME_LOCAL_NED` (no rotation, so ḣ is exact to f32). On receipt
//!   `MAV_FRAME_BODY_FRD` is accepted too (body velocity, rotated into NED with `q`).
//! - `HIL_STATE_QUATERNION`: position from lat/lon [degE7] and alt [mm] relative to a
//!   [`GeoOrigin`] (flat earth), velocities NED [cm/s] as integers.
//! - `HIL_SENSOR`: accelerometer [m/s²], gyro [rad/s], magnetometer [gauss], pressure [hPa],
//!   pressure altitude [m], temperature [°C], all FRD.
//! - `HIL_GPS`: position from lat/lon [degE7] and alt [mm] relative to a [`GeoOrigin`] (flat
//!   earth), velocity NED [cm/s] as integers, `fix_type` 3 (a fix with less than 3 is refused).
//! - `HIL_ACTUATOR_CONTROLS`: `controls[i]` the normalised command of motor i+1 in [0, 1]
//!   (values in [−1, 1] are accepted, as MAVLink allows), `mode` with
//!   `MAV_MODE_FLAG_SAFETY_ARMED` when armed, `flags` bit 0 in lockstep, `time_usec` the
//!   sample it answers.
//! - time: `time_usec` is sim time in µs.
//!
//! Every decoder validates what enters: non-finite or out-of-range fields refuse the whole
//! message ([`CodecError`]), the link counts it, and the caller keeps its last good value.

use crate::endpoint::Endpoint;
use crate::error::{CodecError, CommandError, LinkError};
use crate::frame::Frame;
use crate::transport::{BlockingLink, LinkStats, Wait};
use dobc::kinematics::RigidState;
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_GPS_DATA,
    HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, HilActuatorControlsFlags, HilSensorUpdatedFlags,
    MavAutopilot, MavCmd, MavEstimatorType, MavFrame, MavMessage, MavModeFlag, MavResult, MavState,
    MavType, ODOMETRY_DATA,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use plant::sensors::{GpsFix, SensorSample};
use plant::{FaultEvent, FaultKind, FaultSchedule};
use std::time::Duration;

/// System id of both ends (one vehicle).
pub const SYSTEM_ID: u8 = 1;
/// Component id of the autopilot (`MAV_COMP_ID_AUTOPILOT1`).
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;
/// Component id plant-sim sends as (any value works; receivers do not filter on it).
pub const PLANT_COMPONENT_ID: u8 = 51;
/// `FAILURE_UNIT_SYSTEM_MOTOR`.
pub const FAILURE_UNIT_SYSTEM_MOTOR: u8 = 101;
/// `FAILURE_TYPE_OK`: clear.
pub const FAILURE_TYPE_OK: u8 = 0;
/// `FAILURE_TYPE_OFF`: total loss.
pub const FAILURE_TYPE_OFF: u8 = 1;
/// `FAILURE_TYPE_SLOW` as MAVLink numbers it (pymavlink's `FAILURE_TYPE_SLOW`, MAVSDK).
pub const FAILURE_TYPE_SLOW: u8 = 5;
/// The number the first version of `docs/interface.md` gave `FAILURE_TYPE_SLOW`; MAVLink calls 3
/// `FAILURE_TYPE_GARBAGE`, which means nothing for a rotor's force, so both 3 and 5 are
/// accepted as the partial loss.
pub const FAILURE_TYPE_SLOW_INTERFACE_MD: u8 = 3;

/// Largest deviation of a received quaternion's norm from 1 that is renormalised rather than
/// refused (f32 components are exact to ~1e-7; 1e-3 leaves room for sloppy senders).
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Earth radius for the flat-earth lat/lon ↔ NED map [m] (WGS-84 equatorial).
const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// Standard gravity, for `HIL_STATE_QUATERNION` accelerations in mG.
const G0_M_S2: f64 = 9.806_65;

/// Sim time [µs] of a time in seconds (rounded to the microsecond).
pub fn time_usec(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e6).round() as u64
    } else {
        0
    }
}

/// Sim time [s] of a time in µs.
pub fn time_s(time_usec: u64) -> f64 {
    time_usec as f64 / 1e6
}

fn finite(message: &'static str, field: &'static str, value: f32) -> Result<f64, CodecError> {
    if value.is_finite() {
        Ok(f64::from(value))
    } else {
        Err(CodecError::NonFinite {
            message,
            field,
            value: f64::from(value),
        })
    }
}

fn quaternion(message: &'static str, q: [f32; 4]) -> Result<UnitQuaternion<f64>, CodecError> {
    const FIELDS: [&str; 4] = ["q[0]", "q[1]", "q[2]", "q[3]"];
    let mut c = [0.0; 4];
    for i in 0..4 {
        c[i] = finite(message, FIELDS[i], q[i])?;
    }
    let q = Quaternion::new(c[0], c[1], c[2], c[3]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(CodecError::BadQuaternion { message, norm });
    }
    Ok(UnitQuaternion::new_normalize(q))
}

fn quaternion_f32(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

/// A state sample on the sim link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSample {
    /// Sim time of the sample [µs].
    pub time_usec: u64,
    /// The state.
    pub state: RigidState,
}

/// `ODOMETRY` carrying `state` at `time_usec` (see the module doc for frames).
pub fn encode_odometry(time_usec: u64, state: &RigidState) -> MavMessage {
    let p = state.position_ned_m;
    let v = state.velocity_ned_m_s;
    let w = state.rates_frd_rad_s;
    let mut unknown_covariance = [0.0f32; 21];
    unknown_covariance[0] = f32::NAN;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: quaternion_f32(&state.attitude),
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        rollspeed: w.x as f32,
        pitchspeed: w.y as f32,
        yawspeed: w.z as f32,
        pose_covariance: unknown_covariance,
        velocity_covariance: unknown_covariance,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 100,
    })
}

/// The state in an `ODOMETRY` message (covariances are not used and not checked).
pub fn decode_odometry(d: &ODOMETRY_DATA) -> Result<StateSample, CodecError> {
    const M: &str = "ODOMETRY";
    if d.frame_id != MavFrame::MAV_FRAME_LOCAL_NED {
        return Err(CodecError::UnsupportedFrame {
            message: M,
            field: "frame_id",
            frame: format!("{:?}", d.frame_id),
            expected: "MAV_FRAME_LOCAL_NED",
        });
    }
    let attitude = quaternion(M, d.q)?;
    let position = Vector3::new(
        finite(M, "x", d.x)?,
        finite(M, "y", d.y)?,
        finite(M, "z", d.z)?,
    );
    let velocity = Vector3::new(
        finite(M, "vx", d.vx)?,
        finite(M, "vy", d.vy)?,
        finite(M, "vz", d.vz)?,
    );
    let rates = Vector3::new(
        finite(M, "rollspeed", d.rollspeed)?,
        finite(M, "pitchspeed", d.pitchspeed)?,
        finite(M, "yawspeed", d.yawspeed)?,
    );
    let velocity_ned = match d.child_frame_id {
        MavFrame::MAV_FRAME_LOCAL_NED => velocity,
        MavFrame::MAV_FRAME_BODY_FRD => attitude.transform_vector(&velocity),
        other => {
            return Err(CodecError::UnsupportedFrame {
                message: M,
                field: "child_frame_id",
                frame: format!("{other:?}"),
                expected: "MAV_FRAME_LOCAL_NED (velocity NED) or MAV_FRAME_BODY_FRD (velocity FRD)",
            });
        }
    };
    Ok(StateSample {
        time_usec: d.time_usec,
        state: RigidState {
            position_ned_m: position,
            velocity_ned_m_s: velocity_ned,
            attitude,
            rates_frd_rad_s: rates,
        },
    })
}

/// Geodetic origin of the local NED frame, for `HIL_STATE_QUATERNION`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GeoOrigin {
    /// Latitude [degE7].
    pub lat_e7: i32,
    /// Longitude [degE7].
    pub lon_e7: i32,
    /// Altitude (MSL) [mm]; the NED origin, h = 0.
    pub alt_mm: i32,
}

impl GeoOrigin {
    /// PX4 SITL's default home (Zürich Irchel park, 488 m).
    pub const PX4_SITL_HOME: GeoOrigin = GeoOrigin {
        lat_e7: 473_977_420,
        lon_e7: 85_455_940,
        alt_mm: 488_000,
    };

    fn cos_lat(&self) -> f64 {
        (f64::from(self.lat_e7) * 1e-7).to_radians().cos()
    }

    /// NED position of a geodetic point (flat earth around the origin).
    pub fn to_ned_m(&self, lat_e7: i32, lon_e7: i32, alt_mm: i32) -> Vector3<f64> {
        let dlat = (f64::from(lat_e7) - f64::from(self.lat_e7)) * 1e-7;
        let dlon = (f64::from(lon_e7) - f64::from(self.lon_e7)) * 1e-7;
        Vector3::new(
            dlat.to_radians() * EARTH_RADIUS_M,
            dlon.to_radians() * EARTH_RADIUS_M * self.cos_lat(),
            -(f64::from(alt_mm) - f64::from(self.alt_mm)) / 1000.0,
        )
    }

    /// Geodetic point (degE7, degE7, mm) of a NED position.
    pub fn from_ned_m(&self, ned_m: &Vector3<f64>) -> (i32, i32, i32) {
        let lat = f64::from(self.lat_e7) + (ned_m.x / EARTH_RADIUS_M).to_degrees() * 1e7;
        let lon = f64::from(self.lon_e7)
            + (ned_m.y / (EARTH_RADIUS_M * self.cos_lat())).to_degrees() * 1e7;
        let alt = f64::from(self.alt_mm) - ned_m.z * 1000.0;
        (sat_i32(lat), sat_i32(lon), sat_i32(alt))
    }
}

fn sat_i32(v: f64) -> i32 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}

fn sat_i16(v: f64) -> i16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// `HIL_STATE_QUATERNION` for `state` (what PX4-style simulators send), with `specific_force`
/// for the accelerometer fields [mG]. Velocities are rounded to cm/s and altitude to mm.
pub fn encode_hil_state_quaternion(
    time_usec: u64,
    state: &RigidState,
    specific_force_frd_m_s2: &Vector3<f64>,
    origin: &GeoOrigin,
) -> MavMessage {
    let (lat, lon, alt) = origin.from_ned_m(&state.position_ned_m);
    let v = state.velocity_ned_m_s * 100.0;
    let a = specific_force_frd_m_s2 / G0_M_S2 * 1000.0;
    let w = state.rates_frd_rad_s;
    let speed_cm_s = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec,
        attitude_quaternion: quaternion_f32(&state.attitude),
        rollspeed: w.x as f32,
        pitchspeed: w.y as f32,
        yawspeed: w.z as f32,
        lat,
        lon,
        alt,
        vx: sat_i16(v.x),
        vy: sat_i16(v.y),
        vz: sat_i16(v.z),
        ind_airspeed: speed_cm_s.round().min(f64::from(u16::MAX)) as u16,
        true_airspeed: speed_cm_s.round().min(f64::from(u16::MAX)) as u16,
        xacc: sat_i16(a.x),
        yacc: sat_i16(a.y),
        zacc: sat_i16(a.z),
    })
}

/// The state in a `HIL_STATE_QUATERNION` message, positions relative to `origin`.
pub fn decode_hil_state_quaternion(
    d: &HIL_STATE_QUATERNION_DATA,
    origin: &GeoOrigin,
) -> Result<StateSample, CodecError> {
    const M: &str = "HIL_STATE_QUATERNION";
    let attitude = quaternion(M, d.attitude_quaternion)?;
    let rates = Vector3::new(
        finite(M, "rollspeed", d.rollspeed)?,
        finite(M, "pitchspeed", d.pitchspeed)?,
        finite(M, "yawspeed", d.yawspeed)?,
    );
    for (field, v) in [("lat", d.lat), ("lon", d.lon)] {
        let limit = if field == "lat" {
            900_000_000
        } else {
            1_800_000_000
        };
        if v.abs() > limit {
            return Err(CodecError::OutOfRange {
                message: M,
                field,
                value: f64::from(v),
                range: "[-90°, 90°] / [-180°, 180°] in degE7",
            });
        }
    }
    Ok(StateSample {
        time_usec: d.time_usec,
        state: RigidState {
            position_ned_m: origin.to_ned_m(d.lat, d.lon, d.alt),
            velocity_ned_m_s: Vector3::new(f64::from(d.vx), f64::from(d.vy), f64::from(d.vz))
                / 100.0,
            attitude,
            rates_frd_rad_s: rates,
        },
    })
}

/// Every `HIL_SENSOR_UPDATED_*` bit of the fields we fill.
const HIL_SENSOR_ALL_FIELDS: u32 = 0x1FFF;

/// `HIL_SENSOR` carrying `s` at `time_usec`.
pub fn encode_hil_sensor(time_usec: u64, s: &SensorSample) -> MavMessage {
    MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
        time_usec,
        xacc: s.accel_frd_m_s2.x as f32,
        yacc: s.accel_frd_m_s2.y as f32,
        zacc: s.accel_frd_m_s2.z as f32,
        xgyro: s.gyro_frd_rad_s.x as f32,
        ygyro: s.gyro_frd_rad_s.y as f32,
        zgyro: s.gyro_frd_rad_s.z as f32,
        xmag: s.mag_frd_gauss.x as f32,
        ymag: s.mag_frd_gauss.y as f32,
        zmag: s.mag_frd_gauss.z as f32,
        abs_pressure: s.abs_pressure_hpa as f32,
        diff_pressure: 0.0,
        pressure_alt: s.pressure_alt_m as f32,
        temperature: s.temperature_degc as f32,
        fields_updated: HilSensorUpdatedFlags::from_bits_retain(HIL_SENSOR_ALL_FIELDS),
        id: 0,
    })
}

/// The sensor sample in a `HIL_SENSOR` message.
pub fn decode_hil_sensor(d: &HIL_SENSOR_DATA) -> Result<SensorSample, CodecError> {
    const M: &str = "HIL_SENSOR";
    Ok(SensorSample {
        time_s: time_s(d.time_usec),
        gyro_frd_rad_s: Vector3::new(
            finite(M, "xgyro", d.xgyro)?,
            finite(M, "ygyro", d.ygyro)?,
            finite(M, "zgyro", d.zgyro)?,
        ),
        accel_frd_m_s2: Vector3::new(
            finite(M, "xacc", d.xacc)?,
            finite(M, "yacc", d.yacc)?,
            finite(M, "zacc", d.zacc)?,
        ),
        mag_frd_gauss: Vector3::new(
            finite(M, "xmag", d.xmag)?,
            finite(M, "ymag", d.ymag)?,
            finite(M, "zmag", d.zmag)?,
        ),
        abs_pressure_hpa: finite(M, "abs_pressure", d.abs_pressure)?,
        pressure_alt_m: finite(M, "pressure_alt", d.pressure_alt)?,
        temperature_degc: finite(M, "temperature", d.temperature)?,
    })
}

/// `HIL_GPS` carrying `fix` at `time_usec`, its position relative to `origin`: a 3D fix with
/// PX4 SIH's reported accuracy (HDOP 0.7, VDOP 1.1, 10 satellites).
pub fn encode_hil_gps(time_usec: u64, fix: &GpsFix, origin: &GeoOrigin) -> MavMessage {
    let (lat, lon, alt) = origin.from_ned_m(&fix.position_ned_m);
    let v = fix.velocity_ned_m_s * 100.0;
    let ground_cm_s = v.x.hypot(v.y);
    let cog_cdeg = v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0;
    MavMessage::HIL_GPS(HIL_GPS_DATA {
        time_usec,
        lat,
        lon,
        alt,
        eph: 70,
        epv: 110,
        vel: if ground_cm_s.is_finite() {
            ground_cm_s.round().clamp(0.0, f64::from(u16::MAX - 1)) as u16
        } else {
            u16::MAX
        },
        vn: sat_i16(v.x),
        ve: sat_i16(v.y),
        vd: sat_i16(v.z),
        cog: if cog_cdeg.is_finite() {
            (cog_cdeg.round() as u16).min(35_999)
        } else {
            u16::MAX
        },
        fix_type: 3,
        satellites_visible: 10,
        id: 0,
        yaw: 0,
    })
}

/// The fix in a `HIL_GPS` message, in the NED frame around `origin`. Refused without a 3D fix
/// (`fix_type` < 3): the estimator must not be pulled towards a position the receiver itself
/// does not trust.
pub fn decode_hil_gps(d: &HIL_GPS_DATA, origin: &GeoOrigin) -> Result<GpsFix, CodecError> {
    if d.fix_type < 3 {
        return Err(CodecError::OutOfRange {
            message: "HIL_GPS",
            field: "fix_type",
            value: f64::from(d.fix_type),
            range: "3 ..= 8 (a 3D fix)",
        });
    }
    Ok(GpsFix {
        time_s: time_s(d.time_usec),
        position_ned_m: origin.to_ned_m(d.lat, d.lon, d.alt),
        velocity_ned_m_s: Vector3::new(f64::from(d.vn), f64::from(d.ve), f64::from(d.vd)) / 100.0,
    })
}

/// The autopilot's answer to one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorCommand {
    /// Sim time of the sample this answers [µs].
    pub time_usec: u64,
    /// Normalised command per motor (motors 1..4), nominally [0, 1].
    pub controls: [f64; 4],
    /// Motors armed.
    pub armed: bool,
    /// Sent in lockstep.
    pub lockstep: bool,
}

/// `HIL_ACTUATOR_CONTROLS` for `c`. Disarmed sends zeros whatever `c.controls` holds.
pub fn encode_actuator_controls(c: &ActuatorCommand) -> MavMessage {
    let mut controls = [0.0f32; 16];
    if c.armed {
        for (out, v) in controls.iter_mut().zip(c.controls) {
            *out = v as f32;
        }
    }
    let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if c.armed {
        mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    let flags = if c.lockstep {
        HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    } else {
        HilActuatorControlsFlags::empty()
    };
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: c.time_usec,
        flags,
        controls,
        mode,
    })
}

/// The command in a `HIL_ACTUATOR_CONTROLS` message: controls 0..4 must be finite and in
/// [−1, 1]; the other twelve channels are ignored.
pub fn decode_actuator_controls(
    d: &HIL_ACTUATOR_CONTROLS_DATA,
) -> Result<ActuatorCommand, CodecError> {
    const M: &str = "HIL_ACTUATOR_CONTROLS";
    const FIELDS: [&str; 4] = ["controls[0]", "controls[1]", "controls[2]", "controls[3]"];
    let mut controls = [0.0; 4];
    for i in 0..4 {
        let v = finite(M, FIELDS[i], d.controls[i])?;
        if !(-1.0..=1.0).contains(&v) {
            return Err(CodecError::OutOfRange {
                message: M,
                field: FIELDS[i],
                value: v,
                range: "[-1, 1]",
            });
        }
        controls[i] = v;
    }
    Ok(ActuatorCommand {
        time_usec: d.time_usec,
        controls,
        armed: d.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        lockstep: d
            .flags
            .contains(HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP),
    })
}

/// Which motors a failure command names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motors {
    /// All four (param3 = 0).
    All,
    /// One motor, 0-based (param3 = index + 1).
    One(usize),
}

impl Motors {
    fn indices(self) -> std::ops::Range<usize> {
        match self {
            Motors::All => 0..4,
            Motors::One(i) => i..i + 1,
        }
    }

    fn param3(self) -> f32 {
        match self {
            Motors::All => 0.0,
            Motors::One(i) => (i + 1) as f32,
        }
    }
}

/// A `MAV_CMD_INJECT_FAILURE` on motors, decoded and validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FailureCommand {
    /// `FAILURE_TYPE_OK`: end every fault of these motors from now on.
    Clear {
        /// The motors.
        motors: Motors,
    },
    /// `FAILURE_TYPE_OFF` (total loss) or `FAILURE_TYPE_SLOW` (partial loss of `fraction`),
    /// ramped in over `ramp_s` (0 = abrupt).
    Inject {
        /// The motors.
        motors: Motors,
        /// [`FaultKind::Total`] or [`FaultKind::Partial`].
        kind: FaultKind,
        /// Ramp-in time [s].
        ramp_s: f64,
    },
}

impl std::fmt::Display for Motors {
    /// As users number them: "motor 2", "all motors".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Motors::All => write!(f, "all motors"),
            Motors::One(i) => write!(f, "motor {}", i + 1),
        }
    }
}

/// A fraction as a percentage to 0.1 % (a param4 of 0.3 arrives as the f32 0.30000001).
fn percent(fraction: f64) -> String {
    let p = (fraction * 1000.0).round() / 10.0;
    if p.fract() == 0.0 {
        format!("{p:.0} %")
    } else {
        format!("{p:.1} %")
    }
}

impl std::fmt::Display for FailureCommand {
    /// For logs: "motor 2: partial loss of 30 % of its commanded force, abrupt".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailureCommand::Clear { motors } => write!(f, "{motors}: faults cleared"),
            FailureCommand::Inject {
                motors,
                kind,
                ramp_s,
            } => {
                match kind {
                    FaultKind::Total => write!(f, "{motors}: total loss")?,
                    FaultKind::Partial { fraction } => write!(
                        f,
                        "{motors}: partial loss of {} of the commanded force",
                        percent(*fraction)
                    )?,
                    FaultKind::Offset { bias_n, .. } => {
                        write!(f, "{motors}: loss of {bias_n:.3} N")?
                    }
                }
                if *ramp_s > 0.0 {
                    write!(
                        f,
                        ", ramped in over {} s",
                        (ramp_s * 1000.0).round() / 1000.0
                    )
                } else {
                    write!(f, ", abrupt")
                }
            }
        }
    }
}

/// Fraction of the commanded force lost by a `FAILURE_TYPE_SLOW` injection that leaves
/// param4 at NaN (MAVLink's "default" marker; MAVSDK's failure plugin always does).
pub const DEFAULT_SLOW_FRACTION: f64 = 0.5;

impl FailureCommand {
    /// Decodes a `COMMAND_LONG` (`command` must be `MAV_CMD_INJECT_FAILURE`): param1 unit
    /// (101 motors), param2 type (0 OK, 1 OFF, 5 or 3 SLOW), param3 motor (1..4, 0 all),
    /// param4 fraction lost for SLOW (0..1; NaN = [`DEFAULT_SLOW_FRACTION`]), param5 ramp time
    /// [s] (≥ 0; NaN = 0).
    pub fn from_command_long(d: &COMMAND_LONG_DATA) -> Result<Self, CommandError> {
        if d.command != MavCmd::MAV_CMD_INJECT_FAILURE {
            return Err(CommandError::Unsupported(format!(
                "{:?} is not MAV_CMD_INJECT_FAILURE",
                d.command
            )));
        }
        let integer = |name: &str, v: f32| -> Result<i64, CommandError> {
            if v.is_finite() && v.fract() == 0.0 {
                Ok(v as i64)
            } else {
                Err(CommandError::Denied(format!(
                    "{name} = {v} is not an integer"
                )))
            }
        };
        let unit = integer("param1 (failure unit)", d.param1)?;
        if unit != i64::from(FAILURE_UNIT_SYSTEM_MOTOR) {
            return Err(CommandError::Unsupported(format!(
                "failure unit {unit}: only FAILURE_UNIT_SYSTEM_MOTOR (101) is simulated"
            )));
        }
        let motor = integer("param3 (motor)", d.param3)?;
        let motors = match motor {
            0 => Motors::All,
            1..=4 => Motors::One((motor - 1) as usize),
            _ => {
                return Err(CommandError::Denied(format!(
                    "param3 (motor) = {motor}: expected 1..4, or 0 for all"
                )));
            }
        };
        let ramp_s = if d.param5.is_nan() {
            0.0
        } else {
            f64::from(d.param5)
        };
        if !(ramp_s.is_finite() && ramp_s >= 0.0) {
            return Err(CommandError::Denied(format!(
                "param5 (ramp time) = {ramp_s} s: expected ≥ 0"
            )));
        }
        let kind = integer("param2 (failure type)", d.param2)?;
        match u8::try_from(kind).unwrap_or(u8::MAX) {
            FAILURE_TYPE_OK => Ok(FailureCommand::Clear { motors }),
            FAILURE_TYPE_OFF => Ok(FailureCommand::Inject {
                motors,
                kind: FaultKind::Total,
                ramp_s,
            }),
            FAILURE_TYPE_SLOW | FAILURE_TYPE_SLOW_INTERFACE_MD => {
                // MAVLink's convention: NaN in an unused parameter means "use the default".
                // MAVSDK's failure plugin cannot send a size and sends NaN.
                let fraction = if d.param4.is_nan() {
                    DEFAULT_SLOW_FRACTION
                } else {
                    f64::from(d.param4)
                };
                if !(fraction.is_finite() && (0.0..=1.0).contains(&fraction)) {
                    return Err(CommandError::Denied(format!(
                        "param4 (fraction of force lost) = {fraction}: expected 0..1"
                    )));
                }
                Ok(FailureCommand::Inject {
                    motors,
                    kind: FaultKind::Partial { fraction },
                    ramp_s,
                })
            }
            _ => Err(CommandError::Unsupported(format!(
                "failure type {kind}: motors support OK (0), OFF (1) and SLOW (5, or 3 as interface.md numbers it)"
            ))),
        }
    }

    /// The `COMMAND_LONG` that carries this command to `target_system`/`target_component`.
    pub fn to_command_long(&self, target_system: u8, target_component: u8) -> COMMAND_LONG_DATA {
        let (motors, kind, fraction, ramp) = match *self {
            FailureCommand::Clear { motors } => (motors, FAILURE_TYPE_OK, 0.0, 0.0),
            FailureCommand::Inject {
                motors,
                kind: FaultKind::Partial { fraction },
                ramp_s,
            } => (motors, FAILURE_TYPE_SLOW, fraction as f32, ramp_s as f32),
            FailureCommand::Inject { motors, ramp_s, .. } => {
                (motors, FAILURE_TYPE_OFF, 0.0, ramp_s as f32)
            }
        };
        COMMAND_LONG_DATA {
            param1: f32::from(FAILURE_UNIT_SYSTEM_MOTOR),
            param2: f32::from(kind),
            param3: motors.param3(),
            param4: fraction,
            param5: ramp,
            param6: 0.0,
            param7: 0.0,
            command: MavCmd::MAV_CMD_INJECT_FAILURE,
            target_system,
            target_component,
            confirmation: 0,
        }
    }

    /// Applies the command to `faults` at sim time `t_s`: a clear ends the motors' faults
    /// (scheduled ones included) from `t_s` on; an injection adds a permanent event starting at
    /// `t_s` to each motor (on top of any fault it has).
    pub fn apply(&self, faults: &mut FaultSchedule, t_s: f64) {
        match *self {
            FailureCommand::Clear {
                motors: Motors::All,
            } => faults.clear(None, t_s),
            FailureCommand::Clear {
                motors: Motors::One(m),
            } => faults.clear(Some(m), t_s),
            FailureCommand::Inject {
                motors,
                kind,
                ramp_s,
            } => {
                for motor in motors.indices() {
                    faults.replace(FaultEvent {
                        motor,
                        start_s: t_s,
                        ramp_s,
                        end_s: None,
                        kind,
                    });
                }
            }
        }
    }
}

/// The result of a command, as `COMMAND_ACK` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// `MAV_RESULT_ACCEPTED`.
    Accepted,
    /// `MAV_RESULT_DENIED`: bad parameters.
    Denied,
    /// `MAV_RESULT_UNSUPPORTED`.
    Unsupported,
    /// `MAV_RESULT_FAILED`.
    Failed,
    /// `MAV_RESULT_TEMPORARILY_REJECTED`.
    TemporarilyRejected,
    /// Any other result.
    Other,
}

impl CommandOutcome {
    /// From a MAVLink result.
    pub fn from_result(r: MavResult) -> Self {
        match r {
            MavResult::MAV_RESULT_ACCEPTED => Self::Accepted,
            MavResult::MAV_RESULT_DENIED => Self::Denied,
            MavResult::MAV_RESULT_UNSUPPORTED => Self::Unsupported,
            MavResult::MAV_RESULT_FAILED => Self::Failed,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED => Self::TemporarilyRejected,
            _ => Self::Other,
        }
    }

    /// To a MAVLink result.
    pub fn result(self) -> MavResult {
        match self {
            Self::Accepted => MavResult::MAV_RESULT_ACCEPTED,
            Self::Denied => MavResult::MAV_RESULT_DENIED,
            Self::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
            Self::Failed | Self::Other => MavResult::MAV_RESULT_FAILED,
            Self::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        }
    }
}

/// `COMMAND_ACK` for `command` with `result`, addressed to the sender.
pub fn command_ack(
    command: MavCmd,
    result: MavResult,
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system,
        target_component,
    })
}

/// `HEARTBEAT` of a sim-link end. plant-sim sends `MAV_STATE_POWEROFF` as its last words.
fn sim_heartbeat(mavtype: MavType, autopilot: MavAutopilot, state: MavState) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype,
        autopilot,
        base_mode: MavModeFlag::empty(),
        system_status: state,
        mavlink_version: 3,
    })
}

/// Counters of one sim-link end above the framing level.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimStats {
    /// Messages refused by validation ([`CodecError`]).
    pub refused: u64,
    /// Valid messages this end has no use for.
    pub ignored: u64,
}

/// What plant-sim receives.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantIn {
    /// An actuator answer.
    Actuators(ActuatorCommand),
    /// A forwarded failure injection (or why it cannot be carried out), with the sender to
    /// acknowledge.
    InjectFailure {
        /// The decoded command.
        command: Result<FailureCommand, CommandError>,
        /// Sender system and component, for the `COMMAND_ACK`.
        from: (u8, u8),
    },
    /// A `HEARTBEAT` (the autopilot announcing itself).
    Heartbeat,
    /// A message refused by validation (already counted).
    Refused(CodecError),
    /// Some other valid message (already counted).
    Ignored,
}

/// plant-sim's end of the sim link.
#[derive(Debug)]
pub struct PlantLink {
    link: BlockingLink,
    stats: SimStats,
}

impl PlantLink {
    /// Opens `endpoint` (normally `udpin:`).
    pub fn open(endpoint: &Endpoint, connect_timeout: Duration) -> Result<Self, LinkError> {
        Ok(Self {
            link: BlockingLink::open(endpoint, SYSTEM_ID, PLANT_COMPONENT_ID, connect_timeout)?,
            stats: SimStats::default(),
        })
    }

    /// The transport.
    pub fn transport(&mut self) -> &mut BlockingLink {
        &mut self.link
    }

    /// Framing counters.
    pub fn link_stats(&self) -> &LinkStats {
        self.link.stats()
    }

    /// Validation counters.
    pub fn stats(&self) -> &SimStats {
        &self.stats
    }

    /// Sends one step's sample, `HIL_SENSOR` then `ODOMETRY`, in one datagram. `false` when
    /// no autopilot has announced itself yet.
    pub fn send_sample(
        &mut self,
        time_usec: u64,
        state: &RigidState,
        sensors: &SensorSample,
    ) -> Result<bool, LinkError> {
        self.send_sample_with_gps(time_usec, state, sensors, None)
    }

    /// Sends one step's sample, `HIL_SENSOR`, then `HIL_GPS` when a fix is due (its position
    /// around [`GeoOrigin::PX4_SITL_HOME`]), then `ODOMETRY`, in one datagram.
    pub fn send_sample_with_gps(
        &mut self,
        time_usec: u64,
        state: &RigidState,
        sensors: &SensorSample,
        gps: Option<&GpsFix>,
    ) -> Result<bool, LinkError> {
        self.link.queue(&encode_hil_sensor(time_usec, sensors));
        if let Some(fix) = gps {
            self.link
                .queue(&encode_hil_gps(time_usec, fix, &GeoOrigin::PX4_SITL_HOME));
        }
        self.link.queue(&encode_odometry(time_usec, state));
        self.link.flush()
    }

    /// Acknowledges a failure injection.
    pub fn send_inject_ack(
        &mut self,
        outcome: CommandOutcome,
        to: (u8, u8),
    ) -> Result<bool, LinkError> {
        self.link.send(&command_ack(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            outcome.result(),
            to.0,
            to.1,
        ))
    }

    /// Announces plant-sim; `stopping` says it is about to exit (`MAV_STATE_POWEROFF`), so a
    /// lockstep autopilot stops too.
    pub fn send_heartbeat(&mut self, stopping: bool) -> Result<bool, LinkError> {
        let state = if stopping {
            MavState::MAV_STATE_POWEROFF
        } else {
            MavState::MAV_STATE_ACTIVE
        };
        self.link.send(&sim_heartbeat(
            MavType::MAV_TYPE_GENERIC,
            MavAutopilot::MAV_AUTOPILOT_INVALID,
            state,
        ))
    }

    /// The next message, waiting as `wait` allows.
    pub fn recv(&mut self, wait: Wait) -> Result<Option<PlantIn>, LinkError> {
        let Some(frame) = self.link.recv(wait)? else {
            return Ok(None);
        };
        let from = sender(&frame);
        let msg = match frame.message {
            MavMessage::HIL_ACTUATOR_CONTROLS(d) => match decode_actuator_controls(&d) {
                Ok(c) => PlantIn::Actuators(c),
                Err(e) => PlantIn::Refused(e),
            },
            MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_INJECT_FAILURE => {
                PlantIn::InjectFailure {
                    command: FailureCommand::from_command_long(&d),
                    from,
                }
            }
            MavMessage::HEARTBEAT(_) => PlantIn::Heartbeat,
            _ => PlantIn::Ignored,
        };
        match &msg {
            PlantIn::Refused(_) => self.stats.refused += 1,
            PlantIn::Ignored => self.stats.ignored += 1,
            _ => {}
        }
        Ok(Some(msg))
    }
}

fn sender(frame: &Frame) -> (u8, u8) {
    (
        u8::try_from(frame.header.system_id).unwrap_or(u8::MAX),
        frame.header.component_id,
    )
}

/// What the autopilot receives.
#[derive(Debug, Clone, PartialEq)]
pub enum AutopilotIn {
    /// A state sample (`ODOMETRY` or `HIL_STATE_QUATERNION`).
    State(StateSample),
    /// A `HIL_SENSOR` sample.
    Sensors(SensorSample),
    /// A `HIL_GPS` fix, NED around the link's [`GeoOrigin`].
    Gps(GpsFix),
    /// The plant's answer to a forwarded command.
    CommandAck {
        /// MAVLink command id.
        command: u16,
        /// Its result.
        outcome: CommandOutcome,
    },
    /// The plant announced it is stopping (`HEARTBEAT` with `MAV_STATE_POWEROFF`).
    PlantStopping,
    /// Any other `HEARTBEAT` from the plant.
    Heartbeat,
    /// A message refused by validation (already counted).
    Refused(CodecError),
    /// Some other valid message (already counted).
    Ignored,
}

/// Which state message a sample came in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateSource {
    /// `ODOMETRY` (floats).
    Odometry,
    /// `HIL_STATE_QUATERNION` (cm/s, mm integers).
    HilStateQuaternion,
}

/// The autopilot's end of the sim link.
#[derive(Debug)]
pub struct AutopilotLink {
    link: BlockingLink,
    stats: SimStats,
    origin: Option<GeoOrigin>,
    last_source: Option<StateSource>,
}

impl AutopilotLink {
    /// Opens `endpoint` (normally `udpout:` or `tcpout:`). `origin` is the geodetic origin
    /// for `HIL_STATE_QUATERNION`; `None` takes the first such sample's position (h = 0
    /// there).
    pub fn open(
        endpoint: &Endpoint,
        connect_timeout: Duration,
        origin: Option<GeoOrigin>,
    ) -> Result<Self, LinkError> {
        Ok(Self {
            link: BlockingLink::open(endpoint, SYSTEM_ID, AUTOPILOT_COMPONENT_ID, connect_timeout)?,
            stats: SimStats::default(),
            origin,
            last_source: None,
        })
    }

    /// The transport.
    pub fn transport(&mut self) -> &mut BlockingLink {
        &mut self.link
    }

    /// Framing counters.
    pub fn link_stats(&self) -> &LinkStats {
        self.link.stats()
    }

    /// Validation counters.
    pub fn stats(&self) -> &SimStats {
        &self.stats
    }

    /// The geodetic origin in use, once known.
    pub fn origin(&self) -> Option<GeoOrigin> {
        self.origin
    }

    /// Which message the last state sample came in.
    pub fn last_state_source(&self) -> Option<StateSource> {
        self.last_source
    }

    /// Announces the autopilot (so a `udpin` plant learns where to send).
    pub fn send_heartbeat(&mut self, armed: bool, custom_mode: u32) -> Result<bool, LinkError> {
        self.link.send(&crate::gcs::heartbeat(armed, custom_mode))
    }

    /// Sends an actuator answer.
    pub fn send_actuators(&mut self, c: &ActuatorCommand) -> Result<bool, LinkError> {
        self.link.send(&encode_actuator_controls(c))
    }

    /// Forwards a failure injection to the plant.
    pub fn send_inject_failure(&mut self, c: &FailureCommand) -> Result<bool, LinkError> {
        self.link.send(&MavMessage::COMMAND_LONG(
            c.to_command_long(SYSTEM_ID, PLANT_COMPONENT_ID),
        ))
    }

    /// The next message, waiting as `wait` allows.
    pub fn recv(&mut self, wait: Wait) -> Result<Option<AutopilotIn>, LinkError> {
        let Some(frame) = self.link.recv(wait)? else {
            return Ok(None);
        };
        let msg = match frame.message {
            MavMessage::ODOMETRY(d) => match decode_odometry(&d) {
                Ok(s) => {
                    self.last_source = Some(StateSource::Odometry);
                    AutopilotIn::State(s)
                }
                Err(e) => AutopilotIn::Refused(e),
            },
            MavMessage::HIL_STATE_QUATERNION(d) => {
                let origin = *self.origin.get_or_insert(GeoOrigin {
                    lat_e7: d.lat,
                    lon_e7: d.lon,
                    alt_mm: d.alt,
                });
                match decode_hil_state_quaternion(&d, &origin) {
                    Ok(s) => {
                        self.last_source = Some(StateSource::HilStateQuaternion);
                        AutopilotIn::State(s)
                    }
                    Err(e) => AutopilotIn::Refused(e),
                }
            }
            MavMessage::HIL_SENSOR(d) => match decode_hil_sensor(&d) {
                Ok(s) => AutopilotIn::Sensors(s),
                Err(e) => AutopilotIn::Refused(e),
            },
            MavMessage::HIL_GPS(d) => {
                // Without a configured origin the first fix (or state message) sets it.
                let origin = *self.origin.get_or_insert(GeoOrigin {
                    lat_e7: d.lat,
                    lon_e7: d.lon,
                    alt_mm: d.alt,
                });
                match decode_hil_gps(&d, &origin) {
                    Ok(g) => AutopilotIn::Gps(g),
                    Err(e) => AutopilotIn::Refused(e),
                }
            }
            MavMessage::COMMAND_ACK(d) => AutopilotIn::CommandAck {
                command: d.command as u16,
                outcome: CommandOutcome::from_result(d.result),
            },
            MavMessage::HEARTBEAT(d) if d.system_status == MavState::MAV_STATE_POWEROFF => {
                AutopilotIn::PlantStopping
            }
            MavMessage::HEARTBEAT(_) => AutopilotIn::Heartbeat,
            _ => AutopilotIn::Ignored,
        };
        match &msg {
            AutopilotIn::Refused(_) => self.stats.refused += 1,
            AutopilotIn::Ignored => self.stats.ignored += 1,
            _ => {}
        }
        Ok(Some(msg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dobc::kinematics::{paper_state, rigid_state};
    use dobc::{State, Vec4};

    fn sample_state() -> RigidState {
        let s = State::new(
            Vec4::new(0.1, -0.05, 0.3, 4.2),
            Vec4::new(0.02, -0.01, 0.03, 0.7),
        );
        let mut r = rigid_state(&s, [1.5, -2.0], [0.3, -0.2]);
        r.velocity_ned_m_s.z = -0.7;
        r
    }

    fn unwrap_odometry(m: MavMessage) -> ODOMETRY_DATA {
        let MavMessage::ODOMETRY(d) = m else { panic!() };
        d
    }

    #[test]
    fn hil_gps_round_trips_to_its_integer_resolution() {
        let origin = GeoOrigin::PX4_SITL_HOME;
        let fix = GpsFix {
            time_s: 1.25,
            position_ned_m: Vector3::new(12.345, -6.789, -4.321),
            velocity_ned_m_s: Vector3::new(1.234, -0.456, 0.078),
        };
        let MavMessage::HIL_GPS(d) = encode_hil_gps(time_usec(fix.time_s), &fix, &origin) else {
            panic!()
        };
        assert_eq!(d.fix_type, 3);
        let back = decode_hil_gps(&d, &origin).unwrap();
        assert_eq!(back.time_s, 1.25);
        // degE7 is 1.1 cm of latitude (0.75 cm of longitude here): half of it after rounding;
        // altitude to the mm; velocities to the cm/s.
        assert!((back.position_ned_m - fix.position_ned_m).xy().amax() < 0.006);
        assert!((back.position_ned_m.z - fix.position_ned_m.z).abs() <= 0.0005 + 1e-9);
        assert!((back.velocity_ned_m_s - fix.velocity_ned_m_s).amax() <= 0.005 + 1e-9);
        let no_fix = HIL_GPS_DATA { fix_type: 2, ..d };
        assert!(matches!(
            decode_hil_gps(&no_fix, &origin),
            Err(CodecError::OutOfRange {
                field: "fix_type",
                ..
            })
        ));
    }

    #[test]
    fn odometry_round_trips_to_f32_precision() {
        let s = sample_state();
        let back = decode_odometry(&unwrap_odometry(encode_odometry(12_345_000, &s))).unwrap();
        assert_eq!(back.time_usec, 12_345_000);
        // f32 has a 24-bit mantissa: relative error ≤ 6e-8 per component.
        assert!((back.state.position_ned_m - s.position_ned_m).amax() < 5e-7);
        assert!((back.state.velocity_ned_m_s - s.velocity_ned_m_s).amax() < 1e-7);
        assert!((back.state.rates_frd_rad_s - s.rates_frd_rad_s).amax() < 1e-8);
        assert!(back.state.attitude.angle_to(&s.attitude) < 1e-6);
        let (a, b) = (paper_state(&s), paper_state(&back.state));
        assert!(
            (a.xi1 - b.xi1).amax() < 5e-7 && (a.xi2 - b.xi2).amax() < 1e-6,
            "{:?} {:?}",
            a,
            b
        );
    }

    #[test]
    fn odometry_with_body_velocity_is_rotated_into_ned() {
        let s = sample_state();
        let mut d = unwrap_odometry(encode_odometry(1, &s));
        let body = s.attitude.inverse_transform_vector(&s.velocity_ned_m_s);
        (d.vx, d.vy, d.vz) = (body.x as f32, body.y as f32, body.z as f32);
        d.child_frame_id = MavFrame::MAV_FRAME_BODY_FRD;
        let back = decode_odometry(&d).unwrap();
        assert!((back.state.velocity_ned_m_s - s.velocity_ned_m_s).amax() < 1e-6);
    }

    #[test]
    fn odometry_with_nan_or_a_bad_quaternion_or_frame_is_refused() {
        let good = unwrap_odometry(encode_odometry(1, &sample_state()));
        let mut d = good.clone();
        d.vz = f32::NAN;
        assert!(matches!(
            decode_odometry(&d),
            Err(CodecError::NonFinite { field: "vz", .. })
        ));
        let mut d = good.clone();
        d.q = [0.0; 4];
        assert!(matches!(
            decode_odometry(&d),
            Err(CodecError::BadQuaternion { .. })
        ));
        let mut d = good.clone();
        d.q[2] = f32::INFINITY;
        assert!(matches!(
            decode_odometry(&d),
            Err(CodecError::NonFinite { field: "q[2]", .. })
        ));
        let mut d = good;
        d.frame_id = MavFrame::MAV_FRAME_GLOBAL;
        assert!(matches!(
            decode_odometry(&d),
            Err(CodecError::UnsupportedFrame {
                field: "frame_id",
                ..
            })
        ));
    }

    #[test]
    fn hil_state_quaternion_round_trips_to_cm_s_and_mm() {
        let s = sample_state();
        let origin = GeoOrigin::PX4_SITL_HOME;
        let MavMessage::HIL_STATE_QUATERNION(d) =
            encode_hil_state_quaternion(5, &s, &Vector3::new(0.0, 0.0, -9.81), &origin)
        else {
            panic!()
        };
        assert_eq!(d.zacc, -1000, "specific force in mG");
        let back = decode_hil_state_quaternion(&d, &origin).unwrap();
        // Altitude is in mm, velocities in cm/s; degE7 latitude is ~1.1 cm.
        assert!((back.state.position_ned_m.z - s.position_ned_m.z).abs() <= 0.0005 + 1e-12);
        assert!((back.state.position_ned_m.xy() - s.position_ned_m.xy()).amax() < 0.02);
        assert!((back.state.velocity_ned_m_s - s.velocity_ned_m_s).amax() <= 0.005 + 1e-12);
        assert!(back.state.attitude.angle_to(&s.attitude) < 1e-6);
    }

    #[test]
    fn actuator_controls_round_trip_and_refuse_nan_and_out_of_range() {
        let c = ActuatorCommand {
            time_usec: 7000,
            controls: [0.5, 0.25, 0.125, 1.0],
            armed: true,
            lockstep: true,
        };
        let MavMessage::HIL_ACTUATOR_CONTROLS(mut d) = encode_actuator_controls(&c) else {
            panic!()
        };
        assert!(d.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(d.flags.bits() & 1, 1);
        assert_eq!(decode_actuator_controls(&d).unwrap(), c);
        d.controls[1] = f32::NAN;
        assert!(matches!(
            decode_actuator_controls(&d),
            Err(CodecError::NonFinite {
                field: "controls[1]",
                ..
            })
        ));
        d.controls[1] = 1.5;
        assert!(matches!(
            decode_actuator_controls(&d),
            Err(CodecError::OutOfRange { .. })
        ));
        let MavMessage::HIL_ACTUATOR_CONTROLS(d) =
            encode_actuator_controls(&ActuatorCommand { armed: false, ..c })
        else {
            panic!()
        };
        assert_eq!(d.controls[0], 0.0, "disarmed sends zero");
        assert!(!d.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    }

    fn inject(p2: f32, p3: f32, p4: f32, p5: f32) -> COMMAND_LONG_DATA {
        COMMAND_LONG_DATA {
            param1: 101.0,
            param2: p2,
            param3: p3,
            param4: p4,
            param5: p5,
            command: MavCmd::MAV_CMD_INJECT_FAILURE,
            ..COMMAND_LONG_DATA::default()
        }
    }

    #[test]
    fn inject_failure_decodes_to_fault_events_and_back() {
        let slow = FailureCommand::from_command_long(&inject(5.0, 2.0, 0.3, 1.0)).unwrap();
        assert_eq!(
            slow,
            FailureCommand::Inject {
                motors: Motors::One(1),
                kind: FaultKind::Partial {
                    fraction: 0.3f32 as f64
                },
                ramp_s: 1.0
            }
        );
        assert_eq!(
            FailureCommand::from_command_long(&inject(3.0, 2.0, 0.3, 1.0)).unwrap(),
            slow,
            "3 as interface.md numbers it"
        );
        assert_eq!(
            FailureCommand::from_command_long(&slow.to_command_long(1, 51)).unwrap(),
            slow
        );
        let off = FailureCommand::from_command_long(&inject(1.0, 0.0, f32::NAN, f32::NAN)).unwrap();
        assert_eq!(
            off,
            FailureCommand::Inject {
                motors: Motors::All,
                kind: FaultKind::Total,
                ramp_s: 0.0
            }
        );

        // MAVSDK's failure plugin: SLOW with NaN size and ramp → the default fraction, abrupt.
        assert_eq!(
            FailureCommand::from_command_long(&inject(5.0, 2.0, f32::NAN, f32::NAN)).unwrap(),
            FailureCommand::Inject {
                motors: Motors::One(1),
                kind: FaultKind::Partial {
                    fraction: DEFAULT_SLOW_FRACTION
                },
                ramp_s: 0.0
            }
        );

        let mut faults = FaultSchedule::default();
        slow.apply(&mut faults, 3.0);
        assert_eq!(faults.events().len(), 1);
        assert_eq!(
            (faults.events()[0].motor, faults.events()[0].start_s),
            (1, 3.0)
        );
        let cmd = dobc::Vec4::repeat(5.0);
        assert!((faults.delta_f(10.0, &cmd)[1] + 1.5).abs() < 1e-6);
        FailureCommand::from_command_long(&inject(0.0, 2.0, 0.0, 0.0))
            .unwrap()
            .apply(&mut faults, 11.0);
        assert_eq!(faults.delta_f(12.0, &cmd)[1], 0.0, "FAILURE_TYPE_OK clears");
    }

    #[test]
    fn inject_failure_refuses_bad_parameters_and_unsupported_variants() {
        let denied = [
            inject(5.0, 7.0, 0.3, 0.0),
            inject(5.0, 1.0, 1.5, 0.0),
            inject(5.0, 1.0, 0.3, -1.0),
            inject(5.0, 1.5, 0.3, 0.0),
        ];
        for d in denied {
            assert_eq!(
                FailureCommand::from_command_long(&d).unwrap_err().result(),
                MavResult::MAV_RESULT_DENIED,
                "{d:?}"
            );
        }
        let mut gps = inject(1.0, 1.0, 0.0, 0.0);
        gps.param1 = 0.0;
        for d in [gps, inject(2.0, 1.0, 0.0, 0.0)] {
            assert_eq!(
                FailureCommand::from_command_long(&d).unwrap_err().result(),
                MavResult::MAV_RESULT_UNSUPPORTED
            );
        }
    }
}

#[cfg(test)]
mod failure_text {
    use super::*;

    #[test]
    fn failure_commands_read_as_users_number_motors_with_rounded_fractions() {
        let partial = FailureCommand::Inject {
            motors: Motors::One(1),
            kind: FaultKind::Partial {
                fraction: f64::from(0.3f32),
            },
            ramp_s: 0.0,
        };
        assert_eq!(
            partial.to_string(),
            "motor 2: partial loss of 30 % of the commanded force, abrupt"
        );
        let total = FailureCommand::Inject {
            motors: Motors::All,
            kind: FaultKind::Total,
            ramp_s: f64::from(1.5f32),
        };
        assert_eq!(
            total.to_string(),
            "all motors: total loss, ramped in over 1.5 s"
        );
        let clear = FailureCommand::Clear {
            motors: Motors::One(3),
        };
        assert_eq!(clear.to_string(), "motor 4: faults cleared");
        assert_eq!(percent(f64::from(0.125f32)), "12.5 %");
    }
}
