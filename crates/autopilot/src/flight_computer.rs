//! The flight computer with ground stations: `fcs` (modes, shaper, fault detector, parameters)
//! around the paper's controller, driven by requests from the GCS links and reporting to them.
//!
//! Each control step ([`FlightComputer::step`]: the state sample as received and the autopilot's
//! time in, a [`ControlStep`] out; no I/O, no clock read):
//!
//! 1. [`fcs::modes::FlightControl::step`] with the measured state → the C² reference
//!    (takeoff, hold, OFFBOARD setpoints and land all go through `fcs::shaper`; AUTO.MISSION
//!    flies the scenario trajectory) and the armed flag; a scenario that flies positions
//!    (`reference.x_m`/`y_m` or `[[waypoint]]`s) has its φd, θd set in AUTO.MISSION by
//!    [`scenario::PositionFrontEnd`] from the NED position and velocity received, as `sil batch`
//!    does from the plant's truth;
//! 2. armed: one `dobc::Dobc::step` (observer eq. (13) corrected, law eqs. (25)–(26),
//!    limiting); disarmed: zero force, observer not advanced (it restarts with ΔF̂ = 0 on
//!    arming);
//! 3. [`fcs::detector::FaultDetector::update`] on ΔF̂ → `STATUSTEXT` and the `SYS_STATUS`
//!    motor-outputs bit; with a `[recovery]` scenario, [`fcs::recovery_switch::RecoverySwitch`]
//!    (the switch `sil batch` flies) watches it, and once a motor is lost hands the rotors to
//!    the relaxed-hover controller on the received state (a `STATUSTEXT` says so, the lost
//!    motor stays flagged, `NAMED_VALUE_INT` `RECOVERY` names it);
//! 4. a [`link::gcs::Snapshot`] for the telemetry streams when one is due (autopilot clock).
//!
//! Between steps, [`FlightComputer::poll`] drains what the ground stations asked (never
//! blocking): commands (answered with `COMMAND_ACK`, refusals also with a `STATUSTEXT` saying
//! why), setpoints, parameter changes (applied from the next step: `DOBC_EN` through
//! `Dobc::set_law`, gains through `Dobc::set_gains`, everything else is read by `fcs` each
//! step), and failure injections (forwarded to the plant; its `COMMAND_ACK` is relayed by
//! [`FlightComputer::plant_ack`]).

use crate::flight_log::ModeColumns;
use dobc::kinematics::{RigidState, paper_state};
use dobc::{Dobc, Law, Model, State, StepStatus, Vec4, Vehicle};
use fcs::detector::{DetectorParams, FaultDetector};
use fcs::modes::{self, Command, FlightControl, FlightMode, Inputs, Refusal};
use fcs::params::{Param, ParamStore};
use fcs::recovery_switch::RecoverySwitch;
use link::gcs::{
    ControlPort, LandedState, Px4Mode, Request, Setpoint, Severity, Snapshot, SystemState, Ticket,
    VehicleCommand,
};
use link::sim::time_usec;
use link::{AutopilotLink, CommandOutcome, FailureCommand, LinkError};
use scenario::{OutputMapping, PositionFrontEnd, Scenario, Trajectory};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// What one control step computed (the flight log row and the actuator message).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlStep {
    /// Autopilot time of the step [s].
    pub t_s: f64,
    /// The state as received, in the paper's coordinates.
    pub state: State,
    /// The reference and its derivatives at `t_s`.
    pub reference: dobc::Reference,
    /// Observer and law outputs.
    pub status: StepStatus,
    /// Normalised command per motor (output mapping of the limited forces).
    pub controls: [f64; 4],
    /// Motors armed.
    pub armed: bool,
    /// What the outer position loop saw and did, when it set φd and θd at this step (the
    /// scenario flies positions and AUTO.MISSION flew it).
    pub position: Option<scenario::PositionSample>,
}

// Sim-link health (docs/reliability.md): silent/restarted plant, sim-link drop reports.
mod sim_watch;
pub use sim_watch::{DROP_REPORT_PERIOD, RESTART_AFTER, SILENT_ANNOUNCE_PERIOD};

/// How the flight starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Armed in AUTO.MISSION at the first sample, flying the scenario trajectory from t = 0
    /// (a scenario run: `sil run`).
    Mission,
    /// Disarmed on the ground in ALTCTL, waiting for a ground station (`sil up`). AUTO.MISSION
    /// can still be selected: the trajectory is then blended in from the held reference.
    Ground,
}

/// A forwarded failure injection is answered `MAV_RESULT_FAILED` if the plant has not
/// answered within this long (wall clock; MAVSDK gives up after 3 × 0.5 s).
pub const PLANT_ACK_TIMEOUT: Duration = Duration::from_secs(1);

/// The autopilot's flight computer.
#[derive(Debug)]
pub struct FlightComputer {
    vehicle: Vehicle,
    model: Model,
    dt_s: f64,
    output: OutputMapping,
    trajectory: Trajectory,
    /// The position loop's front end when the scenario flies positions, and its state at
    /// rest (each entry into AUTO.MISSION starts the mission from there).
    position_front: Option<(PositionFrontEnd, PositionFrontEnd)>,
    /// AUTO.MISSION was flying at the last step.
    in_mission: bool,
    /// The scenario's initial heading `initial.psi_rad` [rad].
    initial_yaw_rad: f64,
    /// Added to the mission's yaw reference: the heading at arming minus the scenario's
    /// initial heading, so a plant that starts facing elsewhere is not given a yaw step [rad].
    yaw_offset_rad: f64,
    /// The outer loop of the position-holding modes (POSCTL, AUTO.LOITER, AUTO.RTL, ...): the
    /// scenario's position-loop configuration at the control period (`None` if it is not
    /// valid for that period: those modes then hold attitude).
    hold_loop: Option<fcs::position::PositionLoop>,
    start: Start,
    params: ParamStore,
    fc: Option<FlightControl>,
    /// A mission accepted (or cleared) before the first state created `fc`.
    pending_plan: Option<Option<fcs::mission::Plan>>,
    /// `Request::Mission` / `MissionCurrent` applied (wrapping; in every snapshot).
    mission_requests_applied: u32,
    /// Select AUTO.MISSION (disarmed) as soon as the mission is loaded, so that arming flies
    /// it (`--mission`).
    mission_on_arm: bool,
    dobc: Option<Dobc>,
    detector: FaultDetector,
    detector_params: DetectorParams,
    /// Complete-loss recovery, when the scenario has a `[recovery]` section.
    recovery: Option<RecoverySwitch>,
    port: Option<ControlPort>,
    pending_injections: VecDeque<(Ticket, Instant)>,
    last_status: StepStatus,
    last_state: Option<State>,
    last_t_s: f64,
    last_sample_at: Option<Instant>,
    last_mode: FlightMode,
    last_armed: bool,
    /// The last accepted setpoint of each kind (attitude, altitude/rate, horizontal): when it
    /// came (wall clock) and when it was last applied (autopilot clock). Kept per kind so that
    /// a tool streaming several (attitude and a climb rate, x/y and z) keeps each alive.
    last_setpoint: [Option<(modes::Setpoint, Instant, f64)>; 3],
    sim_watch: sim_watch::SimWatch, // reliability: flight_computer/sim_watch.rs
    /// STATUSTEXTs sent since the last [`FlightComputer::take_statustexts`] (for the flight
    /// ULog; at most `STATUSTEXT_KEPT`, later ones are not kept).
    statustexts: Vec<(Severity, fcs::text::Text)>,
}

/// STATUSTEXTs kept between two [`FlightComputer::take_statustexts`].
const STATUSTEXT_KEPT: usize = 64;

fn fcs_severity(s: fcs::text::Severity) -> Severity {
    use fcs::text::Severity as S;
    match s {
        S::Emergency => Severity::Emergency,
        S::Alert => Severity::Alert,
        S::Critical => Severity::Critical,
        S::Error => Severity::Error,
        S::Warning => Severity::Warning,
        S::Notice => Severity::Notice,
        S::Info => Severity::Info,
        S::Debug => Severity::Debug,
    }
}

fn landed(l: modes::LandedState) -> LandedState {
    match l {
        modes::LandedState::Undefined => LandedState::Undefined,
        modes::LandedState::OnGround => LandedState::OnGround,
        modes::LandedState::InAir => LandedState::InAir,
        modes::LandedState::Takeoff => LandedState::Takeoff,
        modes::LandedState::Landing => LandedState::Landing,
    }
}

/// The slot of [`FlightComputer::last_setpoint`] a setpoint is kept in.
fn setpoint_kind(s: &modes::Setpoint) -> usize {
    match s {
        modes::Setpoint::Attitude { .. } => 0,
        modes::Setpoint::Altitude { .. } => 1,
        modes::Setpoint::Horizontal { .. } => 2,
    }
}

fn px4(m: FlightMode) -> Px4Mode {
    let (main, sub) = m.px4_main_sub();
    Px4Mode::new(main, sub)
}

/// The answer a refusal gets: `TEMPORARILY_REJECTED` when waiting may help (no state from the
/// plant yet), `DENIED` otherwise (PX4 answers prearm failures with `DENIED` too).
fn refusal_outcome(r: &Refusal) -> CommandOutcome {
    match r {
        Refusal::SimLinkLost => CommandOutcome::TemporarilyRejected,
        _ => CommandOutcome::Denied,
    }
}

pub use scenario::initial_params;

/// [`initial_params`], then the parameter file at `path` on top, if given and present. A file
/// that is not whole (torn, truncated, another format) is an error: fix or remove it.
pub fn load_params(
    scenario: &Scenario,
    law: Law,
    path: Option<&std::path::Path>,
) -> anyhow::Result<(ParamStore, Vec<String>)> {
    use anyhow::Context;
    let (mut params, mut problems) = initial_params(scenario, law);
    if let Some(path) = path {
        // Temporaries of writers killed between write and rename (reliability.md).
        match link::gcs::persist::remove_stale_temporaries(path) {
            Ok(0) => {}
            Ok(n) => problems.push(format!(
                "{}: removed {n} stale temporary file(s) of killed writers",
                path.display()
            )),
            Err(e) => problems.push(format!(
                "{}: could not sweep stale temporaries: {e}",
                path.display()
            )),
        }
        match std::fs::read_to_string(path) {
            Ok(text) => {
                let report = params
                    .load_text(&text)
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("parameter file {}", path.display()))?;
                for p in &report.problems {
                    problems.push(format!("{}: {p}", path.display()));
                }
                problems.push(format!(
                    "{}: {} parameters applied",
                    path.display(),
                    report.applied
                ));
                // What the file changed from the scenario's values, so that a `DOBC_EN 0` left
                // by an earlier session does not fly plain backstepping unnoticed.
                let (start, _) = initial_params(scenario, law);
                let changed: Vec<String> = params
                    .iter()
                    .zip(start.iter())
                    .filter(|((_, _, v), (_, _, v0))| v.to_bits() != v0.to_bits())
                    .map(|((_, def, v), (_, _, v0))| format!("{}={v} (scenario: {v0})", def.name))
                    .collect();
                if !changed.is_empty() {
                    problems.push(format!(
                        "{}: differs from the scenario: {}",
                        path.display(),
                        changed.join(", ")
                    ));
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                problems.push(format!(
                    "{}: not found, starting from the defaults (it is written on the first change)",
                    path.display()
                ));
            }
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }
    if let Err(e) = params.check() {
        problems.push(format!(
            "parameters inconsistent: {e} (arming will be refused)"
        ));
    }
    Ok((params, problems))
}

impl FlightComputer {
    /// Telemetry snapshots and events dropped because the GCS thread was behind.
    pub fn gcs_dropped(&self) -> u64 {
        self.port
            .as_ref()
            .map_or(0, |p| p.snapshots_dropped() + p.events_dropped())
    }

    /// A flight computer for `scenario` at `rate_hz` with parameters `params` (see
    /// [`initial_params`]), talking to the ground stations through `port` (`None`: no GCS
    /// links).
    pub fn new(
        scenario: &Scenario,
        rate_hz: f64,
        params: ParamStore,
        start: Start,
        port: Option<ControlPort>,
    ) -> Self {
        let detector_params =
            DetectorParams::from_params(&params, scenario.model.vehicle().hover_force_n());
        Self {
            detector_params,
            vehicle: *scenario.model.vehicle(),
            model: scenario.model,
            dt_s: 1.0 / rate_hz,
            output: scenario.output,
            trajectory: scenario.reference.clone(),
            position_front: PositionFrontEnd::for_scenario(scenario).map(|f| (f.clone(), f)),
            in_mission: false,
            initial_yaw_rad: scenario.initial.xi1[2],
            yaw_offset_rad: 0.0,
            hold_loop: fcs::position::PositionLoop::new(scenario.position.config, 1.0 / rate_hz)
                .ok(),
            start,
            params,
            fc: None,
            pending_plan: None,
            mission_on_arm: false,
            mission_requests_applied: 0,
            dobc: None,
            detector: FaultDetector::new(),
            recovery: recovery_switch(scenario),
            port,
            pending_injections: VecDeque::new(),
            last_status: StepStatus::default(),
            last_state: None,
            last_t_s: 0.0,
            last_sample_at: None,
            last_mode: match start {
                Start::Mission => FlightMode::Mission,
                Start::Ground => FlightMode::AltCtl,
            },
            last_armed: start == Start::Mission,
            last_setpoint: [None; 3],
            sim_watch: sim_watch::SimWatch::default(), // reliability
            statustexts: Vec::with_capacity(STATUSTEXT_KEPT),
        }
    }

    /// The parameters in force.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// The law flying now.
    pub fn law(&self) -> Law {
        self.params.law()
    }

    /// The loop period [s].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The mode columns of the flight log for the current state.
    pub fn mode_columns(&self) -> ModeColumns {
        let (main, sub) = self.last_mode.px4_main_sub();
        ModeColumns {
            dobc_en: self.params.law() == Law::Dobc,
            px4_main_mode: main,
            px4_sub_mode: sub,
        }
    }

    /// The fault detector's flag per motor; a motor the recovery flies without stays flagged.
    pub fn motor_flagged(&self) -> [bool; 4] {
        let mut f = self.detector.flagged();
        if let Some(m) = self.recovery_lost_motor() {
            f[m] = true;
        }
        f
    }

    /// The motor (0-based) the relaxed-hover recovery flies without, once it has taken over.
    pub fn recovery_lost_motor(&self) -> Option<usize> {
        self.recovery.as_ref().and_then(|r| r.status().lost_motor)
    }

    /// The recovery's timeline (`None`: the scenario has no `[recovery]`).
    pub fn recovery_status(&self) -> Option<fcs::recovery_switch::RecoveryStatus> {
        self.recovery.as_ref().map(RecoverySwitch::status)
    }

    /// The STATUSTEXTs sent since the last call, oldest first.
    pub fn take_statustexts(&mut self) -> std::vec::Drain<'_, (Severity, fcs::text::Text)> {
        self.statustexts.drain(..)
    }

    /// Armed now.
    pub fn armed(&self) -> bool {
        self.last_armed
    }

    /// `HEARTBEAT.custom_mode` of the current mode.
    pub fn custom_mode(&self) -> u32 {
        self.last_mode.custom_mode()
    }

    fn sim_link_alive(&self) -> bool {
        let limit = Duration::from_secs_f64(self.params.f64(Param::COM_SIM_LOSS_T));
        self.last_sample_at.is_some_and(|t| t.elapsed() <= limit)
    }

    fn status(&mut self, severity: Severity, text: &fcs::text::Text) {
        if self.statustexts.len() < STATUSTEXT_KEPT {
            self.statustexts.push((severity, *text));
        }
        if let Some(port) = &self.port {
            port.status_text(severity, text);
        }
    }

    fn ack(&self, ticket: Ticket, outcome: CommandOutcome) {
        if let Some(port) = &self.port {
            port.ack(ticket, outcome);
        }
    }

    /// Drains the ground stations' requests (never blocks): commands, setpoints, parameter
    /// changes, failure injections (forwarded on `link`). Call it between steps and while
    /// waiting for samples.
    pub fn poll(&mut self, link: &mut AutopilotLink) -> Result<u64, LinkError> {
        self.poll_with(&mut |c| link.send_inject_failure(c))
    }

    /// [`FlightComputer::poll`] with the failure injections handed to `forward` (`Ok(false)`:
    /// no plant to forward to).
    pub fn poll_with(
        &mut self,
        forward: &mut dyn FnMut(&FailureCommand) -> Result<bool, LinkError>,
    ) -> Result<u64, LinkError> {
        let mut forwarded = 0;
        // Injections the plant never answered.
        while let Some((ticket, at)) = self.pending_injections.front().copied() {
            if at.elapsed() < PLANT_ACK_TIMEOUT {
                break;
            }
            self.pending_injections.pop_front();
            self.ack(ticket, CommandOutcome::Failed);
            self.status(
                Severity::Warning,
                &fcs::text::Text::from_str_truncated("failure injection: no answer from the plant"),
            );
        }
        while let Some(request) = self.port.as_mut().and_then(ControlPort::try_recv) {
            match request {
                Request::Command {
                    ticket,
                    command: VehicleCommand::InjectFailure(c),
                } => {
                    if forward(&c)? {
                        self.pending_injections.push_back((ticket, Instant::now()));
                        forwarded += 1;
                    } else {
                        self.ack(ticket, CommandOutcome::TemporarilyRejected);
                        self.status(
                            Severity::Warning,
                            &fcs::text::Text::from_str_truncated(
                                "failure injection: no plant connected",
                            ),
                        );
                    }
                }
                Request::Command { ticket, command } => self.command(ticket, command),
                Request::Setpoint { setpoint, .. } => self.setpoint(&setpoint),
                Request::Param { index, value } => self.param(index, value),
                Request::Mission(m) => self.mission(&m),
                Request::MissionCurrent(seq) => self.mission_current(seq),
            }
        }
        Ok(forwarded)
    }

    /// The plant answered the oldest forwarded failure injection.
    pub fn plant_ack(&mut self, outcome: CommandOutcome) {
        if let Some((ticket, _)) = self.pending_injections.pop_front() {
            self.ack(ticket, outcome);
        }
    }

    fn command(&mut self, ticket: Ticket, command: VehicleCommand) {
        let cmd = match command {
            VehicleCommand::Arm { .. } => Command::Arm,
            VehicleCommand::Disarm { force } => Command::Disarm { force },
            VehicleCommand::Takeoff { altitude_m } => Command::Takeoff {
                alt_above_home_m: altitude_m,
            },
            VehicleCommand::Land => Command::Land,
            VehicleCommand::ReturnToLaunch => Command::ReturnToLaunch,
            VehicleCommand::MissionStart { first } => Command::MissionStart { first },
            VehicleCommand::Reposition {
                pos_ne_m,
                alt_m,
                yaw_rad,
                speed_m_s,
                change_mode,
            } => Command::Reposition {
                pos_ne_m,
                alt_m,
                yaw_rad,
                speed_m_s,
                change_mode,
            },
            VehicleCommand::SetMode(m) => match FlightMode::from_px4(m.main, m.sub) {
                Some(mode) => Command::SetMode(mode),
                None => {
                    self.ack(ticket, CommandOutcome::Denied);
                    let text = fcs::text::Text::format(format_args!(
                        "mode {}/{} is not supported",
                        m.main, m.sub
                    ));
                    self.status(Severity::Warning, &text);
                    return;
                }
            },
            VehicleCommand::InjectFailure(_) => return, // handled in poll
        };
        let sim_alive = self.sim_link_alive();
        let (Some(fc), Some(state)) = (self.fc.as_mut(), self.last_state) else {
            self.ack(ticket, CommandOutcome::TemporarilyRejected);
            self.status(
                Severity::Warning,
                &fcs::text::Text::from_str_truncated("refused: no state from the plant yet"),
            );
            return;
        };
        match fc.command(cmd, self.last_t_s, &state, sim_alive, &self.params) {
            Ok(()) => self.ack(ticket, CommandOutcome::Accepted),
            Err(refusal) => {
                self.ack(ticket, refusal_outcome(&refusal));
                self.status(Severity::Warning, &refusal.text());
            }
        }
        self.drain_notices();
    }

    fn setpoint(&mut self, sp: &Setpoint) {
        let Some(fc) = self.fc.as_mut() else { return };
        let s = match *sp {
            Setpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad,
                ..
            } => modes::Setpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad: Some(yaw_rad),
            },
            Setpoint::Position {
                altitude_m,
                climb_rate_m_s,
                yaw_rad,
                yaw_rate_rad_s,
            } => modes::Setpoint::Altitude {
                alt_m: altitude_m,
                climb_rate_m_s,
                yaw_rad,
                yaw_rate_rad_s,
            },
            Setpoint::Horizontal {
                pos_ne_m,
                vel_m_s,
                body_frame,
            } => {
                // PX4 rotates heading-frame velocities by the measured yaw alone.
                let yaw = self.last_state.map_or(0.0, |s| s.xi1[2]);
                let (sn, cs) = yaw.sin_cos();
                let vel_ne_m_s = vel_m_s.map(|[f, r]| {
                    if body_frame {
                        [cs * f - sn * r, sn * f + cs * r]
                    } else {
                        [f, r]
                    }
                });
                modes::Setpoint::Horizontal {
                    pos_ne_m,
                    vel_ne_m_s,
                }
            }
        };
        match fc.setpoint(&s, self.last_t_s, &self.params) {
            Ok(_) => {
                let kind = setpoint_kind(&s);
                self.last_setpoint[kind] = Some((s, Instant::now(), self.last_t_s));
                // Attitude and horizontal setpoints both set φd, θd: the newer one rules, and
                // re-applying the older (keep_offboard_stream_alive) would switch the position
                // loop on and off every step (a MAVSDK switch from set_position_ned to
                // set_attitude rolled the vehicle over).
                match kind {
                    0 => self.last_setpoint[2] = None,
                    2 => self.last_setpoint[0] = None,
                    _ => {}
                }
            }
            Err(e) => self.status(
                Severity::Warning,
                &fcs::text::Text::format(format_args!("{e}")),
            ),
        }
        self.drain_notices();
    }

    /// The OFFBOARD stream is a ground station's liveness, and GCS liveness is measured on
    /// the wall clock (docs/interface.md): when the lockstep runs faster than real time, a tool
    /// streaming at 20 Hz wall sends only 20 / speed setpoints per autopilot second, and
    /// `fcs`'s `COM_OF_LOSS_T` (autopilot clock) would trip although the stream is alive.
    /// So while the last setpoint is younger than `COM_OF_LOSS_T` of wall time, it is
    /// re-applied every twentieth of `COM_OF_LOSS_T` of autopilot time, stamped with its wall
    /// age (docs/reliability.md; stamped "now", the fallback came up to 2 × `COM_OF_LOSS_T`
    /// after the last setpoint; stamped with its age it comes `COM_OF_LOSS_T` of wall time
    /// after it, within a twentieth, whatever the sim speed).
    ///
    /// A climb or yaw rate re-applied this way goes on as long as its setpoints would have
    /// kept coming: it is the same setpoint, at the same rate, stamped with its age.
    fn keep_offboard_stream_alive(&mut self, t_s: f64) {
        let Some(fc) = self.fc.as_mut() else { return };
        let loss_s = self.params.f64(Param::COM_OF_LOSS_T);
        // Oldest first: the newest setpoint is applied last, so its fields win where both
        // kinds set one (yaw), and the stream is stamped with the newest age.
        let mut order = [0, 1, 2];
        order.sort_unstable_by_key(|&i| self.last_setpoint[i].map(|(_, wall, _)| wall));
        for i in order {
            let slot = &mut self.last_setpoint[i];
            let Some((sp, wall, sim_t)) = *slot else {
                continue;
            };
            let wall_age_s = wall.elapsed().as_secs_f64();
            if fc.mode() == FlightMode::Offboard
                && t_s - sim_t >= 0.05 * loss_s
                && wall_age_s <= loss_s
                && fc.setpoint(&sp, t_s - wall_age_s, &self.params).is_ok()
            {
                *slot = Some((sp, wall, t_s));
            }
        }
    }

    /// A mission accepted by the GCS side (an upload, or `--mission`), or cleared: AUTO.MISSION
    /// flies it. Its plan is copied once here, off the step.
    fn mission(&mut self, m: &link::gcs::mission::Mission) {
        self.mission_requests_applied = self.mission_requests_applied.wrapping_add(1);
        let plan = (!m.plan.is_empty()).then(|| m.plan.clone());
        match self.fc.as_mut() {
            Some(fc) => fc.set_plan(plan, self.last_t_s, &self.params),
            None => self.pending_plan = Some(plan),
        }
        self.drain_notices();
    }

    /// With a mission given at start (`--mission`): AUTO.MISSION is selected, disarmed, once the
    /// mission and the first state are in, so arming flies it.
    pub fn select_mission_on_arm(&mut self) {
        self.mission_on_arm = true;
    }

    /// A ground station set the current mission item.
    fn mission_current(&mut self, seq: u16) {
        self.mission_requests_applied = self.mission_requests_applied.wrapping_add(1);
        let Some(fc) = self.fc.as_mut() else { return };
        if let Err(refusal) = fc.set_mission_current(seq, self.last_t_s, &self.params) {
            self.status(Severity::Warning, &refusal.text());
        }
        self.drain_notices();
    }

    fn param(&mut self, index: usize, value: f32) {
        if let Err(e) = self.params.set_index(index, value) {
            // The GCS side validated it against the same table: this cannot happen unless the
            // two copies diverged. Say so rather than fly with a silent mismatch.
            self.status(
                Severity::Error,
                &fcs::text::Text::format(format_args!("param not applied: {e}")),
            );
            return;
        }
        self.detector_params =
            DetectorParams::from_params(&self.params, self.vehicle.hover_force_n());
        if let Some(d) = self.dobc.as_mut() {
            d.set_law(self.params.law());
            let state = self.last_state.unwrap_or_default();
            if *d.gains() != self.params.gains() && !d.set_gains(self.params.gains(), &state) {
                self.status(
                    Severity::Error,
                    &fcs::text::Text::from_str_truncated("gains refused for this loop rate"),
                );
            }
        }
    }

    fn drain_notices(&mut self) {
        let Some(fc) = self.fc.as_mut() else { return };
        while let Some(n) = fc.pop_notice() {
            if self.statustexts.len() < STATUSTEXT_KEPT {
                self.statustexts.push((fcs_severity(n.severity), n.text));
            }
            if let Some(port) = &self.port {
                port.status_text(fcs_severity(n.severity), &n.text);
            }
        }
    }

    /// One control step at autopilot time `t_s` with the state `state` as received.
    pub fn step(&mut self, t_s: f64, state: &RigidState) -> ControlStep {
        if !self.sim_watch.heard_externally() {
            self.last_sample_at = Some(Instant::now()); // reliability: else sim_state_heard
        }
        let xi = paper_state(state);
        let (vehicle, start) = (self.vehicle, self.start);
        let mission_epoch_s = self.mission_epoch_s(t_s); // reliability: sim_watch.rs
        if self.fc.is_none() && start == Start::Mission {
            self.yaw_offset_rad = yaw_offset(xi.xi1[2], self.initial_yaw_rad); // armed now
        }
        self.keep_offboard_stream_alive(t_s);
        let three_rotors = self.recovery.as_ref().is_some_and(RecoverySwitch::switched);
        let hold_loop = self.hold_loop;
        let fc = self.fc.get_or_insert_with(|| {
            let mut fc = match start {
                Start::Mission => FlightControl::new_mission_armed(&vehicle, &xi, mission_epoch_s),
                Start::Ground => FlightControl::new(&vehicle, &xi),
            };
            if let Some(pl) = hold_loop {
                fc.set_position_loop(pl);
            }
            fc
        });
        if let Some(plan) = self.pending_plan.take() {
            fc.set_plan(plan, t_s, &self.params);
        }
        // Outside AUTO.MISSION the trajectory's start is passed too: it tells `fcs` a
        // mission is available (AUTO.MISSION can be selected and is blended in from there).
        // A scenario flying positions: in AUTO.MISSION the position loop sets φd, θd from the
        // NED state received (its filter advances only while it flies).
        // An uploaded mission is flown by `fcs` itself: the scenario's trajectory is not.
        let mission_time_s = fc.mission_time_s(t_s).filter(|_| !fc.has_plan());
        let entering = mission_time_s.is_some() && !self.in_mission;
        self.in_mission = mission_time_s.is_some();
        let (mission_reference, position) = match (&mut self.position_front, mission_time_s) {
            (Some((front, at_rest)), Some(tm)) => {
                if entering {
                    // A new mission: waypoints from the first, filter at rest (once per entry).
                    front.clone_from(at_rest);
                }
                let (p, v) = (state.position_ned_m, state.velocity_ned_m_s);
                let (r, sample) = front.reference(tm, [p.x, p.y, p.z], [v.x, v.y, v.z]);
                (Some(r), Some(sample))
            }
            _ => (
                Some(self.trajectory.eval(mission_time_s.unwrap_or(0.0))),
                None,
            ),
        };
        let mission_reference = mission_reference.map(|mut r| {
            r.pos[2] += self.yaw_offset_rad;
            r
        });
        let gcs_silence_s = self
            .port
            .as_ref()
            .and_then(ControlPort::gcs_silence)
            .map(|d| d.as_secs_f64());
        let inputs = Inputs {
            time_s: t_s,
            state: xi,
            force_cmd_n: self.last_status.force_n,
            sim_link_alive: true,
            gcs_silence_s,
            mission_reference,
            horizontal: Some(fcs::position::HorizontalState {
                pos_ne_m: [state.position_ned_m.x, state.position_ned_m.y],
                vel_ne_m_s: [state.velocity_ned_m_s.x, state.velocity_ned_m_s.y],
            }),
        };
        fc.set_three_rotors(three_rotors);
        let out = fc.step(&inputs, &self.params);
        if self.mission_on_arm && fc.has_plan() && !out.armed {
            let cmd = Command::SetMode(FlightMode::Mission);
            if fc.command(cmd, t_s, &xi, true, &self.params).is_ok() {
                self.mission_on_arm = false;
            }
        }
        if out.just_armed {
            self.yaw_offset_rad = yaw_offset(xi.xi1[2], self.initial_yaw_rad);
        }
        if xi.is_finite() {
            self.last_state = Some(xi);
        }
        self.last_t_s = t_s;
        let (model, dt_s, gains, law) = (
            self.model,
            self.dt_s,
            self.params.gains(),
            self.params.law(),
        );
        let dobc = self
            .dobc
            .get_or_insert_with(|| Dobc::new(model, gains, law, dt_s, &out.control_state));
        if out.just_armed {
            dobc.reset_observer(&out.control_state);
            self.detector.reset();
            if let Some(r) = self.recovery.as_mut() {
                r.reset();
            }
        }
        let mut status = if out.armed {
            dobc.step(&out.control_state, &out.reference)
        } else {
            StepStatus {
                force_n: Vec4::zeros(),
                force_demand_n: Vec4::zeros(),
                ..StepStatus::default()
            }
        };
        let switched = self.recovery.as_ref().is_some_and(RecoverySwitch::switched);
        if out.armed && !switched {
            // Once the recovery flies, the law's observer is fed forces the rotors are no
            // longer asked for: its estimate is not watched any more (as in `sil batch`).
            let events =
                self.detector
                    .update(t_s, &status.df_hat, &status.force_n, &self.detector_params);
            for e in events.iter() {
                let n = e.notice();
                self.status(fcs_severity(n.severity), &n.text);
            }
            if let Some(n) = self.detector.take_common_mode() {
                eprintln!("autopilot: t = {:.3} s: {}", n.time_s, n.text.as_str());
                self.status(fcs_severity(n.severity), &n.text);
            }
        } else if out.just_disarmed {
            self.detector.reset();
        }
        if out.armed {
            self.recovery_step(t_s, state, &out, position.as_ref(), &mut status);
        }
        if let (Some(seq), Some(port)) = (out.mission.reached, self.port.as_ref()) {
            port.mission_item_reached(seq);
        }
        self.last_status = status;
        self.last_mode = out.mode;
        self.last_armed = out.armed;
        self.drain_notices();
        self.publish(t_s, state, &xi, &out, &status);
        let force_max_n = self.vehicle.force_max_n;
        let controls = std::array::from_fn(|i| {
            if out.armed {
                self.output.to_control(status.force_n[i], force_max_n)
            } else {
                0.0
            }
        });
        ControlStep {
            t_s,
            state: out.control_state,
            reference: out.reference,
            status,
            controls,
            armed: out.armed,
            position: position
                .filter(|_| out.mode == FlightMode::Mission && out.armed)
                .or_else(|| {
                    // An uploaded mission or a position-holding mode: `fcs`'s own loop.
                    let reference = out.horizontal.filter(|_| out.armed)?;
                    let plan = out.mode == FlightMode::Mission && out.mission.total > 0;
                    Some(scenario::PositionSample {
                        t_s,
                        pos_ne_m: [state.position_ned_m.x, state.position_ned_m.y],
                        vel_ne_m_s: [state.velocity_ned_m_s.x, state.velocity_ned_m_s.y],
                        reference,
                        target: plan.then_some(usize::from(out.mission.current)),
                        reached: out.mission.reached.map(usize::from),
                        complete: plan
                            && out.mission.progress == fcs::modes::MissionProgress::Complete,
                        cross_track_m: None,
                        tilt_limited: false,
                    })
                }),
        }
    }

    /// The recovery switch after the law's step: once it has taken over, its forces replace
    /// the law's in `status` (what the rotors are asked for, logged and sent). The position it
    /// holds is the position loop's target while AUTO.MISSION flies one, else where the vehicle
    /// was at the switch; the altitude is the reference's.
    fn recovery_step(
        &mut self,
        t_s: f64,
        state: &RigidState,
        out: &modes::Outputs,
        position: Option<&scenario::PositionSample>,
        status: &mut StepStatus,
    ) {
        let Some(r) = self.recovery.as_mut() else {
            return;
        };
        if let Some(p) = position.filter(|_| out.mode == FlightMode::Mission) {
            r.set_target_ne(p.reference.pos_ne_m);
        } else if let Some(h) = out
            .horizontal
            .filter(|_| out.mode == FlightMode::Mission && out.mission.total > 0)
        {
            // An uploaded mission: hold the point its leg has reached.
            r.set_target_ne(h.pos_ne_m);
        }
        let was = r.switched();
        let Some(o) = r.step(t_s, status, &self.detector, out.reference.pos[3], state) else {
            return;
        };
        status.force_n = o.force_n;
        status.saturated = o.saturated;
        if !was && let Some(m) = r.status().lost_motor {
            let text = fcs::text::Text::format(format_args!(
                "motor {}: lost, yaw given up, holding position",
                m + 1
            ));
            self.status(Severity::Critical, &text);
        }
    }

    fn publish(
        &mut self,
        t_s: f64,
        rigid: &RigidState,
        xi: &State,
        out: &modes::Outputs,
        status: &StepStatus,
    ) {
        let t_us = time_usec(t_s);
        let sensors_ok = self.sim_link_alive(); // reliability: stale state is unhealthy
        let flagged = self.motor_flagged();
        let recovery = match &self.recovery {
            None => link::gcs::RecoveryState::Unavailable,
            Some(r) => match r.status().lost_motor {
                None => link::gcs::RecoveryState::Watching,
                Some(m) => link::gcs::RecoveryState::ThreeRotors { lost_motor: m },
            },
        };
        let Some(port) = self.port.as_mut() else {
            return;
        };
        if !port.snapshot_due(t_us) {
            return;
        }
        let prearm_ok = self
            .fc
            .as_ref()
            .is_some_and(|fc| fc.prearm_check(&self.params, xi, true).is_ok());
        let system_state = if !out.armed {
            SystemState::Standby
        } else if out.failsafe.is_some() || flagged.iter().any(|f| *f) {
            SystemState::Critical
        } else {
            SystemState::Active
        };
        let q = rigid.attitude;
        let r = &out.reference;
        port.publish(Snapshot {
            time_us: t_us,
            armed: out.armed,
            mode: px4(out.mode),
            system_state,
            landed: landed(out.landed),
            prearm_ok,
            sensors_ok,
            attitude_q_wxyz: [q.w, q.i, q.j, q.k],
            euler_rad: [xi.xi1[0], xi.xi1[1], xi.xi1[2]],
            rates_frd_rad_s: [
                rigid.rates_frd_rad_s.x,
                rigid.rates_frd_rad_s.y,
                rigid.rates_frd_rad_s.z,
            ],
            position_ned_m: [
                rigid.position_ned_m.x,
                rigid.position_ned_m.y,
                rigid.position_ned_m.z,
            ],
            velocity_ned_m_s: [
                rigid.velocity_ned_m_s.x,
                rigid.velocity_ned_m_s.y,
                rigid.velocity_ned_m_s.z,
            ],
            target_euler_rad: [r.pos[0], r.pos[1], r.pos[2]],
            target_euler_rate_rad_s: [r.vel[0], r.vel[1], r.vel[2]],
            target_altitude_m: r.pos[3],
            target_climb_rate_m_s: r.vel[3],
            target_horizontal: out.horizontal,
            force_cmd_n: [
                status.force_n[0],
                status.force_n[1],
                status.force_n[2],
                status.force_n[3],
            ],
            force_max_n: self.vehicle.force_max_n,
            df_hat_n: [
                status.df_hat[0],
                status.df_hat[1],
                status.df_hat[2],
                status.df_hat[3],
            ],
            motor_fault: flagged,
            recovery,
            mission: out.mission,
            mission_requests_applied: self.mission_requests_applied,
            sim_rx_dropped: self.sim_watch.counts.0,
            sim_rx_refused: self.sim_watch.counts.1,
        });
    }
}

/// The mission yaw offset for a vehicle armed at heading `armed_rad` when the scenario starts at
/// `initial_rad`: their difference wrapped to (−π, π] (0 exactly when they agree, so a plant
/// that starts where the scenario says flies the scenario's yaw reference unchanged).
fn yaw_offset(armed_rad: f64, initial_rad: f64) -> f64 {
    let d = armed_rad - initial_rad;
    if !d.is_finite() {
        return 0.0;
    }
    let w = d - std::f64::consts::TAU * (d / std::f64::consts::TAU).round();
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

/// The recovery switch of a scenario with a `[recovery]` section (rigid body only: validated
/// by `scenario`), assuming the plant's rotational damping, as `sil batch` builds it.
fn recovery_switch(scenario: &Scenario) -> Option<RecoverySwitch> {
    let switch = match (scenario.recovery, &scenario.plant) {
        (Some(gains), scenario::PlantKind::RigidBody(o)) => RecoverySwitch::new(
            scenario.vehicle,
            dobc::recovery::YawDrag {
                linear_n_m_s_rad: o.angular_damping_n_m_s_rad.into(),
                quadratic_n_m_s2_rad2: o.angular_drag_n_m_s2_rad2.into(),
            },
            gains,
        ),
        _ => return None,
    };
    // The same landing as `sil batch` (its timeline's land command, its failsafe delay).
    Some(match scenario.recovery_landing {
        Some(l) => switch.with_landing(l.gains, l.at_s, l.after_switch_s),
        None => switch,
    })
}
