//! # ftquad-scenario — TOML scenario files, validated
//!
//! A scenario says which vehicle flies (Table I of the paper or a custom one), which plant
//! simulates it (the paper's model (1)/(7) or the 6-DoF rigid body), the controller gains
//! (K1, K2 of eqs. 25–26, A of eq. 11) and loop rate, the initial state, the C² reference
//! ξ1d(t), the faults ΔF(t), the sensor noise, how forces map to actuator controls, and the
//! pass criteria a run is judged by. `docs/scenarios.md` documents every key.
//!
//! Loading is in two stages: serde structs mirror the TOML exactly (`raw`, unknown keys
//! refused), then `validate` checks every value (types, ranges, finiteness, physics) and
//! builds the typed [`Scenario`]. A refused file gives a [`ScenarioError`] naming the file,
//! the key (dotted path such as `fault[2].ramp_s`) and the reason.
//!
//! [`mission_file`] reads the other files users bring: a QGroundControl `.plan` or a
//! `QGC WPL 110` waypoint list, into checked `fcs::mission` items.
//!
//! Pure: the only I/O is [`Scenario::load`] reading the file. [`Trajectory::eval`] does not
//! allocate.

mod error;
pub mod mission_file;
mod onboard;
mod overrides;
mod params;
mod position_front;
mod raw;
mod trajectory;
mod validate;

pub use error::{Location, Problem, ScenarioError};
pub use onboard::OnboardEstimator;
pub use overrides::{OverrideError, get_key, set_key};
pub use params::initial_params;
pub use position_front::{PositionFrontEnd, PositionSample};
pub use trajectory::{
    Harmonic, HorizontalTrajectory, Jet4, SmoothStep, Term, Trajectory, sum_jet4,
};

use dobc::{Gains, Law, Model, State, Vehicle};
use plant::sensors::SensorNoise;
use plant::{FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};

/// A scenario table as TOML text that parses back to the same table, every float to the bit
/// (the text `sil sweep --emit` writes and [`Scenario::from_table`] validates).
pub fn to_toml_text(table: &toml::Table) -> Result<String, String> {
    toml::to_string(table).map_err(|e| e.to_string())
}

/// The origin string of [`Scenario::paper`].
pub const EMBEDDED_PAPER_ORIGIN: &str = "<embedded paper scenario>";

/// The text of `scenarios/paper.toml`, embedded at build time.
pub const PAPER_TOML: &str = include_str!("../../../scenarios/paper.toml");

/// Largest |φd| or |θd| a reference may reach, 60° (Assumption 2 needs |φ|, |θ| < π/2
/// strictly; docs/math.md, correction 3, asks to refuse references beyond the envelope). The bound
/// checked is [`Trajectory::abs_bound`]; the initial φ, θ are held to the same limit.
pub const MAX_TILT_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// Loop rates accepted by `controller.rate_hz` [Hz].
pub const RATE_HZ_RANGE: (f64, f64) = (10.0, 10_000.0);

/// Largest `gain · dt` accepted for every entry of K1, K2 and A: the controller's own bound
/// ([`dobc::MAX_GAIN_DT`], why it is 0.5 is said there), checked here to name the key.
pub use dobc::MAX_GAIN_DT;

/// Every valid `criteria.metric`: dotted paths into one RUN object of `metrics.json`
/// (the `sil` report), arrays expanded as `.0` … `.3` (motors 1..4). Wall-clock figures
/// (`perf.*`) are deliberately not criteria: they are not deterministic.
pub const METRIC_PATHS: &[&str] = &[
    "tracking.pre_fault.phi_deg.rms",
    "tracking.pre_fault.phi_deg.max_abs",
    "tracking.pre_fault.theta_deg.rms",
    "tracking.pre_fault.theta_deg.max_abs",
    "tracking.pre_fault.psi_deg.rms",
    "tracking.pre_fault.psi_deg.max_abs",
    "tracking.pre_fault.h_m.rms",
    "tracking.pre_fault.h_m.max_abs",
    "tracking.post_fault.phi_deg.rms",
    "tracking.post_fault.phi_deg.max_abs",
    "tracking.post_fault.theta_deg.rms",
    "tracking.post_fault.theta_deg.max_abs",
    "tracking.post_fault.psi_deg.rms",
    "tracking.post_fault.psi_deg.max_abs",
    "tracking.post_fault.h_m.rms",
    "tracking.post_fault.h_m.max_abs",
    "tracking.final_2s_mean.phi_deg",
    "tracking.final_2s_mean.theta_deg",
    "tracking.final_2s_mean.psi_deg",
    "tracking.final_2s_mean.h_m",
    "fault_estimate.post_fault.rms_n.0",
    "fault_estimate.post_fault.rms_n.1",
    "fault_estimate.post_fault.rms_n.2",
    "fault_estimate.post_fault.rms_n.3",
    "fault_estimate.post_fault.max_abs_n.0",
    "fault_estimate.post_fault.max_abs_n.1",
    "fault_estimate.post_fault.max_abs_n.2",
    "fault_estimate.post_fault.max_abs_n.3",
    "force_n.min.0",
    "force_n.min.1",
    "force_n.min.2",
    "force_n.min.3",
    "force_n.max.0",
    "force_n.max.1",
    "force_n.max.2",
    "force_n.max.3",
    "saturated_steps",
    "position.pre_fault.horizontal_error_m.rms",
    "position.pre_fault.horizontal_error_m.max_abs",
    "position.post_fault.horizontal_error_m.rms",
    "position.post_fault.horizontal_error_m.max_abs",
    "position.tilt_limited_steps",
    "position.mission.waypoints_total",
    "position.mission.waypoints_reached",
    "position.mission.complete",
    "position.mission.complete_s",
    "position.mission.cross_track_m.rms",
    "position.mission.cross_track_m.max_abs",
    "position.mission.post_fault_cross_track_m.rms",
    "position.mission.post_fault_cross_track_m.max_abs",
    "recovery.hold_h_max_abs_m",
    "recovery.airborne_after_loss_s",
    "recovery.landed",
    "recovery.touchdown_speed_m_s",
    "recovery.landing_error_m",
    "recovery.touchdown_s",
];

/// How the vehicle is flown horizontally.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Horizontal {
    /// φd, θd are `reference.phi_rad`, `reference.theta_rad` (the paper's way): the vehicle
    /// goes wherever its tilt takes it.
    #[default]
    Attitude,
    /// The position loop follows `reference.x_m`, `reference.y_m` (NED north, east).
    Position(HorizontalTrajectory),
    /// The position loop flies `[[waypoint]]`s, one straight leg each, from the start point.
    Waypoints(Vec<fcs::waypoints::Waypoint>),
}

impl Horizontal {
    /// True when the position loop sets φd, θd.
    pub fn uses_position_loop(&self) -> bool {
        !matches!(self, Horizontal::Attitude)
    }
}

/// The outer position loop's settings (`[position]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionControl {
    /// Gains and limits, with g from the vehicle.
    pub config: fcs::position::PositionConfig,
    /// Acceleration limit of the waypoint legs' speed profile [m/s²]
    /// (`position.leg_accel_max_m_s2`).
    pub leg_accel_max_m_s2: f64,
}

/// Default `position.leg_accel_max_m_s2` [m/s²].
pub const DEFAULT_LEG_ACCEL_MAX_M_S2: f64 = 2.0;

/// Which plant simulates the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
// The rigid-body options (with their fixed array of gusts) are a few hundred bytes, copied once
// per run: boxing them would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum PlantKind {
    /// The paper's small-angle model, eq. (1)/(7), exactly ([`plant::PaperPlant`]).
    Paper,
    /// The 6-DoF rigid body ([`plant::RigidBody`]) with these options.
    RigidBody(RigidBodyOptions),
}

/// How a rotor force maps to the normalised actuator control (`HIL_ACTUATOR_CONTROLS`,
/// `SERVO_OUTPUT_RAW`) the autopilot sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputMapping {
    /// `control = F / F_max`.
    #[default]
    NormalizedForce,
    /// `control = ω / ω_max = sqrt(F / F_max)`, since rotor thrust is F = c ω².
    NormalizedRotorSpeed,
}

impl OutputMapping {
    /// The control in [0, 1] for rotor force `force_n` [N] with limit `force_max_n` [N]
    /// (> 0). Forces outside [0, F_max] are clamped; a non-finite force maps to 0 (no thrust).
    pub fn to_control(&self, force_n: f64, force_max_n: f64) -> f64 {
        let x = force_n / force_max_n;
        if !x.is_finite() {
            return 0.0;
        }
        let x = x.clamp(0.0, 1.0);
        match self {
            OutputMapping::NormalizedForce => x,
            OutputMapping::NormalizedRotorSpeed => x.sqrt(),
        }
    }

    /// The rotor force [N] for control `control` (clamped to [0, 1]; non-finite → 0): the
    /// inverse of [`OutputMapping::to_control`] on [0, F_max].
    pub fn to_force(&self, control: f64, force_max_n: f64) -> f64 {
        if !control.is_finite() {
            return 0.0;
        }
        let u = control.clamp(0.0, 1.0);
        match self {
            OutputMapping::NormalizedForce => u * force_max_n,
            OutputMapping::NormalizedRotorSpeed => u * u * force_max_n,
        }
    }

    /// The name used in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            OutputMapping::NormalizedForce => "normalized_force",
            OutputMapping::NormalizedRotorSpeed => "normalized_rotor_speed",
        }
    }
}

/// Where the autopilot takes the body rates p, q, r from (`sim.rates`). The attitude, altitude
/// and velocities always come from the state message; `sil batch` flies the true state either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RateSource {
    /// The state message's rates (`ODOMETRY` or `HIL_STATE_QUATERNION`).
    #[default]
    State,
    /// `HIL_SENSOR`'s gyro (FRD, what PX4 flies on), from the sensor sample with the same
    /// `time_usec` as the state.
    Gyro,
}

impl RateSource {
    /// The name used in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            RateSource::State => "state",
            RateSource::Gyro => "gyro",
        }
    }
}

/// A pass criterion on one metric of one controller's run.
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    /// Which run it applies to.
    pub controller: Law,
    /// Dotted path into a RUN object of `metrics.json`, one of [`METRIC_PATHS`].
    pub metric: String,
    /// The metric must be ≥ this.
    pub min: Option<f64>,
    /// The metric must be ≤ this.
    pub max: Option<f64>,
}

impl Criterion {
    /// True when `value` satisfies both bounds (a NaN value never passes).
    pub fn passes(&self, value: f64) -> bool {
        !value.is_nan()
            && self.min.is_none_or(|m| value >= m)
            && self.max.is_none_or(|m| value <= m)
    }
}

/// A validated scenario. Build it with [`Scenario::load`], [`Scenario::from_toml_str`] or
/// [`Scenario::paper`]; every field has been checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short name (`name`).
    pub name: String,
    /// Free text (`description`).
    pub description: String,
    /// The file it was loaded from, or [`EMBEDDED_PAPER_ORIGIN`].
    pub origin: String,
    /// The vehicle (`[vehicle]`).
    pub vehicle: Vehicle,
    /// The model built from it (B, B⁻¹ of eq. 6).
    pub model: Model,
    /// The model of the vehicle the plant simulates: [`Scenario::model`] with the
    /// `[plant.vehicle]` overrides (plant/controller mismatch); equal to `model` without them.
    pub plant_model: Model,
    /// The plant (`[plant]`).
    pub plant: PlantKind,
    /// K1, K2, A (`[controller]`).
    pub gains: Gains,
    /// Control loop rate [Hz] (`controller.rate_hz`).
    pub rate_hz: f64,
    /// Loop period, `1 / rate_hz` [s].
    pub dt_s: f64,
    /// Horizon [s] (`sim.duration_s`).
    pub duration_s: f64,
    /// Number of steps, `round(duration_s · rate_hz)`; logged samples are `t_k = k dt` for
    /// `k = 0 ..= steps`.
    pub steps: u64,
    /// ξ(0) (`[initial]`).
    pub initial: State,
    /// ξ1d(t) (`[reference.*]`).
    pub reference: Trajectory,
    /// How φd, θd are made: attitude references, or the position loop on `reference.x_m` /
    /// `reference.y_m` or `[[waypoint]]`s.
    pub horizontal: Horizontal,
    /// The position loop's settings (`[position]`; defaults when absent).
    pub position: PositionControl,
    /// ΔF(t) (`[[fault]]`), motors 0-based inside.
    pub faults: FaultSchedule,
    /// Sensor and state-estimate noise (`[noise]`).
    pub noise: SensorNoise,
    /// Seed of the noise generator (`noise.seed`; 0 when there is no `[noise]`).
    pub seed: u64,
    /// Force → actuator control mapping (`output`).
    pub output: OutputMapping,
    /// Where the autopilot takes body rates from (`sim.rates`).
    pub rates: RateSource,
    /// Pass criteria (`[[criteria]]`).
    pub criteria: Vec<Criterion>,
    /// Complete-loss recovery (`[recovery]`): when the fault detector isolates a rotor that has
    /// lost (nearly) all its thrust, fly the relaxed hover on the other three. `None`: never.
    pub recovery: Option<dobc::recovery::RecoveryGains>,
    /// Where the controller's state comes from (`sim.state`): the plant's state message, or
    /// the onboard estimator on `HIL_SENSOR` + `HIL_GPS`.
    pub state_source: StateSource,
    /// The estimator's tuning (`[estimator]`; defaults when absent).
    pub estimator: estimator::Config,
    /// The GPS noise model (`noise.gps`; exact without `[noise]`).
    pub gps_noise: plant::sensors::GpsNoise,
    /// The recovery's landing (`[recovery]` `land_at_s`, `land_after_s`, descent keys);
    /// `Some` whenever `recovery` is.
    pub recovery_landing: Option<RecoveryLanding>,
}

/// Where the controller's state comes from (`sim.state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StateSource {
    /// The plant's full-state message (`ODOMETRY` / `HIL_STATE_QUATERNION`; in process, the
    /// truth through the scenario's state noise).
    #[default]
    Odometry,
    /// The onboard estimator (`estimator` crate) on `HIL_SENSOR` and `HIL_GPS`.
    Estimator,
}

impl StateSource {
    /// The scenario-file name.
    pub fn name(self) -> &'static str {
        match self {
            StateSource::Odometry => "odometry",
            StateSource::Estimator => "estimator",
        }
    }
}

/// When and how the recovery lands (`[recovery]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryLanding {
    /// The descent profile.
    pub gains: dobc::recovery::LandingGains,
    /// The land command of the scenario's timeline (`land_at_s`) [s]; it takes effect once
    /// the recovery has switched.
    pub at_s: Option<f64>,
    /// Failsafe: land this long after the switch without a command (`land_after_s`) [s].
    pub after_switch_s: Option<f64>,
}

impl Scenario {
    /// Parses and validates scenario TOML. `origin` names the source in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        validate::parse(text, origin)
    }

    /// Validates a scenario held as a TOML table (a file's parsed text with keys changed by
    /// [`set_key`], say). The table is written out as TOML and parsed like a file, so the
    /// result and its errors are those of [`Scenario::from_toml_str`] on [`to_toml_text`]'s
    /// text (line numbers refer to that text).
    pub fn from_table(table: &toml::Table, origin: &str) -> Result<Scenario, ScenarioError> {
        let text = to_toml_text(table).map_err(|reason| ScenarioError::Syntax {
            origin: origin.to_owned(),
            reason,
            location: None,
        })?;
        Self::from_toml_str(&text, origin)
    }

    /// Reads and validates the scenario file at `path`.
    pub fn load(path: &std::path::Path) -> Result<Scenario, ScenarioError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            origin: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// The paper scenario (`docs/paper-scenario.md`), from the embedded
    /// `scenarios/paper.toml`.
    pub fn paper() -> Scenario {
        match Self::from_toml_str(PAPER_TOML, EMBEDDED_PAPER_ORIGIN) {
            Ok(s) => s,
            // Tested: `paper_scenario` loads this text; it cannot fail at run time.
            Err(e) => panic!("embedded scenarios/paper.toml is invalid: {e}"),
        }
    }

    /// A fresh plant at the initial state with the scenario's faults: [`PaperPlant`] at ξ(0),
    /// or [`RigidBody`] at `rigid_state(ξ(0))` (at the NED origin horizontally, at rest
    /// horizontally).
    pub fn build_plant(&self) -> Box<dyn Plant + Send> {
        match self.plant {
            PlantKind::Paper => Box::new(PaperPlant::new(
                self.plant_model,
                self.initial,
                self.faults.clone(),
            )),
            PlantKind::RigidBody(options) => {
                let initial = dobc::kinematics::rigid_state(&self.initial, [0.0, 0.0], [0.0, 0.0]);
                // The vehicle, options and state were validated on load, so `new` cannot panic.
                Box::new(RigidBody::new(
                    *self.plant_model.vehicle(),
                    initial,
                    self.faults.clone(),
                    options,
                ))
            }
        }
    }

    /// The horizontal start point of the rigid body (north, east) [m]: the NED origin.
    pub fn start_ne_m(&self) -> [f64; 2] {
        [0.0, 0.0]
    }

    /// The first fault onset [s]: the end of the `pre_fault` window of a report. `None`
    /// without faults.
    pub fn fault_onset_s(&self) -> Option<f64> {
        self.faults.first_onset_s()
    }

    /// Time of sample `k`, `k dt` [s].
    pub fn time_of_step(&self, k: u64) -> f64 {
        k as f64 * self.dt_s
    }
}
