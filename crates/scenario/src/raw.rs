//! Stage 1: serde structs that mirror the TOML exactly (`deny_unknown_fields` everywhere).
//! Nothing here is validated beyond TOML types; [`crate::validate`] turns this into a
//! [`crate::Scenario`]. A field is `Option` when it has a default or is only required in some
//! contexts; the defaults live in `validate.rs` and `docs/scenarios.md`, nowhere else.

use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    pub name: String,
    pub description: Option<String>,
    pub output: Option<RawOutput>,
    pub vehicle: Option<RawVehicle>,
    pub plant: Option<RawPlant>,
    pub controller: Option<RawController>,
    pub sim: Option<RawSim>,
    pub initial: Option<RawInitial>,
    pub reference: Option<RawReference>,
    pub waypoint: Option<Vec<RawWaypoint>>,
    pub position: Option<RawPosition>,
    pub fault: Option<Vec<RawFault>>,
    pub noise: Option<RawNoise>,
    pub criteria: Option<Vec<RawCriterion>>,
    pub recovery: Option<RawRecovery>,
    pub estimator: Option<RawEstimator>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawOutput {
    NormalizedForce,
    NormalizedRotorSpeed,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawPreset {
    Paper,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawFrame {
    Plus,
    X,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawSpin {
    Cw,
    Ccw,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawVehicle {
    pub preset: Option<RawPreset>,
    pub mass_kg: Option<f64>,
    pub arm_m: Option<f64>,
    pub inertia_kg_m2: Option<[f64; 3]>,
    pub drag_coeff_n_m_s2: Option<f64>,
    pub thrust_coeff_n_s2: Option<f64>,
    pub gravity_m_s2: Option<f64>,
    pub force_max_n: Option<f64>,
    pub rotor_speed_max_rad_s: Option<f64>,
    pub frame: Option<RawFrame>,
    pub rotor: Option<Vec<RawRotor>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRotor {
    pub x_m: f64,
    pub y_m: f64,
    pub spin: RawSpin,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawPlantModel {
    Paper,
    RigidBody,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlant {
    pub model: RawPlantModel,
    pub motor_time_constant_s: Option<f64>,
    pub ground_contact: Option<bool>,
    pub wind_ned_m_s: Option<[f64; 3]>,
    pub linear_drag_n_s_m: Option<f64>,
    pub quadratic_drag_n_s2_m2: Option<f64>,
    pub centre_of_pressure_frd_m: Option<[f64; 3]>,
    pub angular_damping_n_m_s_rad: Option<[f64; 3]>,
    pub angular_drag_n_m_s2_rad2: Option<[f64; 3]>,
    pub turbulence: Option<RawTurbulence>,
    pub gust: Option<Vec<RawGust>>,
    pub vehicle: Option<RawPlantVehicle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTurbulence {
    pub seed: u64,
    pub std_ned_m_s: [f64; 3],
    pub length_ned_m: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGust {
    pub start_s: f64,
    pub duration_s: f64,
    pub peak_ned_m_s: [f64; 3],
}

/// `[plant.vehicle]`: the simulated vehicle where it differs from `[vehicle]` (model mismatch).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlantVehicle {
    pub mass_kg: Option<f64>,
    pub inertia_kg_m2: Option<[f64; 3]>,
    pub drag_coeff_n_m_s2: Option<f64>,
    pub thrust_coeff_n_s2: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawController {
    pub k1: Vec<f64>,
    pub k2: Vec<f64>,
    pub a: Vec<f64>,
    pub rate_hz: f64,
    pub allocation: Option<RawAllocation>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawAllocation {
    Prioritized,
    Clip,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSim {
    pub duration_s: f64,
    pub rates: Option<RawRates>,
    pub state: Option<RawStateSource>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawRates {
    State,
    Gyro,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawStateSource {
    Odometry,
    Estimator,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawGpsNoise {
    Exact,
    Px4Sih,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEstimator {
    pub rate_cutoff_hz: Option<f64>,
    pub heading_gain_1_s: Option<f64>,
    pub tilt_omega_rad_s: Option<f64>,
    pub tilt_damping: Option<f64>,
    pub gyro_bias_gain_1_s: Option<f64>,
    pub vertical_omega_rad_s: Option<f64>,
    pub gps_position_gain_1_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawInitial {
    pub phi_rad: Option<f64>,
    pub theta_rad: Option<f64>,
    pub psi_rad: Option<f64>,
    pub h_m: Option<f64>,
    pub phi_rate_rad_s: Option<f64>,
    pub theta_rate_rad_s: Option<f64>,
    pub psi_rate_rad_s: Option<f64>,
    pub h_rate_m_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawReference {
    pub phi_rad: Option<RawAxis>,
    pub theta_rad: Option<RawAxis>,
    pub psi_rad: RawAxis,
    pub h_m: RawAxis,
    pub x_m: Option<RawAxis>,
    pub y_m: Option<RawAxis>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawWaypoint {
    pub north_m: f64,
    pub east_m: f64,
    pub acceptance_radius_m: f64,
    pub hold_s: Option<f64>,
    pub speed_m_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPosition {
    pub k_pos_1_s: Option<f64>,
    pub k_vel_1_s: Option<f64>,
    pub filter_omega_rad_s: Option<f64>,
    pub vel_correction_max_m_s: Option<f64>,
    pub accel_feedback_max_m_s2: Option<f64>,
    pub tilt_max_rad: Option<f64>,
    pub leg_accel_max_m_s2: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawAxis {
    pub terms: Vec<RawTerm>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTerm {
    pub amp: f64,
    pub sin: Option<RawHarmonic>,
    pub cos: Option<RawHarmonic>,
    pub smoothstep: Option<RawSmoothStep>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawHarmonic {
    pub omega_rad_s: f64,
    pub start_s: Option<f64>,
    pub phase_rad: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSmoothStep {
    pub start_s: f64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawFaultKind {
    Offset,
    Partial,
    Total,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFault {
    pub motor: i64,
    pub kind: RawFaultKind,
    pub start_s: f64,
    pub ramp_s: f64,
    pub end_s: Option<f64>,
    pub bias_n: Option<f64>,
    pub amp_n: Option<f64>,
    pub omega_rad_s: Option<f64>,
    pub phase_rad: Option<f64>,
    pub fraction: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawNoise {
    pub seed: u64,
    pub gyro_std_rad_s: Option<f64>,
    pub accel_std_m_s2: Option<f64>,
    pub baro_std_m: Option<f64>,
    pub mag_std_gauss: Option<f64>,
    pub attitude_std_rad: Option<f64>,
    pub rate_std_rad_s: Option<f64>,
    pub altitude_std_m: Option<f64>,
    pub climb_rate_std_m_s: Option<f64>,
    pub gps: Option<RawGpsNoise>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawLaw {
    Dobc,
    Backstepping,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCriterion {
    pub controller: RawLaw,
    pub metric: String,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawRecoveryMethod {
    RelaxedHover,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRecovery {
    pub method: RawRecoveryMethod,
    pub opposite_share: Option<f64>,
    pub position_omega_rad_s: Option<f64>,
    pub altitude_omega_rad_s: Option<f64>,
    pub axis_rate_1_s: Option<f64>,
    pub rate_bandwidth_1_s: Option<f64>,
    pub tilt_max_rad: Option<f64>,
    pub land_at_s: Option<f64>,
    pub land_after_s: Option<f64>,
    pub descent_rate_m_s: Option<f64>,
    pub flare_alt_m: Option<f64>,
    pub touchdown_rate_m_s: Option<f64>,
}
