//! What the control loop and the GCS side exchange, in the project's own types (no MAVLink
//! message appears here): [`Request`]s in (commands, setpoints, parameter changes),
//! [`Snapshot`]s and [`Event`]s out.

use super::mode::Px4Mode;
use crate::sim::{CommandOutcome, FailureCommand};
use fcs::text::Text;
use std::net::SocketAddr;

/// Where a request came from: the GCS link, the peer address on it, and the sender's MAVLink
/// system and component (the `COMMAND_ACK` goes back to them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// Index of the GCS link (order of the `--gcs` list).
    pub link: usize,
    /// The peer's UDP address.
    pub peer: SocketAddr,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
}

/// A command waiting for its answer: hand it back to [`crate::gcs::ControlPort::ack`]. It
/// carries the MAVLink command id so the answer names the right command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ticket {
    pub(crate) origin: Origin,
    pub(crate) command: u16,
}

impl Ticket {
    /// Where the command came from.
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// The MAVLink command id (`MAV_CMD_*`), for logs.
    pub fn command_id(&self) -> u16 {
        self.command
    }
}

/// A vehicle command from a ground tool, decoded and checked for well-formed parameters.
/// The control loop decides whether it can be carried out (prearm checks, mode rules) and
/// answers through [`crate::gcs::ControlPort::ack`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleCommand {
    /// `MAV_CMD_COMPONENT_ARM_DISARM` param1 = 1; `force` when param2 = 21196.
    Arm {
        /// Skip the prearm checks (PX4's magic number 21196).
        force: bool,
    },
    /// `MAV_CMD_COMPONENT_ARM_DISARM` param1 = 0; `force` when param2 = 21196 (disarm in air).
    Disarm {
        /// Disarm even in the air.
        force: bool,
    },
    /// `MAV_CMD_NAV_TAKEOFF`: climb to `altitude_m` above home (param7); `None` when param7
    /// is NaN or 0 (use `MIS_TAKEOFF_ALT`).
    Takeoff {
        /// Target altitude above home [m], if given.
        altitude_m: Option<f64>,
    },
    /// `MAV_CMD_NAV_LAND`: descend where we are and disarm on touchdown.
    Land,
    /// `MAV_CMD_DO_SET_MODE` with `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`: switch to this mode.
    SetMode(Px4Mode),
    /// `MAV_CMD_INJECT_FAILURE`, to forward to the plant on the sim link; its `COMMAND_ACK`
    /// is relayed back with [`crate::gcs::ControlPort::ack`].
    InjectFailure(FailureCommand),
    /// `MAV_CMD_NAV_RETURN_TO_LAUNCH`: AUTO.RTL.
    ReturnToLaunch,
    /// `MAV_CMD_MISSION_START`: fly the uploaded mission from item param1 (`None`: the current
    /// item; param1 = 0 and param2 = 0, MAVSDK's default, mean "from the current item" as in PX4).
    MissionStart {
        /// First item, if given.
        first: Option<u16>,
    },
    /// `MAV_CMD_DO_REPOSITION`, converted to the local NED frame around home: `None` keeps
    /// that axis's current target (NaN on the wire, or `INT32_MAX` in `COMMAND_INT` x/y).
    Reposition {
        /// Target (north, east) [m].
        pos_ne_m: Option<[f64; 2]>,
        /// Target altitude above the NED origin, h = −z [m].
        alt_m: Option<f64>,
        /// Target yaw [rad] (param4, in radians as PX4 reads it).
        yaw_rad: Option<f64>,
        /// Ground speed [m/s] (param1; −1, 0 or NaN: the default).
        speed_m_s: Option<f64>,
        /// param2 bit 0, `MAV_DO_REPOSITION_FLAGS_CHANGE_MODE`: switch to AUTO.LOITER.
        change_mode: bool,
    },
}

/// A setpoint streamed by a ground tool (accepted in OFFBOARD; the stream also keeps OFFBOARD
/// alive). Values are finite: non-finite setpoints are refused at the link with a
/// `STATUSTEXT` and never reach the control loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setpoint {
    /// `SET_ATTITUDE_TARGET`: attitude as roll, pitch, yaw (ZYX Euler angles of the
    /// quaternion, body FRD → NED) [rad].
    Attitude {
        /// φ reference [rad].
        roll_rad: f64,
        /// θ reference [rad].
        pitch_rad: f64,
        /// ψ reference [rad].
        yaw_rad: f64,
        /// The quaternion as sent, (w, x, y, z), normalised.
        q_wxyz: [f64; 4],
        /// Collective thrust 0..1 when the sender did not mask it out (the altitude loop
        /// owns thrust here; it is passed on for information).
        thrust: Option<f64>,
    },
    /// `SET_POSITION_TARGET_LOCAL_NED` (`MAV_FRAME_LOCAL_NED`; `MAV_FRAME_BODY_NED` or
    /// `BODY_OFFSET_NED` for velocities and yaw rate, vz taken as NED): the fields the
    /// controller follows for altitude and yaw; x, y and vx, vy travel in [`Setpoint::Horizontal`].
    Position {
        /// Altitude reference h = −z [m], when z is not masked out.
        altitude_m: Option<f64>,
        /// Climb-rate request −vz [m/s], when vz is not masked out and z is.
        climb_rate_m_s: Option<f64>,
        /// Yaw reference [rad], when not masked out.
        yaw_rad: Option<f64>,
        /// Yaw-rate request [rad/s], when not masked out and yaw is.
        yaw_rate_rad_s: Option<f64>,
    },
    /// The x, y or vx, vy part of a `SET_POSITION_TARGET_LOCAL_NED` or
    /// `SET_POSITION_TARGET_GLOBAL_INT`, when not masked out (sent after its
    /// [`Setpoint::Position`] part). A position wins over a velocity.
    Horizontal {
        /// (north, east) from the NED origin [m].
        pos_ne_m: Option<[f64; 2]>,
        /// Velocity [m/s]: (north, east), or (forward, right) when `body_frame`.
        vel_m_s: Option<[f64; 2]>,
        /// The velocity is in the heading frame (`MAV_FRAME_BODY_NED` / `BODY_OFFSET_NED`),
        /// which PX4 rotates by the yaw alone.
        body_frame: bool,
    },
}

/// What the GCS side asks of the control loop; drained with
/// [`crate::gcs::ControlPort::try_recv`] and applied at the next control step.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// A mission was accepted (upload, or `--mission` at start-up) or cleared (no items):
    /// AUTO.MISSION flies this one from now on.
    Mission(std::sync::Arc<super::mission::Mission>),
    /// A ground station set the current item (`MISSION_SET_CURRENT`,
    /// `MAV_CMD_DO_SET_MISSION_CURRENT`).
    MissionCurrent(u16),
    /// A command; answer it with [`crate::gcs::ControlPort::ack`] (every command must be
    /// answered).
    Command {
        /// Give it back with the answer.
        ticket: Ticket,
        /// What to do.
        command: VehicleCommand,
    },
    /// A setpoint.
    Setpoint {
        /// Who sent it.
        origin: Origin,
        /// The setpoint.
        setpoint: Setpoint,
    },
    /// A parameter change already validated against `fcs::params` (range, kind, cross-checks
    /// and gains valid for the loop period) and persisted: apply it from the next step.
    Param {
        /// Index in `fcs::params::PARAMS`.
        index: usize,
        /// New value.
        value: f32,
    },
}

/// `STATUSTEXT` severity (MAVLink `MAV_SEVERITY`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// System is unusable.
    Emergency,
    /// Action must be taken immediately.
    Alert,
    /// Critical conditions (e.g. a motor fault).
    Critical,
    /// Error conditions.
    Error,
    /// Warning conditions (e.g. a refused setpoint).
    Warning,
    /// Normal but significant.
    Notice,
    /// Informational.
    Info,
    /// Debug.
    Debug,
}

/// What the control loop tells the GCS side besides snapshots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The answer to a command.
    CommandAck {
        /// The ticket of the command.
        ticket: Ticket,
        /// The result.
        outcome: CommandOutcome,
    },
    /// The mission item reached (`MISSION_ITEM_REACHED` to every link).
    MissionItemReached(u16),
    /// A `STATUSTEXT` to every link.
    StatusText {
        /// Severity.
        severity: Severity,
        /// Text (≤ 50 bytes).
        text: Text,
    },
}

/// Landed state (MAVLink `MAV_LANDED_STATE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LandedState {
    /// Not known yet.
    #[default]
    Undefined,
    /// On the ground.
    OnGround,
    /// Taking off.
    Takeoff,
    /// Flying.
    InAir,
    /// Landing.
    Landing,
}

/// Overall system state (MAVLink `MAV_STATE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SystemState {
    /// Booting: no state from the plant yet.
    #[default]
    Boot,
    /// Ready, disarmed.
    Standby,
    /// Armed.
    Active,
    /// A fault is active (e.g. a detected motor fault, a lost sim link).
    Critical,
    /// Emergency (e.g. a failsafe landing).
    Emergency,
}

/// The lost-rotor recovery, as the ground sees it (`NAMED_VALUE_INT` [`RECOVERY_NAME`] with the
/// fault estimate: 0 watching, N flying on three rotors without motor N; not sent when
/// unavailable).
///
/// [`RECOVERY_NAME`]: crate::gcs::encode::RECOVERY_NAME
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RecoveryState {
    /// The vehicle has no recovery (its scenario has no `[recovery]` section).
    #[default]
    Unavailable,
    /// Four rotors; the switch watches for a lost one.
    Watching,
    /// Flying on three rotors, yaw given up (relaxed hover).
    ThreeRotors {
        /// The lost motor (0-based).
        lost_motor: usize,
    },
}

impl RecoveryState {
    /// The telemetry value: `None` unavailable, 0 watching, lost motor + 1 on three rotors.
    pub fn value(&self) -> Option<i32> {
        match *self {
            RecoveryState::Unavailable => None,
            RecoveryState::Watching => Some(0),
            RecoveryState::ThreeRotors { lost_motor } => {
                Some(i32::try_from(lost_motor).map_or(i32::MAX, |m| m.saturating_add(1)))
            }
        }
    }
}

/// Everything the telemetry streams report, as the control loop saw it at `time_us`
/// (autopilot clock: sim time in lockstep). Published by the control loop when
/// [`crate::gcs::ControlPort::snapshot_due`] says so; plain data, `Copy`, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Autopilot clock [µs].
    pub time_us: u64,
    /// Motors armed.
    pub armed: bool,
    /// Flight mode.
    pub mode: Px4Mode,
    /// Overall state.
    pub system_state: SystemState,
    /// Landed state.
    pub landed: LandedState,
    /// Prearm checks pass (SYS_STATUS `MAV_SYS_STATUS_PREARM_CHECK` health).
    pub prearm_ok: bool,
    /// The state is fresh from the plant (sensor bits of SYS_STATUS healthy).
    pub sensors_ok: bool,
    /// Attitude, body FRD → NED, (w, x, y, z).
    pub attitude_q_wxyz: [f64; 4],
    /// Roll, pitch, yaw (ZYX Euler) [rad].
    pub euler_rad: [f64; 3],
    /// Body rates FRD (p, q, r) [rad/s].
    pub rates_frd_rad_s: [f64; 3],
    /// Position NED relative to home [m].
    pub position_ned_m: [f64; 3],
    /// Velocity NED [m/s].
    pub velocity_ned_m_s: [f64; 3],
    /// Reference attitude (φd, θd, ψd) [rad].
    pub target_euler_rad: [f64; 3],
    /// Reference attitude rates (φ̇d, θ̇d, ψ̇d) [rad/s].
    pub target_euler_rate_rad_s: [f64; 3],
    /// Reference altitude hd above home [m].
    pub target_altitude_m: f64,
    /// Reference climb rate ḣd [m/s].
    pub target_climb_rate_m_s: f64,
    /// The horizontal reference the position loop follows (north, east [m], their rates
    /// [m/s], accelerations [m/s²]), when it flies; `None` (attitude references only).
    pub target_horizontal: Option<fcs::position::HorizontalReference>,
    /// Commanded (limited) force per motor [N].
    pub force_cmd_n: [f64; 4],
    /// Largest force of one motor [N] (normalises ATTITUDE_TARGET.thrust).
    pub force_max_n: f64,
    /// Observer estimate ΔF̂ per motor [N] (negative = lost force), eq. (13).
    pub df_hat_n: [f64; 4],
    /// Per motor: the fault detector flags it.
    pub motor_fault: [bool; 4],
    /// The lost-rotor recovery.
    pub recovery: RecoveryState,
    /// The uploaded mission's progress (`MISSION_CURRENT`; its `reached` is not used here:
    /// reached items come as [`Event::MissionItemReached`]).
    pub mission: fcs::modes::MissionStatus,
    /// `Request::Mission` and `Request::MissionCurrent` the loop has applied (wrapping): the
    /// GCS side follows [`Snapshot::mission`] only once the loop has seen its last one.
    pub mission_requests_applied: u32,
    /// What the sim link dropped at framing and refused by validation so far (reliability:
    /// sent to the ground as `NAMED_VALUE_INT` `SIM_DROP` / `SIM_INVAL` when they move).
    pub sim_rx_dropped: u64,
    /// See [`Snapshot::sim_rx_dropped`].
    pub sim_rx_refused: u64,
}

impl Default for Snapshot {
    fn default() -> Self {
        Self {
            time_us: 0,
            armed: false,
            mode: Px4Mode::ALTCTL,
            system_state: SystemState::Boot,
            landed: LandedState::Undefined,
            prearm_ok: false,
            sensors_ok: false,
            attitude_q_wxyz: [1.0, 0.0, 0.0, 0.0],
            euler_rad: [0.0; 3],
            rates_frd_rad_s: [0.0; 3],
            position_ned_m: [0.0; 3],
            velocity_ned_m_s: [0.0; 3],
            target_euler_rad: [0.0; 3],
            target_euler_rate_rad_s: [0.0; 3],
            target_altitude_m: 0.0,
            target_climb_rate_m_s: 0.0,
            force_cmd_n: [0.0; 4],
            force_max_n: 1.0,
            df_hat_n: [0.0; 4],
            motor_fault: [false; 4],
            recovery: RecoveryState::Unavailable,
            mission: fcs::modes::MissionStatus::NONE,
            mission_requests_applied: 0,
            target_horizontal: None,
            sim_rx_dropped: 0,
            sim_rx_refused: 0,
        }
    }
}

impl Snapshot {
    /// True when every motor is healthy (SYS_STATUS `MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS`).
    pub fn motors_healthy(&self) -> bool {
        !self.motor_fault.iter().any(|f| *f)
    }
}
