//! Flight modes, arming, takeoff and landing, and failsafes: the state machine the autopilot
//! runs once per control step before the controller (eqs. 25–26) consumes its reference.
//!
//! Modes use PX4's custom-mode encoding, `custom_mode = main << 16 | sub << 24`, so MAVSDK and
//! QGroundControl decode them:
//!
//! | mode | main | sub | behaviour |
//! |---|---|---|---|
//! | ALTCTL | 2 | 0 | hold: level attitude, altitude and yaw held where they can stop (drifts horizontally) |
//! | POSCTL | 3 | 0 | hold the position where it was entered (x, y through the position loop), altitude and yaw as ALTCTL |
//! | OFFBOARD | 6 | 0 | follow `SET_ATTITUDE_TARGET` / `SET_POSITION_TARGET_*` (x, y or vx, vy; altitude or climb rate; yaw or yaw rate) |
//! | AUTO.TAKEOFF | 4 | 2 | climb to home + the takeoff altitude holding x, y, then ALTCTL (select POSCTL or AUTO.LOITER to keep holding x, y) |
//! | AUTO.LOITER | 4 | 3 | hold the position where it was entered, or fly to and hold a `MAV_CMD_DO_REPOSITION` point |
//! | AUTO.MISSION | 4 | 4 | fly the uploaded mission ([`FlightControl::set_plan`], item by item: see below), or without one the scenario trajectory the autopilot supplies each step |
//! | AUTO.RTL | 4 | 5 | climb to home + `RTL_RETURN_ALT` (kept if higher), fly home at `MPC_XY_CRUISE`, land there, disarm |
//! | AUTO.LAND | 4 | 6 | hold x, y, descend at `MPC_LAND_SPEED` until touchdown, then disarm |
//!
//! Position holding needs a position loop ([`FlightControl::set_position_loop`]) and the
//! measured horizontal state ([`Inputs::horizontal`]); without them POSCTL and AUTO.RTL are
//! refused and the other modes hold attitude as ALTCTL does. Home is where the vehicle was
//! armed.
//!
//! An uploaded mission is flown as PX4's navigator flies one; what each item does is in the
//! `plan` submodule's documentation (takeoff, waypoint with hold and acceptance radius,
//! loiter, land, return, change speed), with [`MissionStatus`] in every [`Outputs`].
//!
//! Armed and landed state are separate from the mode (as in PX4): a disarmed vehicle has a
//! mode too. `LandedState` uses `MAV_LANDED_STATE` values.
//!
//! Failsafes (each raises a `STATUSTEXT` saying why):
//! - OFFBOARD setpoint stream silent for `COM_OF_LOSS_T` (autopilot clock) → `COM_OBL_ACT`
//!   (land, hold position or return); a climb or yaw rate no setpoint has repeated for `COM_OF_LOSS_T` (the
//!   stream goes on with other setpoints) stops that axis where it can, without a mode change;
//! - all GCS links silent for `COM_DL_LOSS_T` (the autopilot measures the silence on the wall
//!   clock and passes it in), in the air → `NAV_DLL_ACT` (disabled, hold position, return
//!   (the default) or land);
//! - farther than `GF_MAX_HOR_DIST` from home (when > 0), in the air → `GF_ACTION` (none,
//!   warn, hold position, return (the default) or land); targets beyond it are refused;
//! - measured tilt beyond `FS_TILT_MAX` or altitude above home beyond `FS_ALT_MAX`, in the air
//!   → `FS_ENV_ACT` (warn, recover by holding level inside the envelope, or land);
//! - sim link lost (no state for `COM_SIM_LOSS_T`, measured by the autopilot) → reported;
//!   arming is refused until it is back.
//!
//! Pure: time comes in as arguments on the autopilot clock; no allocation in
//! [`FlightControl::step`].

use crate::params::{Inconsistency, Param, ParamStore};
use crate::position::{HorizontalReference, HorizontalState, Jet, OtherAxes, PositionLoop};
use crate::shaper::{
    Clamped, SetpointError, Shaper, ShaperLimits, align_yaw, euler_from_quaternion,
};
use crate::text::{Notice, NoticeQueue, Severity, Text};
use crate::waypoints::Leg;
use dobc::{Reference, State, Vec4, Vehicle};
use std::fmt;

mod plan;
pub use plan::{ALT_ACCEPTANCE_M, MissionProgress, MissionStatus};

/// A flight mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// PX4 ALTCTL (2): altitude-and-attitude hold.
    AltCtl,
    /// PX4 POSCTL (3): position hold.
    PosCtl,
    /// PX4 OFFBOARD (6): ground-station setpoints.
    Offboard,
    /// PX4 AUTO.TAKEOFF (4/2).
    Takeoff,
    /// PX4 AUTO.LOITER (4/3): position hold (at a `DO_REPOSITION` point when one was given).
    Loiter,
    /// PX4 AUTO.MISSION (4/4): the scenario trajectory.
    Mission,
    /// PX4 AUTO.RTL (4/5): return to home and land.
    Rtl,
    /// PX4 AUTO.LAND (4/6).
    Land,
}

impl FlightMode {
    /// Every mode.
    pub const ALL: [FlightMode; 8] = [
        FlightMode::AltCtl,
        FlightMode::PosCtl,
        FlightMode::Offboard,
        FlightMode::Takeoff,
        FlightMode::Loiter,
        FlightMode::Mission,
        FlightMode::Rtl,
        FlightMode::Land,
    ];

    /// PX4 (main mode, sub mode).
    pub fn px4_main_sub(self) -> (u8, u8) {
        match self {
            FlightMode::AltCtl => (2, 0),
            FlightMode::PosCtl => (3, 0),
            FlightMode::Offboard => (6, 0),
            FlightMode::Takeoff => (4, 2),
            FlightMode::Loiter => (4, 3),
            FlightMode::Mission => (4, 4),
            FlightMode::Rtl => (4, 5),
            FlightMode::Land => (4, 6),
        }
    }

    /// `HEARTBEAT.custom_mode`: main << 16 | sub << 24.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.px4_main_sub();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// The mode of a PX4 (main, sub) pair, if we have it. Main modes without sub modes
    /// (ALTCTL, POSCTL, OFFBOARD) accept any sub mode.
    pub fn from_px4(main: u8, sub: u8) -> Option<Self> {
        match (main, sub) {
            (2, _) => Some(FlightMode::AltCtl),
            (3, _) => Some(FlightMode::PosCtl),
            (6, _) => Some(FlightMode::Offboard),
            (4, 2) => Some(FlightMode::Takeoff),
            (4, 3) => Some(FlightMode::Loiter),
            (4, 4) => Some(FlightMode::Mission),
            (4, 5) => Some(FlightMode::Rtl),
            (4, 6) => Some(FlightMode::Land),
            _ => None,
        }
    }

    /// The mode of a `custom_mode` value (as `MAV_CMD_DO_SET_MODE` param2/param3 or a
    /// heartbeat carry it).
    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        Self::from_px4(
            ((custom_mode >> 16) & 0xFF) as u8,
            ((custom_mode >> 24) & 0xFF) as u8,
        )
    }

    /// PX4's name ("ALTCTL", "OFFBOARD", "AUTO.TAKEOFF", ...).
    pub fn name(self) -> &'static str {
        match self {
            FlightMode::AltCtl => "ALTCTL",
            FlightMode::PosCtl => "POSCTL",
            FlightMode::Offboard => "OFFBOARD",
            FlightMode::Takeoff => "AUTO.TAKEOFF",
            FlightMode::Loiter => "AUTO.LOITER",
            FlightMode::Mission => "AUTO.MISSION",
            FlightMode::Rtl => "AUTO.RTL",
            FlightMode::Land => "AUTO.LAND",
        }
    }
}

impl fmt::Display for FlightMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `MAV_LANDED_STATE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    /// Unknown (0).
    Undefined = 0,
    /// On the ground (1).
    OnGround = 1,
    /// In the air (2).
    InAir = 2,
    /// Taking off (3).
    Takeoff = 3,
    /// Landing (4).
    Landing = 4,
}

impl LandedState {
    /// The `MAV_LANDED_STATE` value.
    pub fn mav_landed_state(self) -> u8 {
        self as u8
    }
}

/// A command from a ground station (the autopilot decodes `COMMAND_LONG` into these).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// `MAV_CMD_COMPONENT_ARM_DISARM` param1 = 1.
    Arm,
    /// `MAV_CMD_COMPONENT_ARM_DISARM` param1 = 0; `force` (param2 = 21196) disarms in the air.
    Disarm {
        /// Disarm even in the air.
        force: bool,
    },
    /// `MAV_CMD_NAV_TAKEOFF`: climb to this altitude above home \[m\]; `None` (NaN or ≤ 0 on the
    /// wire) uses `MIS_TAKEOFF_ALT`.
    Takeoff {
        /// Altitude above home \[m\].
        alt_above_home_m: Option<f64>,
    },
    /// `MAV_CMD_NAV_LAND`.
    Land,
    /// `MAV_CMD_DO_SET_MODE` (or the `SET_MODE` message).
    SetMode(FlightMode),
    /// `MAV_CMD_NAV_RETURN_TO_LAUNCH`: AUTO.RTL.
    ReturnToLaunch,
    /// `MAV_CMD_MISSION_START`: fly the uploaded mission (AUTO.MISSION) from item `first`
    /// (param1), or from the current item when `None`.
    MissionStart {
        /// First item.
        first: Option<u16>,
    },
    /// `MAV_CMD_DO_REPOSITION` (converted to the local frame by the link): fly to a point and
    /// hold it in AUTO.LOITER. `None` keeps the current target of that axis (NaN on the wire,
    /// as PX4 reads it).
    Reposition {
        /// Target (north, east) from the NED origin \[m\]; `None` keeps the current one.
        pos_ne_m: Option<[f64; 2]>,
        /// Target altitude h = −z_NED \[m\]; `None` keeps the current one.
        alt_m: Option<f64>,
        /// Target yaw ψ \[rad\]; `None` keeps the current one.
        yaw_rad: Option<f64>,
        /// Ground speed \[m/s\]; `None` (−1 or NaN on the wire) uses `MPC_XY_CRUISE`.
        speed_m_s: Option<f64>,
        /// `MAV_DO_REPOSITION_FLAGS_CHANGE_MODE`: switch to AUTO.LOITER. Without it the point is
        /// taken only in AUTO.LOITER.
        change_mode: bool,
    },
}

/// Why a command was refused (answer `MAV_RESULT_DENIED` or `TEMPORARILY_REJECTED`, and send
/// [`Refusal::text`] as `STATUSTEXT`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// Prearm: no state from the plant within `COM_SIM_LOSS_T`.
    SimLinkLost,
    /// Prearm: the measured state is not finite.
    StateNotFinite,
    /// Prearm: the vehicle is moving vertically (|ḣ| above `LNDMC_Z_VEL_MAX`) \[m/s\].
    NotLanded {
        /// Measured climb rate \[m/s\].
        climb_rate_m_s: f64,
    },
    /// Prearm: tilt above `COM_ARM_TILT_MAX` \[rad\].
    TiltTooLarge {
        /// Measured tilt \[rad\].
        tilt_rad: f64,
        /// Limit \[rad\].
        max_rad: f64,
    },
    /// Prearm: parameters inconsistent.
    ParamsInvalid(Inconsistency),
    /// Prearm: arming in AUTO.LAND.
    ArmInLand,
    /// Arming into OFFBOARD without a setpoint stream.
    NoOffboardStream,
    /// Arming into or switching to AUTO.MISSION without a mission (uploaded, or a scenario
    /// trajectory).
    NoMission,
    /// `MISSION_SET_CURRENT` / `MISSION_START` to an item the mission does not have.
    NoSuchItem {
        /// The item asked for.
        seq: u16,
        /// Items in the mission.
        total: u16,
    },
    /// Takeoff or land while disarmed.
    NotArmed,
    /// Disarm in the air without force.
    InAir,
    /// A non-finite command argument.
    BadArgument(&'static str),
    /// Position modes need a position loop and a horizontal position.
    NoPosition,
    /// Armed but on the ground: take off first.
    Landed,
    /// A target farther from home than `GF_MAX_HOR_DIST`.
    OutsideGeofence {
        /// Horizontal distance of the target from home \[m\].
        dist_m: f64,
        /// `GF_MAX_HOR_DIST` \[m\].
        max_m: f64,
    },
    /// A target altitude below home.
    BelowHome {
        /// How far below home \[m\].
        below_m: f64,
    },
    /// `DO_REPOSITION` without the change-mode flag outside AUTO.LOITER.
    NotInLoiter,
}

impl Refusal {
    /// A short text for `STATUSTEXT` (≤ 50 bytes), e.g. "prearm: sim link lost".
    pub fn text(&self) -> Text {
        match *self {
            Refusal::SimLinkLost => Text::from_str_truncated("prearm: sim link lost"),
            Refusal::StateNotFinite => Text::from_str_truncated("prearm: state not finite"),
            Refusal::NotLanded { climb_rate_m_s } => {
                Text::format(format_args!("prearm: not landed ({climb_rate_m_s:.2} m/s)"))
            }
            Refusal::TiltTooLarge { tilt_rad, max_rad } => Text::format(format_args!(
                "prearm: tilt {:.0} deg > {:.0} deg",
                tilt_rad.to_degrees(),
                max_rad.to_degrees()
            )),
            Refusal::ParamsInvalid(i) => Text::format(format_args!("prearm: {i}")),
            Refusal::ArmInLand => Text::from_str_truncated("prearm: mode is AUTO.LAND"),
            Refusal::NoOffboardStream => {
                Text::from_str_truncated("refused: no offboard setpoint stream")
            }
            Refusal::NoMission => Text::from_str_truncated("refused: no mission"),
            Refusal::NoSuchItem { seq, total } => {
                Text::format(format_args!("refused: no item {seq} (mission has {total})"))
            }
            Refusal::NotArmed => Text::from_str_truncated("refused: not armed"),
            Refusal::InAir => Text::from_str_truncated("disarm refused: in air (use force)"),
            Refusal::BadArgument(what) => Text::format(format_args!("refused: {what} not finite")),
            Refusal::NoPosition => Text::from_str_truncated("refused: no position control"),
            Refusal::Landed => Text::from_str_truncated("refused: landed (take off first)"),
            Refusal::OutsideGeofence { dist_m, max_m } => Text::format(format_args!(
                "refused: {dist_m:.0} m from home > GF_MAX_HOR_DIST {max_m:.0} m"
            )),
            Refusal::BelowHome { below_m } => {
                Text::format(format_args!("refused: altitude {below_m:.1} m below home"))
            }
            Refusal::NotInLoiter => {
                Text::from_str_truncated("refused: not in AUTO.LOITER, no mode change flag")
            }
        }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.text().as_str())
    }
}

impl std::error::Error for Refusal {}

/// A setpoint from a ground station, already converted to SI (the autopilot decodes the
/// MAVLink messages; [`Setpoint::attitude_from_quaternion`] helps with the quaternion).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setpoint {
    /// `SET_ATTITUDE_TARGET`: roll, pitch \[rad\] and optionally yaw \[rad\]. Thrust is ignored
    /// (altitude is held by the altitude loop).
    Attitude {
        /// φ \[rad\].
        roll_rad: f64,
        /// θ \[rad\].
        pitch_rad: f64,
        /// ψ \[rad\], `None` to keep the yaw target.
        yaw_rad: Option<f64>,
    },
    /// `SET_POSITION_TARGET_LOCAL_NED`: altitude h = −z \[m\] or a climb rate ḣ = −vz \[m/s\],
    /// and yaw \[rad\] or a yaw rate \[rad/s\]; x, y are not controlled (the paper's vehicle has
    /// no horizontal loop). A position wins over its rate when both are given. A rate is
    /// followed while setpoints carrying it keep coming (within `COM_OF_LOSS_T`); then that
    /// axis stops where it can.
    Altitude {
        /// h = −z_NED \[m\], `None` if the z field is masked out.
        alt_m: Option<f64>,
        /// ḣ = −vz_NED \[m/s\], used when `alt_m` is `None`.
        climb_rate_m_s: Option<f64>,
        /// ψ \[rad\], `None` if masked out.
        yaw_rad: Option<f64>,
        /// ψ̇ \[rad/s\], used when `yaw_rad` is `None`.
        yaw_rate_rad_s: Option<f64>,
    },
    /// `SET_POSITION_TARGET_*` x, y or vx, vy (NED): a horizontal position to hold, or a
    /// horizontal velocity to fly (followed while setpoints carrying it keep coming within
    /// `COM_OF_LOSS_T`; then the vehicle holds where the reference is). A position wins over a
    /// velocity when both are given. Flown through the position loop in OFFBOARD.
    Horizontal {
        /// (north, east) \[m\].
        pos_ne_m: Option<[f64; 2]>,
        /// (v_north, v_east) \[m/s\], used when `pos_ne_m` is `None`.
        vel_ne_m_s: Option<[f64; 2]>,
    },
}

impl Setpoint {
    /// An attitude setpoint from a `SET_ATTITUDE_TARGET` quaternion `\[w, x, y, z\]` (body FRD →
    /// NED); `with_yaw` false keeps the yaw target (yaw masked).
    pub fn attitude_from_quaternion(
        q_wxyz: [f64; 4],
        with_yaw: bool,
    ) -> Result<Self, SetpointError> {
        let (roll_rad, pitch_rad, yaw) = euler_from_quaternion(q_wxyz)?;
        Ok(Setpoint::Attitude {
            roll_rad,
            pitch_rad,
            yaw_rad: with_yaw.then_some(yaw),
        })
    }

    fn validate(&self) -> Result<(), SetpointError> {
        let check = |v: f64, what| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(SetpointError::NonFinite(what))
            }
        };
        match *self {
            Setpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad,
            } => {
                check(roll_rad, "roll")?;
                check(pitch_rad, "pitch")?;
                yaw_rad.map_or(Ok(()), |y| check(y, "yaw"))
            }
            Setpoint::Altitude {
                alt_m,
                climb_rate_m_s,
                yaw_rad,
                yaw_rate_rad_s,
            } => {
                alt_m.map_or(Ok(()), |h| check(h, "altitude"))?;
                climb_rate_m_s.map_or(Ok(()), |v| check(v, "climb rate"))?;
                yaw_rad.map_or(Ok(()), |y| check(y, "yaw"))?;
                yaw_rate_rad_s.map_or(Ok(()), |r| check(r, "yaw rate"))
            }
            Setpoint::Horizontal {
                pos_ne_m,
                vel_ne_m_s,
            } => {
                pos_ne_m.map_or(Ok(()), |p| check(p[0], "x").and(check(p[1], "y")))?;
                vel_ne_m_s.map_or(Ok(()), |v| check(v[0], "vx").and(check(v[1], "vy")))
            }
        }
    }
}

/// The last altitude or yaw setpoint, kept to seed OFFBOARD on entry and to time rates out.
#[derive(Debug, Clone, Copy, PartialEq)]
enum AxisSetpoint {
    /// A position (altitude \[m\] or yaw \[rad\]).
    To(f64),
    /// A rate \[unit/s\], last commanded at autopilot time `at_s` \[s\].
    Rate { rate: f64, at_s: f64 },
}

impl AxisSetpoint {
    /// The rate, if it is one commanded within `max_age_s` of `now_s`.
    fn live_rate(self, now_s: f64, max_age_s: f64) -> Option<f64> {
        match self {
            AxisSetpoint::Rate { rate, at_s } if now_s - at_s <= max_age_s => Some(rate),
            _ => None,
        }
    }
}

/// What happened to an accepted setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SetpointOutcome {
    /// It changed the targets now (OFFBOARD); otherwise it was recorded (stream liveness and
    /// the targets to start from when OFFBOARD is entered).
    pub applied: bool,
    /// What was clamped into the envelope.
    pub clamped: Clamped,
}

/// Inputs of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Autopilot clock \[s\] (sim time in lockstep).
    pub time_s: f64,
    /// The measured state ξ (as received).
    pub state: State,
    /// Forces commanded at the previous step \[N\] (zero while disarmed): the land detector
    /// looks at their sum.
    pub force_cmd_n: Vec4,
    /// The sim link delivered a state within `COM_SIM_LOSS_T`.
    pub sim_link_alive: bool,
    /// Seconds since any GCS link was last heard (wall clock, measured by the autopilot);
    /// `None` if no ground station has ever been heard (no GCS-loss failsafe then).
    pub gcs_silence_s: Option<f64>,
    /// The scenario trajectory evaluated at [`FlightControl::mission_time_s`] (the caller
    /// owns the trajectory); `None` when there is none or it has ended.
    pub mission_reference: Option<Reference>,
    /// The measured horizontal position and velocity (NED); `None` when there is none (the
    /// position-holding modes then hold attitude, as ALTCTL).
    pub horizontal: Option<HorizontalState>,
}

/// Outputs of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outputs {
    /// The reference for the controller (C²; eqs. 25–26).
    pub reference: Reference,
    /// The measured state with ψ shifted by a multiple of 2π to within π of the reference's
    /// ψ ([`align_yaw`]): pass this to `dobc::Dobc::step`.
    pub control_state: State,
    /// Motors may run. While false, command zero force.
    pub armed: bool,
    /// Current mode.
    pub mode: FlightMode,
    /// `MAV_LANDED_STATE`.
    pub landed: LandedState,
    /// Armed during this step (or the previous command): reset the observer and detector.
    pub just_armed: bool,
    /// Disarmed during this step.
    pub just_disarmed: bool,
    /// A failsafe is active (latched until the mode is changed by a command).
    pub failsafe: Option<Failsafe>,
    /// The horizontal reference the position loop followed at this step (a position-holding
    /// mode with a position loop), `None` otherwise.
    pub horizontal: Option<HorizontalReference>,
    /// The uploaded mission's progress ([`MissionStatus::NONE`] without one).
    pub mission: MissionStatus,
}

/// The failsafe that last changed the mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failsafe {
    /// OFFBOARD setpoint stream lost.
    OffboardLoss,
    /// All GCS links lost.
    GcsLoss,
    /// Tilt envelope exceeded.
    Tilt,
    /// Altitude envelope exceeded.
    Altitude,
    /// Farther from home than `GF_MAX_HOR_DIST`.
    Geofence,
}

/// Longest step the shaper is advanced by at once \[s\]: a gap in the autopilot clock (a stall)
/// does not make the reference jump.
pub const MAX_STEP_S: f64 = 0.1;

/// Minimum time between two "setpoint clamped" notices \[s\].
const CLAMP_NOTICE_MIN_S: f64 = 1.0;

/// Where the horizontal reference of a position-holding mode comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Horizontal {
    /// No position control: φd, θd from the shaper.
    Off,
    /// Hold this point (north, east) \[m\].
    Hold([f64; 2]),
    /// Fly a leg started at autopilot time `start_s`, then hold its end.
    Leg { leg: Leg, start_s: f64 },
    /// OFFBOARD velocity: the reference point moves at `vel` \[m/s\]; `at_s` is when the
    /// velocity was last commanded.
    Velocity {
        pos: [f64; 2],
        vel: [f64; 2],
        at_s: f64,
    },
}

/// AUTO.RTL's phases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RtlPhase {
    /// Climbing to the return altitude, holding x, y.
    Climb,
    /// Flying the leg home.
    Return,
    /// Descending over home until touchdown.
    Descend,
}

/// The last horizontal OFFBOARD setpoint (seeds OFFBOARD on entry).
#[derive(Debug, Clone, Copy, PartialEq)]
enum HorizontalSetpoint {
    Pos([f64; 2]),
    Vel([f64; 2], f64),
}

/// The flight control state machine. See the module documentation.
#[derive(Debug, Clone)]
pub struct FlightControl {
    position_loop: Option<PositionLoop>,
    horizontal: Horizontal,
    last_horizontal_state: Option<HorizontalState>,
    last_horizontal_ref: Option<HorizontalReference>,
    home_ne_m: [f64; 2],
    rtl_phase: RtlPhase,
    pending_horizontal: Option<HorizontalSetpoint>,
    geofence_latched: bool,
    weight_n: f64,
    mode: FlightMode,
    armed: bool,
    in_air: bool,
    landed: LandedState,
    home_h_m: f64,
    shaper: Shaper,
    reference: Reference,
    last_time_s: Option<f64>,
    armed_at_s: f64,
    just_armed: bool,
    last_setpoint_s: Option<f64>,
    pending_attitude: Option<(f64, f64, Option<f64>)>,
    pending_alt: Option<AxisSetpoint>,
    pending_yaw: Option<AxisSetpoint>,
    takeoff_target_m: f64,
    touchdown_since_s: Option<f64>,
    touched_down_at_s: Option<f64>,
    mission_start_s: f64,
    mission_blend: Option<Reference>,
    mission_available: bool,
    failsafe: Option<Failsafe>,
    envelope_latched: bool,
    /// The uploaded mission and its flight.
    plan: Option<plan::PlanRun>,
    /// Flying on three rotors (the lost-rotor recovery has taken over): tilted and spinning by
    /// design, so the tilt envelope does not apply.
    three_rotors: bool,
    gcs_loss_latched: bool,
    sim_lost_reported: bool,
    clamp_notice_at_s: f64,
    last_state: State,
    notices: NoticeQueue,
}

impl FlightControl {
    /// Disarmed, on the ground, in ALTCTL, at `state` (home = its altitude until arming).
    pub fn new(vehicle: &Vehicle, state: &State) -> Self {
        let pos = if state.is_finite() {
            state.xi1
        } else {
            Vec4::zeros()
        };
        let shaper = Shaper::at_rest(&pos);
        Self {
            position_loop: None,
            horizontal: Horizontal::Off,
            last_horizontal_state: None,
            last_horizontal_ref: None,
            home_ne_m: [0.0; 2],
            rtl_phase: RtlPhase::Climb,
            pending_horizontal: None,
            geofence_latched: false,
            weight_n: vehicle.mass_kg * vehicle.gravity_m_s2,
            mode: FlightMode::AltCtl,
            armed: false,
            in_air: false,
            landed: LandedState::OnGround,
            home_h_m: pos[3],
            reference: shaper.reference(),
            shaper,
            last_time_s: None,
            armed_at_s: 0.0,
            just_armed: false,
            last_setpoint_s: None,
            pending_attitude: None,
            pending_alt: None,
            pending_yaw: None,
            takeoff_target_m: pos[3],
            touchdown_since_s: None,
            touched_down_at_s: None,
            mission_start_s: 0.0,
            mission_blend: None,
            mission_available: false,
            failsafe: None,
            envelope_latched: false,
            plan: None,
            three_rotors: false,
            gcs_loss_latched: false,
            sim_lost_reported: false,
            clamp_notice_at_s: f64::NEG_INFINITY,
            last_state: *state,
            notices: NoticeQueue::new(),
        }
    }

    /// Armed in AUTO.MISSION at `time_s` with the trajectory used as is from mission time 0
    /// (no blend, no prearm checks): how a scenario run starts, e.g. the paper scenario in
    /// the air at h = 0.
    pub fn new_mission_armed(vehicle: &Vehicle, state: &State, time_s: f64) -> Self {
        let mut fc = Self::new(vehicle, state);
        fc.armed = true;
        fc.just_armed = true;
        fc.armed_at_s = time_s;
        fc.mode = FlightMode::Mission;
        fc.mission_start_s = time_s;
        fc.mission_available = true;
        fc.in_air = true;
        fc.landed = LandedState::InAir;
        fc
    }

    /// Current mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// Gives the position-holding modes their outer loop (its period is the control period);
    /// without one they hold attitude as ALTCTL.
    pub fn set_position_loop(&mut self, position_loop: PositionLoop) {
        self.position_loop = Some(position_loop);
    }

    /// Home (north, east), where the vehicle was armed \[m\].
    pub fn home_ne_m(&self) -> [f64; 2] {
        self.home_ne_m
    }

    /// The horizontal reference the position loop followed at the last step, if it flew.
    pub fn horizontal_reference(&self) -> Option<&HorizontalReference> {
        self.last_horizontal_ref.as_ref()
    }

    /// Position holding is possible: a position loop and a measured horizontal state.
    fn position_ready(&self) -> bool {
        self.position_loop.is_some() && self.last_horizontal_state.is_some()
    }

    /// Landing: AUTO.LAND, or AUTO.RTL over home.
    fn landing(&self) -> bool {
        self.mode == FlightMode::Land
            || (self.mode == FlightMode::Rtl && self.rtl_phase == RtlPhase::Descend)
            || self.plan_descending()
    }

    /// The horizontal reference now (autopilot time `t`), if position control is on.
    fn horizontal_at(&self, t: f64) -> Option<HorizontalReference> {
        match self.horizontal {
            Horizontal::Off => None,
            Horizontal::Hold(p) => Some(HorizontalReference::hold(p)),
            Horizontal::Leg { leg, start_s } => Some(leg.eval(t - start_s)),
            Horizontal::Velocity { pos, vel, .. } => Some(HorizontalReference {
                pos_ne_m: pos,
                vel_ne_m_s: vel,
                ..HorizontalReference::default()
            }),
        }
    }

    /// The point to hold from now: the reference's position when position control is on, the
    /// measured position otherwise.
    fn hold_point(&self, t: f64) -> Option<[f64; 2]> {
        self.horizontal_at(t)
            .map(|r| r.pos_ne_m)
            .or(self.last_horizontal_state.map(|h| h.pos_ne_m))
    }

    /// Switches position control on at `t`, holding `point` (or where it is), with the loop's
    /// filter seeded from the current attitude reference when it was off.
    fn hold_here(&mut self, t: f64, point: Option<[f64; 2]>) {
        if !self.position_ready() {
            self.horizontal = Horizontal::Off;
            return;
        }
        let Some(pt) = point.or(self.hold_point(t)) else {
            return;
        };
        if self.horizontal == Horizontal::Off {
            let r = self.reference;
            let g = self.gravity_m_s2();
            if let Some(pl) = self.position_loop.as_mut() {
                pl.seed_from_attitude(r.pos[0], r.pos[1], r.pos[2], g + r.acc[3]);
            }
        }
        self.horizontal = Horizontal::Hold(pt);
    }

    fn gravity_m_s2(&self) -> f64 {
        self.position_loop
            .map_or(9.81, |pl| pl.config().gravity_m_s2)
    }

    /// Starts a leg from the current hold point to `to` at `speed_m_s`.
    fn fly_to(&mut self, t: f64, to: [f64; 2], speed_m_s: f64, p: &ParamStore) {
        self.hold_here(t, None);
        if let Some(from) = self
            .hold_point(t)
            .filter(|_| self.horizontal != Horizontal::Off)
        {
            let leg = Leg::new(from, to, speed_m_s, p.f64(Param::MPC_ACC_HOR));
            self.horizontal = Horizontal::Leg { leg, start_s: t };
        }
    }

    /// The distance of `pos` from home and the limit, when it is beyond `GF_MAX_HOR_DIST`.
    fn outside_geofence(&self, pos: [f64; 2], p: &ParamStore) -> Option<(f64, f64)> {
        let max = p.f64(Param::GF_MAX_HOR_DIST);
        let d = (pos[0] - self.home_ne_m[0]).hypot(pos[1] - self.home_ne_m[1]);
        (max > 0.0 && d > max).then_some((d, max))
    }

    /// Motors may run.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// `MAV_LANDED_STATE`.
    pub fn landed(&self) -> LandedState {
        self.landed
    }

    /// Home altitude (the altitude at arming) \[m\].
    pub fn home_h_m(&self) -> f64 {
        self.home_h_m
    }

    /// The last reference [`FlightControl::step`] returned.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// The shaper's current targets (φ, θ, ψ, h) \[rad, rad, rad, m\] (for
    /// `POSITION_TARGET_LOCAL_NED` / `ATTITUDE_TARGET`).
    pub fn targets(&self) -> Vec4 {
        self.shaper.targets()
    }

    /// Time into the mission \[s\] at autopilot time `time_s` when in AUTO.MISSION: evaluate
    /// the trajectory there and pass it as [`Inputs::mission_reference`].
    pub fn mission_time_s(&self, time_s: f64) -> Option<f64> {
        (self.mode == FlightMode::Mission).then_some(time_s - self.mission_start_s)
    }

    /// The oldest pending status text.
    pub fn pop_notice(&mut self) -> Option<Notice> {
        self.notices.pop()
    }

    /// Status texts dropped because nobody drained the queue.
    pub fn notices_dropped(&self) -> u64 {
        self.notices.dropped()
    }

    fn notice(&mut self, time_s: f64, severity: Severity, text: Text) {
        self.notices.push(Notice {
            time_s,
            severity,
            text,
        });
    }

    fn limits(&self, p: &ParamStore) -> ShaperLimits {
        let l = ShaperLimits::from_params(p, self.home_h_m);
        if self.landing() {
            l.with_descent_speed(p.f64(Param::MPC_LAND_SPEED))
        } else {
            l
        }
    }

    fn now(&self) -> f64 {
        self.last_time_s.unwrap_or(0.0)
    }

    /// The prearm checks, in order; the first failing one is returned.
    pub fn prearm_check(
        &self,
        p: &ParamStore,
        state: &State,
        sim_link_alive: bool,
    ) -> Result<(), Refusal> {
        if !sim_link_alive {
            return Err(Refusal::SimLinkLost);
        }
        if !state.is_finite() {
            return Err(Refusal::StateNotFinite);
        }
        p.check().map_err(Refusal::ParamsInvalid)?;
        let climb = state.xi2[3];
        if climb.abs() > p.f64(Param::LNDMC_Z_VEL_MAX) {
            return Err(Refusal::NotLanded {
                climb_rate_m_s: climb,
            });
        }
        let tilt = tilt_rad(state);
        let max = p.f64(Param::COM_ARM_TILT_MAX);
        if tilt > max {
            return Err(Refusal::TiltTooLarge {
                tilt_rad: tilt,
                max_rad: max,
            });
        }
        Ok(())
    }

    /// Handles a command at autopilot time `time_s` given the latest measured `state` and sim
    /// link liveness. `Ok` means accepted (`MAV_RESULT_ACCEPTED`).
    pub fn command(
        &mut self,
        cmd: Command,
        time_s: f64,
        state: &State,
        sim_link_alive: bool,
        p: &ParamStore,
    ) -> Result<(), Refusal> {
        match cmd {
            Command::Arm => {
                if self.armed {
                    return Ok(());
                }
                self.prearm_check(p, state, sim_link_alive)?;
                match self.mode {
                    FlightMode::Land => return Err(Refusal::ArmInLand),
                    FlightMode::Offboard if !self.stream_alive(time_s, p) => {
                        return Err(Refusal::NoOffboardStream);
                    }
                    FlightMode::Mission if !self.mission_available && self.plan.is_none() => {
                        return Err(Refusal::NoMission);
                    }
                    FlightMode::Mission if self.plan.is_some() && !self.position_ready() => {
                        return Err(Refusal::NoPosition);
                    }
                    _ => {}
                }
                self.armed = true;
                self.just_armed = true;
                self.armed_at_s = time_s;
                self.in_air = false;
                self.landed = LandedState::OnGround;
                self.home_h_m = state.xi1[3];
                if let Some(h) = self.last_horizontal_state {
                    self.home_ne_m = h.pos_ne_m;
                }
                self.horizontal = Horizontal::Off;
                self.failsafe = None;
                self.envelope_latched = false;
                self.geofence_latched = false;
                self.touchdown_since_s = None;
                self.touched_down_at_s = None;
                self.shaper = Shaper::at_rest(&state.xi1);
                let lim = self.limits(p);
                self.shaper.hold(&lim);
                self.reference = self.shaper.reference();
                self.notice(time_s, Severity::Info, Text::from_str_truncated("armed"));
                let mode = self.mode;
                self.enter_mode(mode, time_s, p);
                Ok(())
            }
            Command::Disarm { force } => {
                if !self.armed {
                    return Ok(());
                }
                if self.in_air && !force {
                    return Err(Refusal::InAir);
                }
                self.disarm(
                    time_s,
                    if force {
                        "disarmed (forced)"
                    } else {
                        "disarmed"
                    },
                );
                Ok(())
            }
            Command::Takeoff { alt_above_home_m } => {
                if alt_above_home_m.is_some_and(|a| !a.is_finite()) {
                    return Err(Refusal::BadArgument("takeoff altitude"));
                }
                if !self.armed {
                    return Err(Refusal::NotArmed);
                }
                let alt = alt_above_home_m
                    .filter(|a| *a > 0.0)
                    .unwrap_or(p.f64(Param::MIS_TAKEOFF_ALT));
                self.takeoff_target_m = self.home_h_m + alt;
                self.set_mode(FlightMode::Takeoff, time_s, p);
                Ok(())
            }
            Command::Land => {
                if !self.armed {
                    return Err(Refusal::NotArmed);
                }
                self.set_mode(FlightMode::Land, time_s, p);
                Ok(())
            }
            Command::ReturnToLaunch => {
                self.check_rtl()?;
                self.set_mode(FlightMode::Rtl, time_s, p);
                Ok(())
            }
            Command::MissionStart { first } => self.mission_start(first, time_s, p),
            Command::Reposition {
                pos_ne_m,
                alt_m,
                yaw_rad,
                speed_m_s,
                change_mode,
            } => self.reposition(pos_ne_m, alt_m, yaw_rad, speed_m_s, change_mode, time_s, p),
            Command::SetMode(mode) => {
                match mode {
                    FlightMode::Rtl => self.check_rtl()?,
                    FlightMode::PosCtl if !self.position_ready() => {
                        return Err(Refusal::NoPosition);
                    }
                    FlightMode::Offboard if !self.stream_alive(time_s, p) => {
                        return Err(Refusal::NoOffboardStream);
                    }
                    FlightMode::Mission if !self.mission_available && self.plan.is_none() => {
                        return Err(Refusal::NoMission);
                    }
                    FlightMode::Mission if self.plan.is_some() && !self.position_ready() => {
                        return Err(Refusal::NoPosition);
                    }
                    FlightMode::Takeoff | FlightMode::Land if !self.armed => {
                        return Err(Refusal::NotArmed);
                    }
                    FlightMode::Takeoff => {
                        self.takeoff_target_m = self.home_h_m + p.f64(Param::MIS_TAKEOFF_ALT);
                    }
                    _ => {}
                }
                self.set_mode(mode, time_s, p);
                Ok(())
            }
        }
    }

    /// AUTO.RTL needs to be armed, in the air and to have position control.
    fn check_rtl(&self) -> Result<(), Refusal> {
        if !self.armed {
            Err(Refusal::NotArmed)
        } else if !self.in_air {
            Err(Refusal::Landed)
        } else if !self.position_ready() {
            Err(Refusal::NoPosition)
        } else {
            Ok(())
        }
    }

    /// `MAV_CMD_DO_REPOSITION`: checked whole before anything changes.
    #[allow(clippy::too_many_arguments)]
    fn reposition(
        &mut self,
        pos_ne_m: Option<[f64; 2]>,
        alt_m: Option<f64>,
        yaw_rad: Option<f64>,
        speed_m_s: Option<f64>,
        change_mode: bool,
        t: f64,
        p: &ParamStore,
    ) -> Result<(), Refusal> {
        if pos_ne_m.is_some_and(|q| !(q[0].is_finite() && q[1].is_finite())) {
            return Err(Refusal::BadArgument("position"));
        }
        if alt_m.is_some_and(|a| !a.is_finite()) {
            return Err(Refusal::BadArgument("altitude"));
        }
        if yaw_rad.is_some_and(|a| !a.is_finite()) {
            return Err(Refusal::BadArgument("yaw"));
        }
        if speed_m_s.is_some_and(|a| !a.is_finite()) {
            return Err(Refusal::BadArgument("speed"));
        }
        if !self.armed {
            return Err(Refusal::NotArmed);
        }
        if !self.in_air {
            return Err(Refusal::Landed);
        }
        if !self.position_ready() {
            return Err(Refusal::NoPosition);
        }
        if !change_mode && self.mode != FlightMode::Loiter {
            return Err(Refusal::NotInLoiter);
        }
        if let Some((dist_m, max_m)) = pos_ne_m.and_then(|q| self.outside_geofence(q, p)) {
            return Err(Refusal::OutsideGeofence { dist_m, max_m });
        }
        if let Some(a) = alt_m.filter(|a| *a < self.home_h_m) {
            return Err(Refusal::BelowHome {
                below_m: self.home_h_m - a,
            });
        }
        if self.mode != FlightMode::Loiter {
            self.set_mode(FlightMode::Loiter, t, p);
        } else {
            self.failsafe = None;
        }
        let lim = self.limits(p);
        if let Some(a) = alt_m {
            let _ = self.shaper.set_altitude(a, &lim);
        }
        if let Some(y) = yaw_rad {
            let _ = self.shaper.set_yaw(y);
        }
        if let Some(to) = pos_ne_m {
            let speed = speed_m_s
                .filter(|v| *v > 0.0)
                .unwrap_or(p.f64(Param::MPC_XY_CRUISE))
                .min(p.f64(Param::MPC_XY_VEL_MAX));
            self.fly_to(t, to, speed, p);
        }
        self.notice(
            t,
            Severity::Info,
            Text::from_str_truncated("reposition accepted"),
        );
        Ok(())
    }

    fn stream_alive(&self, time_s: f64, p: &ParamStore) -> bool {
        self.last_setpoint_s
            .is_some_and(|t| time_s - t <= p.f64(Param::COM_OF_LOSS_T))
    }

    /// A mode change by command (clears the failsafe latch) or by a failsafe.
    fn set_mode(&mut self, mode: FlightMode, time_s: f64, p: &ParamStore) {
        self.failsafe = None;
        self.enter_mode(mode, time_s, p);
    }

    fn enter_mode(&mut self, mode: FlightMode, time_s: f64, p: &ParamStore) {
        let was = self.mode;
        let positioned = self.horizontal != Horizontal::Off;
        if (was == FlightMode::Mission && mode != FlightMode::Mission)
            || (positioned && !Self::holds_position(mode))
        {
            // Continue from where the trajectory (or the position loop) left the reference.
            self.shaper = Shaper::from_reference(&self.reference);
        }
        let plan_flies = mode == FlightMode::Mission && self.plan.is_some();
        if !Self::holds_position(mode) && !plan_flies {
            self.horizontal = Horizontal::Off;
        }
        self.mode = mode;
        let lim = self.limits(p);
        match mode {
            FlightMode::AltCtl => self.shaper.hold(&lim),
            FlightMode::PosCtl | FlightMode::Loiter => {
                self.shaper.hold(&lim);
                self.hold_here(time_s, None);
            }
            FlightMode::Rtl => {
                self.shaper.hold(&lim);
                self.hold_here(time_s, None);
                self.rtl_phase = RtlPhase::Climb;
                let climb_to = (self.home_h_m + p.f64(Param::RTL_RETURN_ALT)).min(lim.alt_max_m);
                if climb_to > self.shaper.axis(3).target() {
                    let _ = self.shaper.set_altitude(climb_to, &lim);
                }
            }
            FlightMode::Takeoff => {
                self.shaper.hold(&lim);
                self.hold_here(time_s, None);
                let target = self.takeoff_target_m.min(lim.alt_max_m);
                let _ = self.shaper.set_altitude(target, &lim);
                if self.armed && !self.in_air {
                    self.landed = LandedState::Takeoff;
                }
            }
            FlightMode::Land => {
                self.shaper.hold(&lim);
                self.hold_here(time_s, None);
                self.shaper.descend();
                self.touchdown_since_s = None;
                self.touched_down_at_s = None;
                if self.in_air {
                    self.landed = LandedState::Landing;
                }
            }
            FlightMode::Offboard => {
                self.shaper.hold(&lim);
                if let Some((r, pi, y)) = self.pending_attitude {
                    let _ = self.shaper.set_attitude(r, pi, y, &lim);
                }
                // A rate seeds OFFBOARD only if it is still being commanded.
                let loss_s = p.f64(Param::COM_OF_LOSS_T);
                match self.pending_alt {
                    Some(AxisSetpoint::To(h)) => {
                        let _ = self.shaper.set_altitude(h, &lim);
                    }
                    Some(r) => {
                        if let Some(v) = r.live_rate(time_s, loss_s) {
                            let _ = self.shaper.set_climb_rate(v, &lim);
                        }
                    }
                    None => {}
                }
                match self.pending_yaw {
                    Some(AxisSetpoint::To(y)) => {
                        let _ = self.shaper.set_yaw(y);
                    }
                    Some(r) => {
                        if let Some(v) = r.live_rate(time_s, loss_s) {
                            let _ = self.shaper.set_yaw_rate(v, &lim);
                        }
                    }
                    None => {}
                }
                match self.pending_horizontal {
                    Some(HorizontalSetpoint::Pos(q)) => self.hold_here(time_s, Some(q)),
                    Some(HorizontalSetpoint::Vel(v, at_s)) if time_s - at_s <= loss_s => {
                        self.hold_here(time_s, None);
                        if let Some(pos) = self.hold_point(time_s).filter(|_| self.position_ready())
                        {
                            self.horizontal = Horizontal::Velocity { pos, vel: v, at_s };
                        }
                    }
                    _ => {}
                }
            }
            FlightMode::Mission if plan_flies => self.plan_enter(time_s, p),
            FlightMode::Mission => {
                self.mission_start_s = time_s;
                self.mission_blend = Some(self.reference);
            }
        }
        if was != mode {
            self.notice(
                time_s,
                Severity::Info,
                Text::format(format_args!("mode {}", mode.name())),
            );
        }
    }

    /// The modes that hold position (when a position loop and a position are there).
    fn holds_position(mode: FlightMode) -> bool {
        !matches!(
            mode,
            FlightMode::AltCtl | FlightMode::Mission | FlightMode::Offboard
        )
    }

    fn disarm(&mut self, time_s: f64, why: &str) {
        self.armed = false;
        self.in_air = false;
        self.landed = LandedState::OnGround;
        self.touchdown_since_s = None;
        self.touched_down_at_s = None;
        self.notice(time_s, Severity::Info, Text::from_str_truncated(why));
        self.horizontal = Horizontal::Off;
        self.plan_disarmed();
        if matches!(
            self.mode,
            FlightMode::Land | FlightMode::Takeoff | FlightMode::Rtl
        ) {
            self.mode = FlightMode::AltCtl;
        }
    }

    /// A setpoint at autopilot time `time_s`. Non-finite values are refused (nothing
    /// changes); in OFFBOARD the targets change now, clamped into the envelope; otherwise the
    /// setpoint is recorded (it keeps the stream alive and seeds OFFBOARD on entry).
    pub fn setpoint(
        &mut self,
        sp: &Setpoint,
        time_s: f64,
        p: &ParamStore,
    ) -> Result<SetpointOutcome, SetpointError> {
        sp.validate()?;
        if let Setpoint::Horizontal {
            pos_ne_m: Some(q), ..
        } = *sp
        {
            if let Some((dist_m, max_m)) = self.outside_geofence(q, p) {
                return Err(SetpointError::OutsideGeofence { dist_m, max_m });
            }
        }
        self.last_setpoint_s = Some(time_s);
        match *sp {
            Setpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad,
            } => {
                self.pending_attitude = Some((roll_rad, pitch_rad, yaw_rad));
                if yaw_rad.is_some() {
                    self.pending_yaw = None;
                }
            }
            Setpoint::Altitude {
                alt_m,
                climb_rate_m_s,
                yaw_rad,
                yaw_rate_rad_s,
            } => {
                let rate = |rate| AxisSetpoint::Rate { rate, at_s: time_s };
                if let Some(h) = alt_m {
                    self.pending_alt = Some(AxisSetpoint::To(h));
                } else if let Some(v) = climb_rate_m_s {
                    self.pending_alt = Some(rate(v));
                }
                if let Some(y) = yaw_rad {
                    self.pending_yaw = Some(AxisSetpoint::To(y));
                } else if let Some(r) = yaw_rate_rad_s {
                    self.pending_yaw = Some(rate(r));
                }
            }
            Setpoint::Horizontal {
                pos_ne_m,
                vel_ne_m_s,
            } => {
                if let Some(q) = pos_ne_m {
                    self.pending_horizontal = Some(HorizontalSetpoint::Pos(q));
                } else if let Some(v) = vel_ne_m_s {
                    let vmax = p.f64(Param::MPC_XY_VEL_MAX);
                    let n = v[0].hypot(v[1]);
                    let v = if n > vmax {
                        [v[0] * vmax / n, v[1] * vmax / n]
                    } else {
                        v
                    };
                    self.pending_horizontal = Some(HorizontalSetpoint::Vel(v, time_s));
                }
            }
        }
        if matches!(sp, Setpoint::Attitude { .. }) {
            self.pending_horizontal = None;
        }
        let lim = self.limits(p);
        let mut clamped = Clamped::default();
        let applied = self.mode == FlightMode::Offboard;
        match *sp {
            Setpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad,
            } => {
                let (r, pi, _) = crate::shaper::limit_tilt(roll_rad, pitch_rad, lim.tilt_max_rad);
                clamped.tilt = r != roll_rad || pi != pitch_rad;
                if applied && self.horizontal != Horizontal::Off {
                    // Attitude setpoints take over from the position loop where it left φd, θd.
                    self.shaper = Shaper::from_reference(&self.reference);
                    self.horizontal = Horizontal::Off;
                }
                if applied {
                    clamped = self
                        .shaper
                        .set_attitude(roll_rad, pitch_rad, yaw_rad, &lim)?;
                }
            }
            Setpoint::Altitude {
                alt_m,
                climb_rate_m_s,
                yaw_rad,
                yaw_rate_rad_s,
            } => {
                let outside =
                    |v: f64, l: &crate::shaper::AxisLimits| v > l.vel_pos_max || v < -l.vel_neg_max;
                if let Some(h) = alt_m {
                    clamped.altitude = h < lim.alt_min_m || h > lim.alt_max_m;
                    if applied {
                        clamped = self.shaper.set_altitude(h, &lim)?;
                    }
                } else if let Some(v) = climb_rate_m_s {
                    clamped.rate = outside(v, &lim.axes[3]);
                    if applied {
                        clamped.rate = self.shaper.set_climb_rate(v, &lim)?.rate;
                    }
                }
                if let Some(y) = yaw_rad {
                    if applied {
                        self.shaper.set_yaw(y)?;
                    }
                } else if let Some(r) = yaw_rate_rad_s {
                    clamped.rate |= outside(r, &lim.axes[2]);
                    if applied {
                        clamped.rate |= self.shaper.set_yaw_rate(r, &lim)?.rate;
                    }
                }
            }
            Setpoint::Horizontal { .. } if applied && self.position_ready() => {
                match self.pending_horizontal {
                    Some(HorizontalSetpoint::Pos(q)) => self.hold_here(time_s, Some(q)),
                    Some(HorizontalSetpoint::Vel(v, at_s)) => {
                        self.hold_here(time_s, None);
                        if let Some(pos) = self.hold_point(time_s) {
                            self.horizontal = Horizontal::Velocity { pos, vel: v, at_s };
                        }
                    }
                    None => {}
                }
            }
            Setpoint::Horizontal { .. } => {}
        }
        if clamped.any() && time_s - self.clamp_notice_at_s >= CLAMP_NOTICE_MIN_S {
            self.clamp_notice_at_s = time_s;
            let what = if clamped.tilt {
                "tilt"
            } else if clamped.altitude {
                "altitude"
            } else {
                "rate"
            };
            self.notice(
                time_s,
                Severity::Warning,
                Text::format(format_args!("setpoint clamped: {what} outside envelope")),
            );
        }
        Ok(SetpointOutcome { applied, clamped })
    }

    /// One control step at autopilot time `inputs.time_s`. Allocation-free.
    pub fn step(&mut self, inputs: &Inputs, p: &ParamStore) -> Outputs {
        let t = inputs.time_s;
        let dt = match self.last_time_s {
            Some(prev) if t.is_finite() && t > prev => (t - prev).min(MAX_STEP_S),
            _ => 0.0,
        };
        if t.is_finite() && self.last_time_s.is_none_or(|prev| t > prev) {
            self.last_time_s = Some(t);
        }
        let t = self.now();
        let state_ok = inputs.state.is_finite();
        if state_ok {
            self.last_state = inputs.state;
        }
        let state = self.last_state;
        if let Some(h) = inputs.horizontal.filter(|h| {
            h.pos_ne_m
                .iter()
                .chain(&h.vel_ne_m_s)
                .all(|v| v.is_finite())
        }) {
            self.last_horizontal_state = Some(h);
        }
        self.last_horizontal_ref = None;
        self.mission_available = inputs.mission_reference.is_some_and(|r| r.is_finite());
        let just_armed = std::mem::take(&mut self.just_armed);
        let mut just_disarmed = false;

        // Sim link.
        if !inputs.sim_link_alive && !self.sim_lost_reported {
            self.sim_lost_reported = true;
            self.notice(
                t,
                Severity::Critical,
                Text::from_str_truncated("sim link lost"),
            );
        } else if inputs.sim_link_alive && self.sim_lost_reported {
            self.sim_lost_reported = false;
            self.notice(t, Severity::Info, Text::from_str_truncated("sim link back"));
        }

        if !self.armed {
            // Follow the vehicle so that arming starts the reference where it is.
            if state_ok {
                self.shaper = Shaper::at_rest(&state.xi1);
                self.home_h_m = state.xi1[3];
            }
            if let Some(h) = self.last_horizontal_state {
                self.home_ne_m = h.pos_ne_m;
            }
            self.reference = self.shaper.reference();
            return self.outputs(state, just_armed, false);
        }

        let h_rel = state.xi1[3] - self.home_h_m;
        if state_ok
            && !self.in_air
            && h_rel > p.f64(Param::LNDMC_ALT_GND)
            && self.touched_down_at_s.is_none()
        {
            self.in_air = true;
            self.landed = match self.mode {
                FlightMode::Takeoff => LandedState::Takeoff,
                _ if self.landing() => LandedState::Landing,
                _ => LandedState::InAir,
            };
        }

        if state_ok {
            self.failsafes(inputs, &state, h_rel, t, p);
        }

        // Mode behaviour.
        match self.mode {
            FlightMode::Takeoff
                if self.shaper.axis(3).is_settled(0.0)
                    && self.shaper.axis(3).x
                        >= self.takeoff_target_m.min(self.limits(p).alt_max_m) - 1e-9 =>
            {
                self.notice(
                    t,
                    Severity::Info,
                    Text::from_str_truncated("takeoff complete"),
                );
                self.enter_mode(FlightMode::AltCtl, t, p);
                if self.in_air {
                    self.landed = LandedState::InAir;
                }
            }
            FlightMode::Rtl
                if self.rtl_phase == RtlPhase::Climb && self.shaper.axis(3).is_settled(1e-3) =>
            {
                let speed = p.f64(Param::MPC_XY_CRUISE);
                let home = self.home_ne_m;
                self.fly_to(t, home, speed, p);
                self.rtl_phase = RtlPhase::Return;
                self.notice(
                    t,
                    Severity::Info,
                    Text::from_str_truncated("RTL: returning"),
                );
            }
            FlightMode::Rtl if self.rtl_phase == RtlPhase::Return => {
                let arrived = match self.horizontal {
                    Horizontal::Leg { leg, start_s } => t - start_s >= leg.duration_s(),
                    _ => true,
                };
                if arrived {
                    self.rtl_phase = RtlPhase::Descend;
                    let home = self.home_ne_m;
                    self.hold_here(t, Some(home));
                    let lim = self.limits(p);
                    self.shaper.hold(&lim);
                    self.shaper.descend();
                    self.touchdown_since_s = None;
                    self.touched_down_at_s = None;
                    if self.in_air {
                        self.landed = LandedState::Landing;
                    }
                    self.notice(t, Severity::Info, Text::from_str_truncated("RTL: landing"));
                }
            }
            FlightMode::Mission if state_ok && self.flying_plan() && !self.landing() => {
                self.plan_step(t, &state, p);
            }
            _ if self.landing() => {
                if let Some(td) = self.touched_down_at_s {
                    if t - td >= p.f64(Param::COM_DISARM_LAND) {
                        self.disarm(t, "landed, disarmed");
                        just_disarmed = true;
                    }
                } else if state_ok {
                    let slow = state.xi2[3].abs() < p.f64(Param::LNDMC_Z_VEL_MAX);
                    let low_thrust =
                        inputs.force_cmd_n.sum() < p.f64(Param::LNDMC_THR_FRAC) * self.weight_n;
                    if !self.in_air || (slow && low_thrust) {
                        let since = *self.touchdown_since_s.get_or_insert(t);
                        if !self.in_air || t - since >= p.f64(Param::LNDMC_TRIG_S) {
                            self.touched_down_at_s = Some(t);
                            self.in_air = false;
                            self.landed = LandedState::OnGround;
                            let lim = self.limits(p);
                            if self.horizontal != Horizontal::Off {
                                // On the ground: level, no more position holding.
                                self.shaper = Shaper::from_reference(&self.reference);
                                self.horizontal = Horizontal::Off;
                            }
                            self.shaper.stop(&lim);
                            self.notice(t, Severity::Info, Text::from_str_truncated("touchdown"));
                            self.plan_touchdown(t);
                        }
                    } else {
                        self.touchdown_since_s = None;
                    }
                }
            }
            _ => {}
        }
        if self.armed
            && !self.in_air
            && self.mode != FlightMode::Takeoff
            && self.touched_down_at_s.is_none()
        {
            let prflt = p.f64(Param::COM_DISARM_PRFLT);
            if prflt > 0.0 && t - self.armed_at_s >= prflt {
                self.disarm(t, "disarmed: no takeoff");
                just_disarmed = true;
            }
        }
        if !self.armed {
            self.reference = self.shaper.reference();
            return self.outputs(state, just_armed, just_disarmed);
        }

        // Reference.
        let lim = self.limits(p);
        self.expire_rates(t, &lim, p);
        let shaped = self.shaper.step(dt, &lim);
        self.reference = if self.mode == FlightMode::Mission && !self.flying_plan() {
            match inputs.mission_reference.filter(|r| r.is_finite()) {
                Some(traj) => match self.mission_blend {
                    Some(_) => {
                        let tau = t - self.mission_start_s;
                        let blend_s = p.f64(Param::MIS_BLEND_S);
                        if tau >= blend_s {
                            self.mission_blend = None;
                            traj
                        } else {
                            blend(&shaped, &traj, tau, blend_s)
                        }
                    }
                    None => traj,
                },
                None => {
                    // The trajectory ended or went away: hold from where it left us.
                    self.notice(
                        t,
                        Severity::Warning,
                        Text::from_str_truncated("mission ended: holding"),
                    );
                    self.enter_mode(FlightMode::AltCtl, t, p);
                    self.shaper.reference()
                }
            }
        } else {
            shaped
        };
        self.position_step(t, dt, p);
        // The shaper keeps following the held reference during the blend; once the mission
        // flies on its own, keep it at the mission reference so leaving is seamless.
        if self.mode == FlightMode::Mission && !self.flying_plan() && self.mission_blend.is_none() {
            self.shaper = Shaper::from_reference(&self.reference);
        }
        self.outputs(state, just_armed, just_disarmed)
    }

    /// The position loop's step in a position-holding mode: φd, θd (with their derivatives)
    /// of `self.reference` from the horizontal reference and the measured horizontal state,
    /// at the reference's ψd and ḧd (its jerk and snap taken as zero: the shaper's altitude
    /// reference is C², so the tilt's second derivative misses the altitude jerk's share while
    /// the altitude changes; holding altitude it is exact).
    fn position_step(&mut self, t: f64, dt: f64, p: &ParamStore) {
        if let Horizontal::Velocity { pos, vel, at_s } = self.horizontal {
            if t - at_s > p.f64(Param::COM_OF_LOSS_T) {
                // The velocity is no longer commanded: hold where the reference is.
                self.horizontal = Horizontal::Hold(pos);
            } else {
                self.horizontal = Horizontal::Velocity {
                    pos: [pos[0] + vel[0] * dt, pos[1] + vel[1] * dt],
                    vel,
                    at_s,
                };
            }
        }
        let (Some(href), Some(hs)) = (self.horizontal_at(t), self.last_horizontal_state) else {
            return;
        };
        let Some(pl) = self.position_loop.as_mut() else {
            return;
        };
        let r = self.reference;
        let other = OtherAxes {
            yaw_rad: Jet::new(r.pos[2], r.vel[2], r.acc[2]),
            h_acc_m_s2: Jet::constant(r.acc[3]),
        };
        let out = pl.step(&href, &hs, &other);
        out.apply(&mut self.reference);
        self.last_horizontal_ref = Some(href);
    }

    /// A climb or yaw rate that no setpoint has repeated for `COM_OF_LOSS_T` (the stream may
    /// go on with other setpoints, e.g. attitude only) stops: that axis comes to rest where it
    /// can without reversing, as in hold.
    fn expire_rates(&mut self, t: f64, lim: &ShaperLimits, p: &ParamStore) {
        let loss_s = p.f64(Param::COM_OF_LOSS_T);
        let live = |sp: Option<AxisSetpoint>| sp.and_then(|a| a.live_rate(t, loss_s)).is_some();
        if self.shaper.climb_rate().is_some_and(|r| r != 0.0) && !live(self.pending_alt) {
            let _ = self.shaper.set_climb_rate(0.0, lim);
        }
        if self.shaper.yaw_rate().is_some_and(|r| r != 0.0) && !live(self.pending_yaw) {
            let _ = self.shaper.set_yaw_rate(0.0, lim);
        }
    }

    /// Says whether the lost-rotor recovery flies the vehicle on three rotors: it gives up yaw
    /// and spins about a tilted thrust axis, so the `FS_TILT_MAX` envelope is not checked
    /// while it does (the altitude envelope still is).
    pub fn set_three_rotors(&mut self, on: bool) {
        self.three_rotors = on;
    }

    fn failsafes(&mut self, inputs: &Inputs, state: &State, h_rel: f64, t: f64, p: &ParamStore) {
        // Envelope (the tilt part not on three rotors: the relaxed hover flies tilted).
        let tilt = if self.three_rotors {
            0.0
        } else {
            tilt_rad(state)
        };
        let tilt_max = p.f64(Param::FS_TILT_MAX);
        let alt_max = p.f64(Param::FS_ALT_MAX);
        let exceeded = if tilt > tilt_max {
            Some(Failsafe::Tilt)
        } else if h_rel > alt_max {
            Some(Failsafe::Altitude)
        } else {
            None
        };
        match exceeded {
            Some(which) if self.in_air && !self.envelope_latched => {
                self.envelope_latched = true;
                let act = p.value(Param::FS_ENV_ACT) as i32;
                let action = match act {
                    1 => " recovering",
                    2 => " landing",
                    _ => "",
                };
                let text = match which {
                    Failsafe::Tilt => Text::format(format_args!(
                        "failsafe: tilt {:.0} deg > {:.0} deg{action}",
                        tilt.to_degrees(),
                        tilt_max.to_degrees()
                    )),
                    _ => Text::format(format_args!(
                        "failsafe: altitude {h_rel:.1} m > {alt_max:.1} m{action}"
                    )),
                };
                self.notice(t, Severity::Critical, text);
                match act {
                    1 => self.failsafe_mode(which, FlightMode::AltCtl, t, p),
                    2 => self.failsafe_mode(which, FlightMode::Land, t, p),
                    _ => {}
                }
            }
            None => self.envelope_latched = false,
            _ => {}
        }
        // OFFBOARD stream.
        if self.mode == FlightMode::Offboard && !self.stream_alive(t, p) {
            let (text, to) = match p.value(Param::COM_OBL_ACT) as i32 {
                0 => ("failsafe: offboard lost, landing", FlightMode::Land),
                2 if self.in_air && self.position_ready() => {
                    ("failsafe: offboard lost, returning", FlightMode::Rtl)
                }
                _ => ("failsafe: offboard lost, holding", self.hold_mode()),
            };
            self.notice(t, Severity::Critical, Text::from_str_truncated(text));
            self.failsafe_mode(Failsafe::OffboardLoss, to, t, p);
        }
        // Home distance.
        let fence = self
            .last_horizontal_state
            .and_then(|h| self.outside_geofence(h.pos_ne_m, p));
        match fence {
            Some((dist, max)) if self.in_air && !self.geofence_latched => {
                self.geofence_latched = true;
                let act = p.value(Param::GF_ACTION) as i32;
                let (what, to) = match act {
                    2 => (" holding", Some(self.hold_mode())),
                    3 if self.position_ready() => (" returning", Some(FlightMode::Rtl)),
                    5 => (" landing", Some(FlightMode::Land)),
                    _ => ("", None),
                };
                if act != 0 {
                    self.notice(
                        t,
                        Severity::Critical,
                        Text::format(format_args!(
                            "failsafe: {dist:.0} m from home > {max:.0} m{what}"
                        )),
                    );
                }
                if let Some(to) = to.filter(|m| *m != self.mode && !self.landing()) {
                    self.failsafe_mode(Failsafe::Geofence, to, t, p);
                }
            }
            None => self.geofence_latched = false,
            _ => {}
        }
        // GCS links.
        let lost = inputs
            .gcs_silence_s
            .is_some_and(|s| s.is_nan() || s > p.f64(Param::COM_DL_LOSS_T));
        if lost && !self.gcs_loss_latched {
            self.gcs_loss_latched = true;
            let act = p.value(Param::NAV_DLL_ACT) as i32;
            if self.in_air && act != 0 && !self.landing() && self.mode != FlightMode::Rtl {
                let (text, to) = match act {
                    3 => ("failsafe: GCS link lost, landing", FlightMode::Land),
                    2 if self.position_ready() => {
                        ("failsafe: GCS link lost, returning", FlightMode::Rtl)
                    }
                    _ => ("failsafe: GCS link lost, holding", self.hold_mode()),
                };
                self.notice(t, Severity::Critical, Text::from_str_truncated(text));
                if self.mode != to {
                    self.failsafe_mode(Failsafe::GcsLoss, to, t, p);
                }
            } else {
                self.notice(
                    t,
                    Severity::Warning,
                    Text::from_str_truncated("GCS link lost"),
                );
            }
        } else if !lost && self.gcs_loss_latched {
            self.gcs_loss_latched = false;
            self.notice(t, Severity::Info, Text::from_str_truncated("GCS link back"));
        }
    }

    /// The mode a "hold" failsafe goes to: AUTO.LOITER (position hold) when position control is
    /// possible, ALTCTL otherwise.
    fn hold_mode(&self) -> FlightMode {
        if self.position_ready() {
            FlightMode::Loiter
        } else {
            FlightMode::AltCtl
        }
    }

    fn failsafe_mode(&mut self, which: Failsafe, mode: FlightMode, t: f64, p: &ParamStore) {
        self.enter_mode(mode, t, p);
        self.failsafe = Some(which);
    }

    fn outputs(&mut self, state: State, just_armed: bool, just_disarmed: bool) -> Outputs {
        let mut control_state = state;
        control_state.xi1[2] = align_yaw(state.xi1[2], self.reference.pos[2]);
        Outputs {
            reference: self.reference,
            control_state,
            armed: self.armed,
            mode: self.mode,
            landed: self.landed,
            just_armed,
            just_disarmed,
            failsafe: self.failsafe,
            horizontal: self.last_horizontal_ref,
            mission: self.take_mission_status(),
        }
    }
}

/// Tilt of the body z axis from the vertical, acos(cos φ cos θ) \[rad\].
pub fn tilt_rad(state: &State) -> f64 {
    (state.xi1[0].cos() * state.xi1[1].cos())
        .clamp(-1.0, 1.0)
        .acos()
}

/// C² blend from reference `a` to `b` over `duration_s`, at `tau_s` into it, with the quintic
/// smoothstep s: pos = a + s (b − a), and its exact first and second derivatives.
pub fn blend(a: &Reference, b: &Reference, tau_s: f64, duration_s: f64) -> Reference {
    let (s, ds, dds) = dobc::kinematics::smoothstep5(tau_s / duration_s);
    let (ds, dds) = (ds / duration_s, dds / (duration_s * duration_s));
    let mut dp = b.pos - a.pos;
    dp[2] = crate::shaper::wrap_pi(dp[2]);
    let dv = b.vel - a.vel;
    let da = b.acc - a.acc;
    Reference {
        pos: a.pos + dp * s,
        vel: a.vel + dv * s + dp * ds,
        acc: a.acc + da * s + dv * (2.0 * ds) + dp * dds,
    }
}

impl fmt::Display for Failsafe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Failsafe::OffboardLoss => "offboard setpoints lost",
            Failsafe::GcsLoss => "GCS links lost",
            Failsafe::Tilt => "tilt envelope exceeded",
            Failsafe::Altitude => "altitude envelope exceeded",
            Failsafe::Geofence => "home distance limit exceeded",
        })
    }
}
