//! # ftquad-estimator — the state the autopilot flies on, from its sensors
//!
//! A complementary filter (no Kalman covariance) that turns what a PX4-protocol simulator sends
//! — `HIL_SENSOR` (gyro, accelerometer, magnetometer, barometer) at the control rate and
//! `HIL_GPS` (NED position and velocity) at a few hertz — into the full rigid-body state the
//! control law needs: attitude, body rates, NED position and velocity.
//!
//! Written here rather than taken from a crate: the maintained Rust AHRS crate (`ahrs`, Madgwick
//! and Mahony) estimates attitude alone, from an accelerometer read as gravity — which a
//! multirotor's accelerometer is not (it reads thrust / m along −z body whatever the tilt) — and
//! builds on another nalgebra than ours; no maintained crate fuses GPS, barometer and IMU in a
//! pure, allocation-free step.
//!
//! The filter, per `HIL_SENSOR` sample at interval dt (`docs/math.md`, "The onboard estimator"):
//! - **attitude**: q̂ ← q̂ ⊗ exp((ω_gyro − b̂ + ω_corr) dt), with ω_corr the sum of a heading
//!   correction (magnetometer, horizontal components only: the field's tilt is left to GPS) and
//!   a tilt correction from the GPS velocity innovation (velocity-aided: the accelerometer,
//!   rotated into NED by q̂, must explain how the GPS velocity changes), and b̂ the gyro bias,
//!   integrated from both corrections;
//! - **rates** (what the controller sees): ω_gyro − b̂, low-passed (first order) at
//!   [`Config::rate_cutoff_hz`], because the fault observer's eq. (13) feeds them straight into
//!   ΔF̂ (docs/math.md measures what that costs and buys);
//! - **vertical**: a third-order complementary filter on the barometer's altitude and the NED
//!   vertical acceleration (z, v_z and the accelerometer's vertical bias), triple pole at
//!   −[`Config::vertical_omega_rad_s`];
//! - **horizontal**: NED position and velocity integrated from the rotated accelerometer,
//!   pulled towards each GPS sample with gains [`Config::gps_position_gain_1_s`] and
//!   [`Config::gps_velocity_gain_1_s`].
//!
//! Pure: no I/O, no clock (time enters with each sample), no heap allocation in a step.
//! Inputs that are not finite are refused (the sample is skipped and counted), so they never
//! reach an integrator.

use dobc::kinematics::RigidState;
use nalgebra::{UnitQuaternion, Vector3};

/// Tuning of the filter. [`Config::default`] is what `state = "estimator"` flies with
/// (docs/math.md gives the measurements behind each value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Gravity g \[m/s²\] (positive; NED gravity is (0, 0, g)).
    pub gravity_m_s2: f64,
    /// Earth's magnetic field in NED \[gauss\]; only its horizontal direction is used (the
    /// declination). Must have a horizontal component.
    pub mag_field_ned_gauss: Vector3<f64>,
    /// Cut-off of the first-order low-pass on the bias-corrected gyro rates \[Hz\].
    pub rate_cutoff_hz: f64,
    /// Heading correction gain: the yaw error from the magnetometer decays as exp(−k t) \[1/s\].
    pub heading_gain_1_s: f64,
    /// Natural frequency of the velocity-aided tilt loop \[rad/s\] (damping
    /// [`Config::tilt_damping`]).
    pub tilt_omega_rad_s: f64,
    /// Damping ratio of the tilt loop.
    pub tilt_damping: f64,
    /// Gyro bias integral gain: the bias estimate follows the attitude corrections with this
    /// rate \[1/s\] (b̂′ = −k ω_corr).
    pub gyro_bias_gain_1_s: f64,
    /// Triple pole of the vertical filter \[rad/s\].
    pub vertical_omega_rad_s: f64,
    /// Horizontal position pull towards GPS \[1/s\].
    pub gps_position_gain_1_s: f64,
    /// IMU samples averaged for the initial alignment (accelerometer, magnetometer, barometer):
    /// one sample's noise would start the heading off by σ_mag / B_h (0.5° with noisy.toml's
    /// magnetometer) and the altitude by σ_baro, both then decaying only as slowly as their
    /// corrections; the mean of n samples divides them by √n.
    pub align_samples: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            gravity_m_s2: 9.81,
            mag_field_ned_gauss: Vector3::new(0.21, 0.0, 0.42),
            rate_cutoff_hz: 5.0,
            heading_gain_1_s: 0.5,
            tilt_omega_rad_s: 0.5,
            tilt_damping: 1.0,
            gyro_bias_gain_1_s: 0.05,
            vertical_omega_rad_s: 2.0,
            gps_position_gain_1_s: 1.0,
            align_samples: 200,
        }
    }
}

impl Config {
    /// The velocity innovation gain of the tilt loop, 2 ζ ω \[1/s\] (also the GPS velocity
    /// pull): with attitude error δ and velocity error ṽ, ṽ′ = g δ − k_v ṽ and δ′ = −k_t ṽ,
    /// so s² + k_v s + k_t g = 0.
    pub fn gps_velocity_gain_1_s(&self) -> f64 {
        2.0 * self.tilt_damping * self.tilt_omega_rad_s
    }

    /// The tilt correction gain k_t = ω² / g \[rad/m\].
    pub fn tilt_gain_rad_m(&self) -> f64 {
        self.tilt_omega_rad_s * self.tilt_omega_rad_s / self.gravity_m_s2
    }

    /// Checks every value: finite, gains ≥ 0, cut-off, g and the vertical pole > 0, a field
    /// with a horizontal component. Returns the name of the first bad field.
    pub fn validate(&self) -> Result<(), &'static str> {
        let positive = [
            ("gravity_m_s2", self.gravity_m_s2),
            ("rate_cutoff_hz", self.rate_cutoff_hz),
            ("vertical_omega_rad_s", self.vertical_omega_rad_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(name);
            }
        }
        let nonneg = [
            ("heading_gain_1_s", self.heading_gain_1_s),
            ("tilt_omega_rad_s", self.tilt_omega_rad_s),
            ("tilt_damping", self.tilt_damping),
            ("gyro_bias_gain_1_s", self.gyro_bias_gain_1_s),
            ("gps_position_gain_1_s", self.gps_position_gain_1_s),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(name);
            }
        }
        if self.align_samples == 0 {
            return Err("align_samples");
        }
        let m = self.mag_field_ned_gauss;
        if !(m.iter().all(|v| v.is_finite()) && m.x.hypot(m.y) > 0.0) {
            return Err("mag_field_ned_gauss");
        }
        Ok(())
    }
}

/// One IMU + magnetometer + barometer sample (the content of `HIL_SENSOR` the filter uses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Sample time \[s\].
    pub time_s: f64,
    /// Body rates, FRD \[rad/s\].
    pub gyro_frd_rad_s: Vector3<f64>,
    /// Specific force, FRD \[m/s²\] (−g on z at rest, level).
    pub accel_frd_m_s2: Vector3<f64>,
    /// Magnetic field, FRD \[gauss\].
    pub mag_frd_gauss: Vector3<f64>,
    /// Barometric (pressure) altitude above home \[m\].
    pub pressure_alt_m: f64,
}

impl ImuSample {
    fn is_finite(&self) -> bool {
        self.time_s.is_finite()
            && self.gyro_frd_rad_s.iter().all(|v| v.is_finite())
            && self.accel_frd_m_s2.iter().all(|v| v.is_finite())
            && self.mag_frd_gauss.iter().all(|v| v.is_finite())
            && self.pressure_alt_m.is_finite()
    }
}

/// One GPS fix in the local NED frame (`HIL_GPS` converted around the home position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSample {
    /// Sample time \[s\].
    pub time_s: f64,
    /// Position, NED \[m\].
    pub position_ned_m: Vector3<f64>,
    /// Velocity, NED \[m/s\].
    pub velocity_ned_m_s: Vector3<f64>,
}

impl GpsSample {
    fn is_finite(&self) -> bool {
        self.time_s.is_finite()
            && self.position_ned_m.iter().all(|v| v.is_finite())
            && self.velocity_ned_m_s.iter().all(|v| v.is_finite())
    }
}

/// The longest interval between two IMU samples the filter integrates over \[s\]; a longer gap
/// (a paused simulator) is integrated as this long.
pub const MAX_IMU_DT_S: f64 = 0.1;

/// Accelerometer magnitudes within this fraction of g count as "at rest" for the initial
/// alignment.
pub const ALIGN_ACCEL_TOLERANCE: f64 = 0.2;

/// Samples the filter has refused or could not use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// IMU samples with a non-finite value.
    pub imu_refused: u64,
    /// GPS samples with a non-finite value.
    pub gps_refused: u64,
    /// IMU samples not later than the previous one.
    pub imu_out_of_order: u64,
    /// IMU samples before alignment whose accelerometer did not read ≈ g (not at rest).
    pub align_waits: u64,
}

/// The filter. Feed every `HIL_SENSOR` to [`Estimator::update_imu`] and every `HIL_GPS` to
/// [`Estimator::update_gps`]; read [`Estimator::state`].
#[derive(Debug, Clone)]
pub struct Estimator {
    config: Config,
    /// Declination: heading of the field's horizontal component \[rad\].
    declination_rad: f64,
    aligned: bool,
    last_imu_s: Option<f64>,
    attitude: UnitQuaternion<f64>,
    gyro_bias_rad_s: Vector3<f64>,
    rates_frd_rad_s: Vector3<f64>,
    position_ned_m: Vector3<f64>,
    velocity_ned_m_s: Vector3<f64>,
    /// Vertical accelerometer bias in NED z \[m/s²\].
    accel_bias_z_m_s2: f64,
    /// The tilt correction from the last GPS innovation, held until the next \[rad/s\], NED.
    tilt_corr_ned_rad_s: Vector3<f64>,
    /// The last specific force rotated into NED (for the tilt correction).
    last_force_ned_m_s2: Vector3<f64>,
    last_gps_s: Option<f64>,
    counters: Counters,
    /// Sums of the alignment window: accelerometer, magnetometer, barometer, count.
    align_sum: (Vector3<f64>, Vector3<f64>, f64, u32),
}

/// The attitude that maps the body-frame readings `accel_frd` (specific force at rest: −g along
/// the body's down) and `mag_frd` onto NED, with the field's horizontal component at heading
/// `declination_rad`: TRIAD with gravity as the exact reference and the magnetometer for
/// heading only. `None` when either vector is zero or they are parallel.
pub fn align(
    accel_frd_m_s2: &Vector3<f64>,
    mag_frd_gauss: &Vector3<f64>,
    declination_rad: f64,
) -> Option<UnitQuaternion<f64>> {
    let down = (-accel_frd_m_s2).try_normalize(1e-9)?;
    let east = down.cross(mag_frd_gauss).try_normalize(1e-9)?;
    let north = east.cross(&down);
    // Rows of the NED → body... the columns of R_bn are the NED axes in body coordinates, so
    // R_nb (body → NED) has them as rows.
    let r_nb =
        nalgebra::Matrix3::from_rows(&[north.transpose(), east.transpose(), down.transpose()]);
    let magnetic = UnitQuaternion::from_matrix(&r_nb);
    Some(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), declination_rad) * magnetic)
}

impl Estimator {
    /// A filter with `config`, not yet aligned: the mean of the first
    /// [`Config::align_samples`] IMU samples whose accelerometer reads g within
    /// [`ALIGN_ACCEL_TOLERANCE`] sets the attitude ([`align`]) and the barometer the altitude, and the position and velocity start at zero until GPS says otherwise.
    ///
    /// # Panics
    /// If `config` fails [`Config::validate`]; validate user input before.
    pub fn new(config: Config) -> Self {
        if let Err(name) = config.validate() {
            panic!("estimator config: {name} is out of range");
        }
        let m = config.mag_field_ned_gauss;
        Self {
            config,
            declination_rad: m.y.atan2(m.x),
            aligned: false,
            last_imu_s: None,
            attitude: UnitQuaternion::identity(),
            gyro_bias_rad_s: Vector3::zeros(),
            rates_frd_rad_s: Vector3::zeros(),
            position_ned_m: Vector3::zeros(),
            velocity_ned_m_s: Vector3::zeros(),
            accel_bias_z_m_s2: 0.0,
            tilt_corr_ned_rad_s: Vector3::zeros(),
            last_force_ned_m_s2: Vector3::new(0.0, 0.0, -config.gravity_m_s2),
            last_gps_s: None,
            counters: Counters::default(),
            align_sum: (Vector3::zeros(), Vector3::zeros(), 0.0, 0),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// True once the initial alignment has happened.
    pub fn aligned(&self) -> bool {
        self.aligned
    }

    /// Refused and unused samples so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The gyro bias estimate, FRD \[rad/s\].
    pub fn gyro_bias_rad_s(&self) -> Vector3<f64> {
        self.gyro_bias_rad_s
    }

    /// The vertical accelerometer bias estimate (NED z) \[m/s²\].
    pub fn accel_bias_z_m_s2(&self) -> f64 {
        self.accel_bias_z_m_s2
    }

    /// The estimated state (NED / FRD).
    pub fn state(&self) -> RigidState {
        RigidState {
            position_ned_m: self.position_ned_m,
            velocity_ned_m_s: self.velocity_ned_m_s,
            attitude: self.attitude,
            rates_frd_rad_s: self.rates_frd_rad_s,
        }
    }

    /// Starts from a known state (a preflight alignment, or a test); biases are kept.
    pub fn reset_to(&mut self, state: &RigidState) {
        self.attitude = state.attitude;
        self.rates_frd_rad_s = state.rates_frd_rad_s;
        self.position_ned_m = state.position_ned_m;
        self.velocity_ned_m_s = state.velocity_ned_m_s;
        self.aligned = true;
    }

    /// One `HIL_SENSOR` sample: propagate attitude, rates, velocity and position over the
    /// interval since the previous sample, with the heading, tilt and barometer corrections.
    pub fn update_imu(&mut self, s: &ImuSample) {
        if !s.is_finite() {
            self.counters.imu_refused += 1;
            return;
        }
        let c = self.config;
        if !self.aligned {
            let f = s.accel_frd_m_s2.norm();
            if (f - c.gravity_m_s2).abs() > ALIGN_ACCEL_TOLERANCE * c.gravity_m_s2 {
                self.counters.align_waits += 1;
                return;
            }
            let sum = &mut self.align_sum;
            sum.0 += s.accel_frd_m_s2;
            sum.1 += s.mag_frd_gauss;
            sum.2 += s.pressure_alt_m;
            sum.3 += 1;
            if sum.3 < c.align_samples {
                return;
            }
            let n = f64::from(sum.3);
            let (accel, mag, alt) = (sum.0 / n, sum.1 / n, sum.2 / n);
            match align(&accel, &mag, self.declination_rad) {
                Some(q) => {
                    self.attitude = q;
                    self.position_ned_m.z = -alt;
                    self.rates_frd_rad_s = s.gyro_frd_rad_s;
                    self.aligned = true;
                    self.last_imu_s = Some(s.time_s);
                }
                None => {
                    self.counters.align_waits += 1;
                    self.align_sum = (Vector3::zeros(), Vector3::zeros(), 0.0, 0);
                }
            }
            return;
        }
        let dt = match self.last_imu_s {
            Some(t) if s.time_s > t => (s.time_s - t).min(MAX_IMU_DT_S),
            Some(_) => {
                self.counters.imu_out_of_order += 1;
                return;
            }
            None => 0.0,
        };
        self.last_imu_s = Some(s.time_s);

        // Heading from the magnetometer's horizontal components (NED, through q̂).
        let m_ned = self.attitude.transform_vector(&s.mag_frd_gauss);
        let heading_err = wrap_pi(m_ned.y.atan2(m_ned.x) - self.declination_rad);
        let heading_corr_ned = if m_ned.x.hypot(m_ned.y) > 1e-9 {
            Vector3::new(0.0, 0.0, -c.heading_gain_1_s * heading_err)
        } else {
            Vector3::zeros()
        };
        let corr_ned = heading_corr_ned + self.tilt_corr_ned_rad_s;
        let corr_body = self.attitude.inverse_transform_vector(&corr_ned);
        self.gyro_bias_rad_s -= c.gyro_bias_gain_1_s * corr_body * dt;
        let omega = s.gyro_frd_rad_s - self.gyro_bias_rad_s;
        self.attitude *= UnitQuaternion::from_scaled_axis((omega + corr_body) * dt);
        self.attitude.renormalize();

        // The rates the controller sees: first-order low-pass, α = 1 − exp(−2π f_c dt).
        let alpha = 1.0 - (-2.0 * std::f64::consts::PI * c.rate_cutoff_hz * dt).exp();
        self.rates_frd_rad_s += alpha * (omega - self.rates_frd_rad_s);

        // Translation: NED acceleration a = R̂ f + g, the vertical with its bias removed.
        let f_ned = self.attitude.transform_vector(&s.accel_frd_m_s2);
        self.last_force_ned_m_s2 = f_ned;
        let mut a = f_ned + Vector3::new(0.0, 0.0, c.gravity_m_s2);
        a.z -= self.accel_bias_z_m_s2;
        // Vertical: third-order complementary filter on the barometer, poles at −ω (triple).
        let w = c.vertical_omega_rad_s;
        // Predict to this sample, then correct with its barometer reading.
        self.position_ned_m.z += self.velocity_ned_m_s.z * dt + 0.5 * a.z * dt * dt;
        self.velocity_ned_m_s.z += a.z * dt;
        let e = -s.pressure_alt_m - self.position_ned_m.z;
        self.position_ned_m.z += 3.0 * w * e * dt;
        self.velocity_ned_m_s.z += 3.0 * w * w * e * dt;
        self.accel_bias_z_m_s2 -= w * w * w * e * dt;
        // Horizontal: dead reckoning between GPS samples.
        for i in 0..2 {
            self.position_ned_m[i] += self.velocity_ned_m_s[i] * dt + 0.5 * a[i] * dt * dt;
            self.velocity_ned_m_s[i] += a[i] * dt;
        }
    }

    /// One `HIL_GPS` fix: pull the horizontal position and velocity towards it and update the
    /// tilt correction held until the next fix. Ignored before alignment.
    pub fn update_gps(&mut self, g: &GpsSample) {
        if !g.is_finite() {
            self.counters.gps_refused += 1;
            return;
        }
        if !self.aligned {
            self.position_ned_m.x = g.position_ned_m.x;
            self.position_ned_m.y = g.position_ned_m.y;
            self.last_gps_s = Some(g.time_s);
            return;
        }
        let dt = match self.last_gps_s {
            Some(t) if g.time_s > t => (g.time_s - t).min(1.0),
            _ => {
                self.last_gps_s = Some(g.time_s);
                return;
            }
        };
        self.last_gps_s = Some(g.time_s);
        let c = self.config;
        let dv = g.velocity_ned_m_s - self.velocity_ned_m_s;
        // Tilt: rotate R̂ f towards the velocity the GPS says it should have produced; a
        // rotation about (R̂ f) × ṽ, normalised by |f| so the loop gain is k_t whatever the
        // thrust (ṽ's vertical part is left to the barometer filter).
        let dv_h = Vector3::new(dv.x, dv.y, 0.0);
        let f = self.last_force_ned_m_s2;
        let f_norm = f.norm().max(0.5 * c.gravity_m_s2);
        self.tilt_corr_ned_rad_s = c.tilt_gain_rad_m() * f.cross(&dv_h) / f_norm;
        let kv = 1.0 - (-c.gps_velocity_gain_1_s() * dt).exp();
        let kp = 1.0 - (-c.gps_position_gain_1_s * dt).exp();
        for i in 0..2 {
            self.velocity_ned_m_s[i] += kv * dv[i];
            self.position_ned_m[i] += kp * (g.position_ned_m[i] - self.position_ned_m[i]);
        }
    }
}

/// `a` wrapped into (−π, π].
fn wrap_pi(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let r = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if r <= -std::f64::consts::PI {
        r + two_pi
    } else {
        r
    }
}

#[cfg(test)]
mod tests;
