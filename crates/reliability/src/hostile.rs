//! Hostile input through the message-handling path, without sockets: the fuzz target in
//! `fuzz/`, the deterministic proptest in CI and the flood test all use this module.
//!
//! [`Harness`] holds what a datagram reaches in the autopilot:
//! - GCS links: the framing ([`link::frame::parse_frame`]), then
//!   [`link::gcs::GcsCore::on_message`] / `on_undecodable`, as the GCS thread's datagram loop
//!   (`link::gcs::hub`) calls them, then the requests into the flight computer
//!   ([`autopilot::flight_computer::FlightComputer`], through a [`Loopback`] port), then one control
//!   step of the vehicle (`sil up`'s rigid body standing on the ground).
//! - the sim link: the framing, then the decoders both ends apply (`ODOMETRY`,
//!   `HIL_STATE_QUATERNION`, `HIL_SENSOR` at the autopilot; `HIL_ACTUATOR_CONTROLS`,
//!   `MAV_CMD_INJECT_FAILURE` at the plant), and decoded states into the flight computer.
//!
//! It panics (which is what a fuzzer and a test catch) when an invariant breaks:
//! - every command addressed to us is answered exactly once (`COMMAND_ACK` from the GCS side,
//!   or from the flight computer for the ones it carries out);
//! - the GCS side's and the flight computer's parameters agree, pass their cross-checks, and
//!   change only through an accepted `PARAM_SET`;
//! - every request handed to the flight computer is finite; decoded sim-link values are
//!   finite and in range;
//! - the control step's outputs (normalised commands, forces, reference) are finite and in
//!   range.
//!
//! [`Generator`] makes hostile datagrams from a seed: random bytes, truncated frames, bad
//! checksums, unknown message ids, frames for other systems, and well-formed messages with
//! NaN, infinite or huge fields (setpoints, parameters, command arguments, intervals).

use autopilot::flight_computer::{FlightComputer, Start, initial_params};
use dobc::Law;
use dobc::kinematics::RigidState;
use link::frame::{DropReason, Encoder, Parsed, parse_frame};
use link::gcs::{CoreConfig, Disposition, Event, GcsCore, Loopback, Output, Request, Setpoint};
use link::mavlink::dialects::common::*;
use link::mavlink::{MavHeader, Message};
use link::sim::{
    decode_actuator_controls, decode_hil_sensor, decode_hil_state_quaternion, decode_odometry,
};
use link::{FailureCommand, GeoOrigin};
use plant::{FaultSchedule, Plant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::Scenario;
use std::net::SocketAddr;
use std::sync::OnceLock;

/// `sil up`'s scenario: the paper's quadrotor as a rigid body on the ground.
pub const INTERACTIVE_TOML: &str = include_str!("../../sil/assets/interactive.toml");

fn scenario() -> &'static Scenario {
    static S: OnceLock<Scenario> = OnceLock::new();
    S.get_or_init(|| {
        Scenario::from_toml_str(INTERACTIVE_TOML, "interactive.toml")
            .expect("crates/sil/assets/interactive.toml is a valid scenario")
    })
}

/// What the harness saw, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Datagrams fed.
    pub datagrams: u64,
    /// Frames with a good checksum that decoded.
    pub frames: u64,
    /// Runs of bytes before a frame marker.
    pub garbage: u64,
    /// Bad checksums (or ids outside the dialect).
    pub bad_crc: u64,
    /// Good checksum, undecodable payload.
    pub decode_errors: u64,
    /// Unsupported MAVLink 2 flags.
    pub unsupported: u64,
    /// Datagrams ending inside a frame.
    pub truncated: u64,
    /// GCS messages handled.
    pub handled: u64,
    /// GCS messages for another system or component.
    pub not_for_us: u64,
    /// GCS messages with no use.
    pub ignored: u64,
    /// GCS messages refused for their content.
    pub refused: u64,
    /// Commands addressed to us.
    pub commands: u64,
    /// Answers to them (`COMMAND_ACK`s).
    pub acks: u64,
    /// Requests handed to the flight computer.
    pub requests: u64,
    /// Accepted parameter changes.
    pub param_changes: u64,
    /// Sim-link messages decoded.
    pub sim_decoded: u64,
    /// Sim-link messages refused by validation.
    pub sim_refused: u64,
    /// Control steps run.
    pub steps: u64,
}

impl Counts {
    /// Everything dropped before the protocol (framing).
    pub fn dropped(&self) -> u64 {
        self.garbage + self.bad_crc + self.decode_errors + self.unsupported + self.truncated
    }
}

/// The message-handling path of one autopilot, fed by hand.
pub struct Harness {
    core: GcsCore,
    out: Vec<Output>,
    fc: FlightComputer,
    gcs: Loopback,
    plant: Box<dyn Plant + Send>,
    faults: FaultSchedule,
    origin: GeoOrigin,
    peer: SocketAddr,
    k: u64,
    dt_s: f64,
    params_text: String,
    /// Counters.
    pub counts: Counts,
}

impl std::fmt::Debug for Harness {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Harness")
            .field("counts", &self.counts)
            .finish()
    }
}

impl Default for Harness {
    fn default() -> Self {
        Self::new()
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Harness {
    /// A vehicle on the ground, disarmed, with the default parameters.
    pub fn new() -> Self {
        let sc = scenario();
        let (params, problems) = initial_params(sc, Law::Dobc);
        assert!(problems.is_empty(), "{problems:?}");
        let (port, gcs) = Loopback::new(20_000);
        let fc = FlightComputer::new(sc, sc.rate_hz, params.clone(), Start::Ground, Some(port));
        let core = GcsCore::new(
            CoreConfig {
                home: GeoOrigin::PX4_SITL_HOME,
                control_dt_s: sc.dt_s,
            },
            params.clone(),
            1,
        );
        let mut h = Self {
            core,
            out: Vec::new(),
            fc,
            gcs,
            plant: sc.build_plant(),
            faults: FaultSchedule::default(),
            origin: GeoOrigin::PX4_SITL_HOME,
            peer: SocketAddr::from(([127, 0, 0, 1], 14550)),
            k: 0,
            dt_s: sc.dt_s,
            params_text: params.to_text(),
            counts: Counts::default(),
        };
        h.step(None);
        h
    }

    /// The parameters the GCS side holds.
    pub fn params(&self) -> &fcs::params::ParamStore {
        self.core.params()
    }

    /// One datagram from a ground tool on GCS link 0.
    pub fn gcs_datagram(&mut self, bytes: &[u8]) {
        self.counts.datagrams += 1;
        let mut at = 0;
        let mut commands = 0u64;
        while at < bytes.len() {
            let (used, parsed) = parse_frame(&bytes[at..]);
            match parsed {
                Parsed::Frame(frame) => {
                    self.counts.frames += 1;
                    if is_command_for_us(&frame.header, &frame.message) {
                        commands += 1;
                    }
                    let d = self.core.on_message(
                        0,
                        self.peer,
                        &frame.header,
                        &frame.message,
                        &mut self.out,
                    );
                    match d {
                        Disposition::Handled => self.counts.handled += 1,
                        Disposition::NotForUs => self.counts.not_for_us += 1,
                        Disposition::Ignored => self.counts.ignored += 1,
                        Disposition::Refused => self.counts.refused += 1,
                    }
                }
                Parsed::Dropped(DropReason::Decode) => {
                    self.counts.decode_errors += 1;
                    if self
                        .core
                        .on_undecodable(0, self.peer, &bytes[at..at + used], &mut self.out)
                    {
                        commands += 1;
                        self.counts.refused += 1;
                    }
                }
                Parsed::Dropped(DropReason::Garbage) => self.counts.garbage += 1,
                Parsed::Dropped(DropReason::BadCrc) => self.counts.bad_crc += 1,
                Parsed::Dropped(DropReason::UnsupportedFlags) => self.counts.unsupported += 1,
                Parsed::Incomplete => {
                    self.counts.truncated += 1;
                    break;
                }
            }
            at += used.max(1);
        }
        self.counts.commands += commands;
        let acks_before = self.counts.acks;
        self.dispatch();
        self.step(None);
        let acks = self.counts.acks - acks_before;
        assert_eq!(
            acks, commands,
            "{commands} commands for us in this datagram, {acks} answers"
        );
        self.check_params();
    }

    /// Hands the GCS side's outputs on, as the GCS thread does; counts the answers.
    fn dispatch(&mut self) {
        while !self.out.is_empty() {
            for o in std::mem::take(&mut self.out) {
                match o {
                    Output::Send(_, MavMessage::COMMAND_ACK(_)) | Output::SendRawAck(..) => {
                        self.counts.acks += 1;
                    }
                    Output::Send(_, m) => check_outgoing(&m),
                    Output::Request(r) => {
                        check_request(&r);
                        self.counts.requests += 1;
                        if let Request::Param { .. } = r {
                            self.counts.param_changes += 1;
                        }
                        if !self.gcs.request(r.clone()) {
                            self.core.request_dropped(&r, &mut self.out);
                        }
                    }
                    Output::PersistParams(text) => {
                        assert!(
                            fcs::params::ParamStore::from_text(&text).is_ok(),
                            "the parameter file the GCS side would write does not load back"
                        );
                        self.params_text = text;
                    }
                }
            }
        }
    }

    /// One control step (a sim-link state when given, else the plant's own), then the flight
    /// computer's answers.
    fn step(&mut self, state: Option<RigidState>) {
        self.fc
            .poll_with(&mut |_| Ok(false))
            .expect("no sim link in the harness");
        let t_s = self.k as f64 * self.dt_s;
        let s = state.unwrap_or(self.plant.truth().state);
        let step = self.fc.step(t_s, &s);
        self.counts.steps += 1;
        assert!(
            step.controls
                .iter()
                .all(|c| c.is_finite() && (0.0..=1.0).contains(c)),
            "controls {:?} at t = {t_s} s",
            step.controls
        );
        assert!(
            finite(step.status.force_n.as_slice()),
            "forces {:?}",
            step.status.force_n
        );
        assert!(
            finite(step.reference.pos.as_slice())
                && finite(step.reference.vel.as_slice())
                && finite(step.reference.acc.as_slice()),
            "reference {:?}",
            step.reference
        );
        let f_max = scenario().vehicle.force_max_n;
        let force = dobc::Vec4::from_fn(|i, _| {
            if step.armed {
                step.controls[i] * f_max
            } else {
                0.0
            }
        });
        self.plant.step(self.dt_s, &force);
        self.k += 1;
        for e in self.gcs.events() {
            if let Event::CommandAck { .. } = e {
                self.counts.acks += 1;
            }
        }
        let _ = self.gcs.snapshots();
    }

    fn check_params(&self) {
        let gcs = self.core.params();
        assert!(
            gcs.check().is_ok(),
            "GCS-side parameters inconsistent: {:?}",
            gcs.check()
        );
        assert_eq!(
            gcs.to_text(),
            self.fc.params().to_text(),
            "the GCS side and the flight computer disagree on the parameters"
        );
        assert_eq!(
            gcs.to_text(),
            self.params_text,
            "a parameter changed without being persisted"
        );
    }

    /// One datagram on the sim link, decoded as the autopilot and the plant would.
    pub fn sim_datagram(&mut self, bytes: &[u8]) {
        self.counts.datagrams += 1;
        let mut at = 0;
        while at < bytes.len() {
            let (used, parsed) = parse_frame(&bytes[at..]);
            match parsed {
                Parsed::Frame(frame) => {
                    self.counts.frames += 1;
                    self.sim_message(&frame.message);
                }
                Parsed::Dropped(DropReason::Decode) => self.counts.decode_errors += 1,
                Parsed::Dropped(DropReason::Garbage) => self.counts.garbage += 1,
                Parsed::Dropped(DropReason::BadCrc) => self.counts.bad_crc += 1,
                Parsed::Dropped(DropReason::UnsupportedFlags) => self.counts.unsupported += 1,
                Parsed::Incomplete => {
                    self.counts.truncated += 1;
                    break;
                }
            }
            at += used.max(1);
        }
    }

    fn sim_message(&mut self, m: &MavMessage) {
        let state = match m {
            MavMessage::ODOMETRY(d) => Some(decode_odometry(d).map(|s| s.state)),
            MavMessage::HIL_STATE_QUATERNION(d) => {
                Some(decode_hil_state_quaternion(d, &self.origin).map(|s| s.state))
            }
            MavMessage::HIL_SENSOR(d) => {
                match decode_hil_sensor(d) {
                    Ok(s) => {
                        self.counts.sim_decoded += 1;
                        assert!(
                            finite(s.gyro_frd_rad_s.as_slice())
                                && finite(s.accel_frd_m_s2.as_slice())
                                && finite(s.mag_frd_gauss.as_slice())
                                && s.abs_pressure_hpa.is_finite(),
                            "{s:?}"
                        );
                    }
                    Err(_) => self.counts.sim_refused += 1,
                }
                None
            }
            MavMessage::HIL_ACTUATOR_CONTROLS(d) => {
                match decode_actuator_controls(d) {
                    Ok(c) => {
                        self.counts.sim_decoded += 1;
                        assert!(
                            c.controls.iter().all(|v| v.is_finite() && v.abs() <= 1.0),
                            "{c:?}"
                        );
                    }
                    Err(_) => self.counts.sim_refused += 1,
                }
                None
            }
            MavMessage::COMMAND_LONG(d) if d.command == MavCmd::MAV_CMD_INJECT_FAILURE => {
                match FailureCommand::from_command_long(d) {
                    Ok(c) => {
                        self.counts.sim_decoded += 1;
                        c.apply(&mut self.faults, 1.0);
                        let f = dobc::Vec4::repeat(4.0);
                        let applied = self.faults.apply(2.0, &f);
                        assert!(
                            finite(applied.as_slice())
                                && applied
                                    .iter()
                                    .zip(f.iter())
                                    .all(|(a, b)| *a >= 0.0 && a <= b),
                            "{c:?} applies {applied:?} to {f:?}"
                        );
                        // A clear keeps the schedule small between injections.
                        FailureCommand::Clear {
                            motors: link::Motors::All,
                        }
                        .apply(&mut self.faults, 3.0);
                    }
                    Err(_) => self.counts.sim_refused += 1,
                }
                None
            }
            _ => None,
        };
        match state {
            Some(Ok(s)) => {
                self.counts.sim_decoded += 1;
                let q = s.attitude.quaternion();
                assert!(
                    finite(s.position_ned_m.as_slice())
                        && finite(s.velocity_ned_m_s.as_slice())
                        && finite(s.rates_frd_rad_s.as_slice())
                        && (q.norm() - 1.0).abs() < 1e-6,
                    "{s:?}"
                );
                // A validated but wild state reaches the control step: it must stay finite.
                self.step(Some(s));
            }
            Some(Err(_)) => self.counts.sim_refused += 1,
            None => {}
        }
    }
}

/// A `COMMAND_LONG`/`COMMAND_INT` the autopilot must answer: addressed to system 1 (or
/// broadcast) and component 1 (or broadcast), not our own echo.
fn is_command_for_us(h: &MavHeader, m: &MavMessage) -> bool {
    if h.system_id == 1 && h.component_id == 1 {
        return false;
    }
    #[allow(deprecated)]
    let is_command = matches!(
        m,
        MavMessage::COMMAND_LONG(_) | MavMessage::COMMAND_INT(_) | MavMessage::SET_MODE(_)
    );
    let ts = m.target_system_id().unwrap_or(0);
    let tc = m.target_component_id().unwrap_or(0);
    is_command && (ts == 0 || ts == 1) && (tc == 0 || tc == 1)
}

/// Most items a mission may hold.
const MISSION_MAX: usize = link::gcs::mission::MAX_ITEMS as usize;

fn check_request(r: &Request) {
    match r {
        Request::Setpoint { setpoint, .. } => {
            let ok = match *setpoint {
                Setpoint::Attitude {
                    roll_rad,
                    pitch_rad,
                    yaw_rad,
                    q_wxyz,
                    thrust,
                } => {
                    finite(&[roll_rad, pitch_rad, yaw_rad])
                        && finite(&q_wxyz)
                        && thrust.is_none_or(f64::is_finite)
                }
                Setpoint::Position {
                    altitude_m,
                    climb_rate_m_s,
                    yaw_rad,
                    yaw_rate_rad_s,
                } => [altitude_m, climb_rate_m_s, yaw_rad, yaw_rate_rad_s]
                    .iter()
                    .all(|v| v.is_none_or(f64::is_finite)),
                Setpoint::Horizontal {
                    pos_ne_m, vel_m_s, ..
                } => pos_ne_m.is_none_or(|p| finite(&p)) && vel_m_s.is_none_or(|v| finite(&v)),
            };
            assert!(
                ok,
                "non-finite setpoint reached the flight computer: {setpoint:?}"
            );
        }
        Request::Param { value, .. } => assert!(value.is_finite(), "{r:?}"),
        Request::Mission(m) => {
            use fcs::mission::Action;
            for a in &m.plan.actions {
                let ok = match *a {
                    Action::Takeoff { ne_m, alt_m } => {
                        ne_m.is_none_or(|p| finite(&p)) && alt_m.is_finite()
                    }
                    Action::Waypoint {
                        ne_m,
                        alt_m,
                        hold_s,
                        acceptance_radius_m,
                    } => finite(&ne_m) && finite(&[alt_m, hold_s, acceptance_radius_m]),
                    Action::LoiterTime {
                        ne_m,
                        alt_m,
                        time_s,
                    } => ne_m.is_none_or(|p| finite(&p)) && finite(&[alt_m, time_s]),
                    Action::Land { ne_m } => ne_m.is_none_or(|p| finite(&p)),
                    Action::ReturnToLaunch => true,
                    Action::ChangeSpeed { speed_m_s } => speed_m_s.is_none_or(f64::is_finite),
                };
                assert!(
                    ok,
                    "a non-finite mission item reached the flight computer: {a:?}"
                );
            }
        }
        Request::MissionCurrent(seq) => {
            assert!(usize::from(*seq) < MISSION_MAX, "{r:?}");
        }
        Request::Command { .. } => {}
    }
}

fn check_outgoing(m: &MavMessage) {
    if let MavMessage::PARAM_VALUE(p) = m {
        assert!(p.param_value.is_finite(), "{p:?}");
    }
}

// ----------------------------------------------------------------------------------------
// Generator
// ----------------------------------------------------------------------------------------

/// Floats a validator must cope with.
pub const NASTY_F32: [f32; 14] = [
    f32::NAN,
    -f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    1e30,
    -1e30,
    1e-45,
    -0.0,
    0.0,
    0.5,
    1.0,
    -1.0,
];

/// Hostile datagrams from a seed.
#[derive(Debug, Clone)]
pub struct Generator {
    rng: ChaCha8Rng,
    seq: u8,
}

/// Kinds of hostile datagram, for counting what a flood contained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Random bytes.
    Random,
    /// A valid frame cut short.
    Truncated,
    /// A frame with a corrupted byte (bad checksum).
    BadCrc,
    /// A well-formed frame with a message id outside the dialect.
    UnknownId,
    /// A well-formed message addressed to another system or component.
    OtherSystem,
    /// A well-formed message with non-finite, huge or out-of-range fields.
    BadValues,
    /// A well-formed request that is valid and harmless (parameter list, message request,
    /// time sync): answered, state unchanged.
    Harmless,
}

impl Generator {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            seq: 0,
        }
    }

    fn nasty(&mut self) -> f32 {
        if self.rng.random_bool(0.2) {
            f32::from_bits(self.rng.random())
        } else {
            NASTY_F32[self.rng.random_range(0..NASTY_F32.len())]
        }
    }

    /// A value the validators must refuse: non-finite, or finite and absurd.
    fn invalid(&mut self) -> f32 {
        const BAD: [f32; 8] = [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            1e30,
            -1e30,
        ];
        BAD[self.rng.random_range(0..BAD.len())]
    }

    fn encode(&mut self, sys: u8, comp: u8, m: &MavMessage) -> Vec<u8> {
        let mut out = Vec::new();
        Encoder::new(sys, comp).encode(m, &mut out);
        self.seq = self.seq.wrapping_add(1);
        out
    }

    /// A ground station's frame (system 255, component 190).
    fn gcs_frame(&mut self, m: &MavMessage) -> Vec<u8> {
        self.encode(255, 190, m)
    }

    /// A well-formed message with at least one field the validators must refuse.
    pub fn bad_values(&mut self) -> MavMessage {
        let bad = self.invalid();
        let any = self.nasty();
        match self.rng.random_range(0..9) {
            // Arm/disarm with a param1 that is no whole number.
            0 => command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [bad, any, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            // Set mode with a non-finite base mode or main mode.
            1 => command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [
                    if self.rng.random_bool(0.5) { bad } else { 1.0 },
                    bad,
                    any,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            ),
            // Message interval: non-finite message id / interval.
            2 => command(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [
                    if self.rng.random_bool(0.5) { bad } else { 30.0 },
                    bad,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            ),
            // Request message with a non-finite id.
            3 => command(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [bad, any, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            // Takeoff to a non-finite or negative altitude.
            4 => command(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [
                    any,
                    any,
                    any,
                    any,
                    any,
                    any,
                    if self.rng.random_bool(0.5) {
                        f32::NEG_INFINITY
                    } else {
                        -5.0
                    },
                ],
            ),
            // Failure injection with a non-finite unit, type or size.
            5 => command(
                MavCmd::MAV_CMD_INJECT_FAILURE,
                [
                    if self.rng.random_bool(0.5) {
                        bad
                    } else {
                        101.0
                    },
                    bad,
                    any,
                    bad,
                    bad,
                    0.0,
                    0.0,
                ],
            ),
            // Parameter writes: NaN, infinite, out of range, or an unknown name.
            6 => {
                let names = [
                    "DOBC_A1",
                    "CTL_K1_H",
                    "COM_SIM_LOSS_T",
                    "FS_TILT_MAX",
                    "NO_SUCH_PARAM",
                    "\u{7f}\u{0}x",
                ];
                let name = names[self.rng.random_range(0..names.len())];
                MavMessage::PARAM_SET(PARAM_SET_DATA {
                    param_value: bad,
                    target_system: 1,
                    target_component: 1,
                    param_id: name.into(),
                    param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                })
            }
            // Attitude setpoint: non-finite or non-unit quaternion, non-finite thrust.
            7 => MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                time_boot_ms: self.rng.random(),
                q: [bad, any, any, any],
                body_roll_rate: any,
                body_pitch_rate: any,
                body_yaw_rate: any,
                thrust: bad,
                target_system: 1,
                target_component: 1,
                type_mask: AttitudeTargetTypemask::empty(),
                ..Default::default()
            }),
            // Position setpoint: non-finite z and yaw.
            _ => MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: self.rng.random(),
                x: any,
                y: any,
                z: if self.rng.random_bool(0.5) {
                    f32::NAN
                } else {
                    f32::INFINITY
                },
                vx: any,
                vy: any,
                vz: bad,
                afx: any,
                afy: any,
                afz: any,
                yaw: bad,
                yaw_rate: bad,
                type_mask: PositionTargetTypemask::empty(),
                target_system: 1,
                target_component: 1,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            }),
        }
    }

    /// Any message a ground station might send, with nasty values (valid ones included).
    pub fn any_message(&mut self) -> MavMessage {
        let v: [f32; 7] = std::array::from_fn(|_| self.nasty());
        let id = MavMessage::all_ids()[self.rng.random_range(0..MavMessage::all_ids().len())];
        match self.rng.random_range(0..4) {
            0 => self.bad_values(),
            1 => {
                let cmds = [
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavCmd::MAV_CMD_NAV_TAKEOFF,
                    MavCmd::MAV_CMD_NAV_LAND,
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    MavCmd::MAV_CMD_REQUEST_MESSAGE,
                    MavCmd::MAV_CMD_INJECT_FAILURE,
                    MavCmd::MAV_CMD_DO_REPOSITION,
                ];
                command(cmds[self.rng.random_range(0..cmds.len())], v)
            }
            // A default message of any id, its floats overwritten with nasty values by the
            // raw payload below (see `frame_of_any_id`).
            _ => MavMessage::default_message_from_id(id)
                .unwrap_or(MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())),
        }
    }

    /// A valid, harmless request: answered, nothing changes.
    pub fn harmless(&mut self) -> MavMessage {
        match self.rng.random_range(0..4) {
            0 => MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: self.rng.random_range(-1..40),
                target_system: 1,
                target_component: 1,
                param_id: "DOBC_A2".into(),
            }),
            1 => command(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            2 => MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: self.rng.random(),
                ..Default::default()
            }),
            _ => MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                custom_mode: 0,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
        }
    }

    /// A frame of a random message id with a random payload (valid checksum): most decode
    /// into messages with arbitrary field values, some fail to decode (bad enum values).
    pub fn frame_of_any_id(&mut self) -> Vec<u8> {
        let ids = MavMessage::all_ids();
        let id = ids[self.rng.random_range(0..ids.len())];
        let len = self.rng.random_range(0..=255usize);
        let payload: Vec<u8> = (0..len).map(|_| self.rng.random()).collect();
        raw_frame(255, 190, self.seq, id, &payload)
    }

    /// One hostile datagram that a flying vehicle must shrug off (no valid command that
    /// would legitimately change its flight), and its kind.
    pub fn flood_datagram(&mut self) -> (Kind, Vec<u8>) {
        match self.rng.random_range(0..100) {
            0..15 => {
                let n = self.rng.random_range(1..300);
                let mut b: Vec<u8> = (0..n).map(|_| self.rng.random()).collect();
                if self.rng.random_bool(0.3) {
                    b[0] = 0xFD; // looks like a frame start
                }
                (Kind::Random, b)
            }
            15..30 => {
                let m = self.bad_values();
                let f = self.gcs_frame(&m);
                let cut = self.rng.random_range(1..f.len());
                (Kind::Truncated, f[..cut].to_vec())
            }
            30..45 => {
                let m = self.bad_values();
                let mut f = self.gcs_frame(&m);
                let i = self.rng.random_range(1..f.len());
                f[i] ^= 1 << self.rng.random_range(0..8);
                // A flipped length byte makes a different frame; either way the CRC fails.
                (Kind::BadCrc, f)
            }
            45..55 => {
                let mut id: u32 = self.rng.random_range(0..1 << 24);
                while MavMessage::all_ids().contains(&id) {
                    id = self.rng.random_range(0..1 << 24);
                }
                let len = self.rng.random_range(0..64);
                let payload: Vec<u8> = (0..len).map(|_| self.rng.random()).collect();
                (Kind::UnknownId, raw_frame(255, 190, 0, id, &payload))
            }
            55..65 => {
                // Valid commands, even harmful ones, for system 2 or component 99.
                let (ts, tc) = if self.rng.random_bool(0.5) {
                    (2, 1)
                } else {
                    (1, 99)
                };
                let m = match self.rng.random_range(0..3) {
                    0 => command_to(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7], ts, tc),
                    1 => command_to(
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                        [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                        ts,
                        tc,
                    ),
                    _ => MavMessage::PARAM_SET(PARAM_SET_DATA {
                        param_value: 0.0,
                        target_system: ts,
                        target_component: tc,
                        param_id: "DOBC_EN".into(),
                        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                    }),
                };
                (Kind::OtherSystem, self.gcs_frame(&m))
            }
            65..95 => {
                let m = self.bad_values();
                (Kind::BadValues, self.gcs_frame(&m))
            }
            _ => {
                let m = self.harmless();
                (Kind::Harmless, self.gcs_frame(&m))
            }
        }
    }

    /// Any hostile datagram (for the harness: valid commands included).
    pub fn any_datagram(&mut self) -> Vec<u8> {
        match self.rng.random_range(0..4) {
            0 => self.flood_datagram().1,
            1 => self.frame_of_any_id(),
            2 => {
                let m = self.any_message();
                self.gcs_frame(&m)
            }
            _ => {
                // Several frames in one datagram, some garbage in between.
                let mut out = Vec::new();
                for _ in 0..self.rng.random_range(2..6) {
                    let m = self.any_message();
                    out.extend(self.gcs_frame(&m));
                    if self.rng.random_bool(0.3) {
                        out.push(self.rng.random());
                    }
                }
                out
            }
        }
    }

    /// A sim-link datagram: a state, sensor, actuator or injection message with nasty
    /// values, or a mangled one.
    pub fn sim_datagram(&mut self) -> Vec<u8> {
        let q = [self.nasty(), self.nasty(), self.nasty(), self.nasty()];
        let unit = [1.0, 0.0, 0.0, 0.0];
        // Half the messages carry only finite values (huge ones included): those pass the
        // decoders and reach the control step as wild but valid states.
        let only_finite = self.rng.random_bool(0.5);
        let v: [f32; 16] = std::array::from_fn(|_| {
            let x = self.nasty();
            if only_finite && !x.is_finite() {
                1e30
            } else {
                x
            }
        });
        let m = match self.rng.random_range(0..5) {
            0 => MavMessage::ODOMETRY(ODOMETRY_DATA {
                time_usec: self.rng.random(),
                x: v[0],
                y: v[1],
                z: v[2],
                q: if self.rng.random_bool(0.5) { q } else { unit },
                vx: v[3],
                vy: v[4],
                vz: v[5],
                rollspeed: v[6],
                pitchspeed: v[7],
                yawspeed: v[8],
                frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                child_frame_id: if self.rng.random_bool(0.5) {
                    MavFrame::MAV_FRAME_LOCAL_NED
                } else {
                    MavFrame::MAV_FRAME_BODY_FRD
                },
                ..Default::default()
            }),
            1 => MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
                time_usec: self.rng.random(),
                attitude_quaternion: if self.rng.random_bool(0.5) { q } else { unit },
                rollspeed: v[0],
                pitchspeed: v[1],
                yawspeed: v[2],
                lat: self.rng.random(),
                lon: self.rng.random(),
                alt: self.rng.random(),
                vx: self.rng.random(),
                vy: self.rng.random(),
                vz: self.rng.random(),
                ..Default::default()
            }),
            2 => MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
                time_usec: self.rng.random(),
                xacc: v[0],
                yacc: v[1],
                zacc: v[2],
                xgyro: v[3],
                ygyro: v[4],
                zgyro: v[5],
                xmag: v[6],
                ymag: v[7],
                zmag: v[8],
                abs_pressure: v[9],
                pressure_alt: v[10],
                temperature: v[11],
                ..Default::default()
            }),
            3 => MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
                time_usec: self.rng.random(),
                controls: v,
                mode: MavModeFlag::from_bits_retain(self.rng.random()),
                flags: HilActuatorControlsFlags::from_bits_retain(self.rng.random()),
            }),
            _ => command(
                MavCmd::MAV_CMD_INJECT_FAILURE,
                [
                    if self.rng.random_bool(0.5) {
                        101.0
                    } else {
                        v[0]
                    },
                    [0.0, 1.0, 3.0, 5.0, v[1]][self.rng.random_range(0..5)],
                    [0.0, 1.0, 4.0, 5.0, v[2]][self.rng.random_range(0..5)],
                    v[3],
                    v[4],
                    v[5],
                    v[6],
                ],
            ),
        };
        let mut f = self.encode(1, 51, &m);
        match self.rng.random_range(0..6) {
            0 => {
                let cut = self.rng.random_range(1..f.len());
                f.truncate(cut);
            }
            1 => {
                let i = self.rng.random_range(1..f.len());
                f[i] ^= 0x40;
            }
            _ => {}
        }
        f
    }
}

/// A `COMMAND_LONG` to system 1, component 1.
pub fn command(c: MavCmd, p: [f32; 7]) -> MavMessage {
    command_to(c, p, 1, 1)
}

/// A `COMMAND_LONG` to `target_system`, `target_component`.
pub fn command_to(c: MavCmd, p: [f32; 7], target_system: u8, target_component: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: c,
        target_system,
        target_component,
        confirmation: 0,
    })
}

/// A MAVLink 2 frame of message `id` with `payload` and a checksum that matches (the id's
/// CRC extra byte when the dialect knows it, 0 otherwise).
pub fn raw_frame(sys: u8, comp: u8, seq: u8, id: u32, payload: &[u8]) -> Vec<u8> {
    let len = payload.len().min(255);
    let mut f = vec![0xFD, len as u8, 0, 0, seq, sys, comp];
    f.extend_from_slice(&id.to_le_bytes()[..3]);
    f.extend_from_slice(&payload[..len]);
    let crc = link::mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(id));
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

/// The fuzz target's body: `data` split into datagrams (a length byte before each), the first
/// byte of each choosing the GCS link or the sim link.
pub fn fuzz_one(data: &[u8]) {
    let mut h = Harness::new();
    let mut rest = data;
    while let Some((&n, tail)) = rest.split_first() {
        let n = usize::from(n).min(tail.len());
        let (chunk, tail) = tail.split_at(n);
        match chunk.split_first() {
            Some((&sel, body)) if sel & 1 == 1 => h.sim_datagram(body),
            Some((_, body)) => h.gcs_datagram(body),
            None => {}
        }
        rest = tail;
    }
}
