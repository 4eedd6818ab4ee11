//! Sensor models: what `HIL_SENSOR` carries (gyro, accelerometer, magnetometer, barometer,
//! temperature) and the noisy state estimate the plant reports as `ODOMETRY`.
//!
//! Every noise is white Gaussian with the standard deviation of [`SensorNoise`], drawn from a
//! ChaCha8 generator seeded explicitly, so a run is reproducible bit for bit. The sensor
//! readings ([`Sensors::sample`]) and the state estimate ([`Sensors::observe_state`]) draw from
//! two separate streams of that generator, so calling one never changes the other's sequence;
//! a channel whose standard deviation is 0 is exact and draws nothing.
//!
//! Environment, fixed and documented:
//! - barometer: the ISA standard atmosphere ([`isa_pressure_hpa`]), home at sea level, so the
//!   pressure altitude is the true altitude `h = −z_NED` (plus noise);
//! - magnetic field: [`MAG_FIELD_NED_GAUSS`] = (0.21, 0, 0.42) gauss (N, E, D), a mid-latitude
//!   northern-hemisphere field (inclination about 63°), rotated into the body;
//! - temperature: [`TEMPERATURE_DEGC`] = 15 °C (the ISA sea-level temperature).

use crate::Truth;
use dobc::kinematics::RigidState;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::fmt;

/// Earth's magnetic field in NED \[gauss\]: 0.21 north, 0 east, 0.42 down.
pub const MAG_FIELD_NED_GAUSS: Vector3<f64> = Vector3::new(0.21, 0.0, 0.42);
/// Temperature reported by the sensor \[°C\].
pub const TEMPERATURE_DEGC: f64 = 15.0;
/// ISA sea-level pressure \[hPa\].
pub const ISA_SEA_LEVEL_PRESSURE_HPA: f64 = 1013.25;
/// ISA sea-level temperature \[K\].
pub const ISA_SEA_LEVEL_TEMPERATURE_K: f64 = 288.15;
/// ISA tropospheric lapse rate \[K/m\].
pub const ISA_LAPSE_RATE_K_M: f64 = 0.0065;
/// Top of the ISA troposphere \[m\]; above it (to 20 km) the ISA is isothermal at 216.65 K.
pub const ISA_TROPOPAUSE_M: f64 = 11_000.0;
/// Standard gravity g0 \[m/s²\].
const G0_M_S2: f64 = 9.80665;
/// Specific gas constant of dry air R / M \[J/(kg K)\].
const R_AIR_J_KG_K: f64 = 287.052_87;
/// The ISA tropospheric exponent g0 / (R_air L) ≈ 5.2559.
const ISA_EXPONENT: f64 = G0_M_S2 / (R_AIR_J_KG_K * ISA_LAPSE_RATE_K_M);

/// ISA static pressure \[hPa\] at geopotential altitude `alt_m` \[m\], from −1 km to 20 km
/// (troposphere `p0 (1 − L h / T0)^(g0 / (R L))`, then the isothermal layer
/// `p11 exp(−g0 (h − 11 km) / (R T11))`); altitudes outside are clamped to that range.
pub fn isa_pressure_hpa(alt_m: f64) -> f64 {
    let h = if alt_m.is_nan() {
        0.0
    } else {
        alt_m.clamp(-1_000.0, 20_000.0)
    };
    let t0 = ISA_SEA_LEVEL_TEMPERATURE_K;
    if h <= ISA_TROPOPAUSE_M {
        ISA_SEA_LEVEL_PRESSURE_HPA * (1.0 - ISA_LAPSE_RATE_K_M * h / t0).powf(ISA_EXPONENT)
    } else {
        let t11 = t0 - ISA_LAPSE_RATE_K_M * ISA_TROPOPAUSE_M;
        let p11 = ISA_SEA_LEVEL_PRESSURE_HPA * (t11 / t0).powf(ISA_EXPONENT);
        p11 * (-G0_M_S2 * (h - ISA_TROPOPAUSE_M) / (R_AIR_J_KG_K * t11)).exp()
    }
}

/// Pressure altitude \[m\] of a static pressure `p_hpa` \[hPa\]: the inverse of
/// [`isa_pressure_hpa`] over its range.
pub fn isa_pressure_altitude_m(p_hpa: f64) -> f64 {
    let t0 = ISA_SEA_LEVEL_TEMPERATURE_K;
    let t11 = t0 - ISA_LAPSE_RATE_K_M * ISA_TROPOPAUSE_M;
    let p11 = ISA_SEA_LEVEL_PRESSURE_HPA * (t11 / t0).powf(ISA_EXPONENT);
    if p_hpa >= p11 {
        t0 / ISA_LAPSE_RATE_K_M
            * (1.0 - (p_hpa / ISA_SEA_LEVEL_PRESSURE_HPA).powf(1.0 / ISA_EXPONENT))
    } else {
        ISA_TROPOPAUSE_M + R_AIR_J_KG_K * t11 / G0_M_S2 * (p11 / p_hpa).ln()
    }
}

/// Standard deviations of white Gaussian noise; 0 = exact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorNoise {
    /// Gyroscope, per axis \[rad/s\].
    pub gyro_std_rad_s: f64,
    /// Accelerometer, per axis \[m/s²\].
    pub accel_std_m_s2: f64,
    /// Barometric (pressure) altitude \[m\].
    pub baro_std_m: f64,
    /// Magnetometer, per axis \[gauss\].
    pub mag_std_gauss: f64,
    /// State estimate (`ODOMETRY`, what the controller sees): attitude, as a small rotation
    /// with this std per body axis \[rad\].
    pub attitude_std_rad: f64,
    /// State estimate: body rates, per axis \[rad/s\].
    pub rate_std_rad_s: f64,
    /// State estimate: altitude (NED z) \[m\].
    pub altitude_std_m: f64,
    /// State estimate: climb rate (NED v_z) \[m/s\].
    pub climb_rate_std_m_s: f64,
}

impl SensorNoise {
    /// True when the state estimate ([`Sensors::observe_state`]) is corrupted at all; when
    /// false it returns its input unchanged.
    pub fn has_state_noise(&self) -> bool {
        self.attitude_std_rad != 0.0
            || self.rate_std_rad_s != 0.0
            || self.altitude_std_m != 0.0
            || self.climb_rate_std_m_s != 0.0
    }

    /// Checks that every standard deviation is finite and ≥ 0.
    pub fn validate(&self) -> Result<(), SensorNoiseError> {
        let all = [
            ("gyro_std_rad_s", self.gyro_std_rad_s),
            ("accel_std_m_s2", self.accel_std_m_s2),
            ("baro_std_m", self.baro_std_m),
            ("mag_std_gauss", self.mag_std_gauss),
            ("attitude_std_rad", self.attitude_std_rad),
            ("rate_std_rad_s", self.rate_std_rad_s),
            ("altitude_std_m", self.altitude_std_m),
            ("climb_rate_std_m_s", self.climb_rate_std_m_s),
        ];
        for (name, value) in all {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensorNoiseError { name, value });
            }
        }
        Ok(())
    }
}

/// A standard deviation that is negative or not finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoiseError {
    /// Field of [`SensorNoise`].
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

impl fmt::Display for SensorNoiseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "sensor noise {} must be a finite standard deviation ≥ 0, got {}",
            self.name, self.value
        )
    }
}

impl std::error::Error for SensorNoiseError {}

/// One sensor sample: the content of `HIL_SENSOR`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSample {
    /// Sim time \[s\].
    pub time_s: f64,
    /// Body rates, FRD \[rad/s\].
    pub gyro_frd_rad_s: Vector3<f64>,
    /// Specific force, FRD \[m/s²\] (−g on z at rest, level).
    pub accel_frd_m_s2: Vector3<f64>,
    /// Magnetic field, FRD \[gauss\].
    pub mag_frd_gauss: Vector3<f64>,
    /// Static pressure \[hPa\], consistent with `pressure_alt_m` through the ISA.
    pub abs_pressure_hpa: f64,
    /// Pressure altitude \[m\].
    pub pressure_alt_m: f64,
    /// Temperature \[°C\].
    pub temperature_degc: f64,
}

/// Seeded, deterministic sensor models.
#[derive(Debug, Clone)]
pub struct Sensors {
    noise: SensorNoise,
    /// Stream 0: `HIL_SENSOR` readings.
    sensor_rng: ChaCha8Rng,
    /// Stream 1: the state estimate.
    state_rng: ChaCha8Rng,
}

fn gauss(rng: &mut ChaCha8Rng, std: f64) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    z * std
}

fn gauss3(rng: &mut ChaCha8Rng, std: f64) -> Vector3<f64> {
    let x = gauss(rng, std);
    let y = gauss(rng, std);
    let z = gauss(rng, std);
    Vector3::new(x, y, z)
}

impl Sensors {
    /// Sensors with the given noise, seeded with `seed`.
    ///
    /// # Panics
    /// If a standard deviation is negative or not finite ([`SensorNoise::validate`]); validate
    /// user input before.
    pub fn new(noise: SensorNoise, seed: u64) -> Self {
        if let Err(e) = noise.validate() {
            panic!("{e}");
        }
        let sensor_rng = ChaCha8Rng::seed_from_u64(seed);
        let mut state_rng = ChaCha8Rng::seed_from_u64(seed);
        state_rng.set_stream(1);
        Self {
            noise,
            sensor_rng,
            state_rng,
        }
    }

    /// The noise configuration.
    pub fn noise(&self) -> &SensorNoise {
        &self.noise
    }

    /// A `HIL_SENSOR` sample of `truth`: gyro = body rates, accelerometer = specific force,
    /// magnetometer = [`MAG_FIELD_NED_GAUSS`] in the body, barometer from the ISA at the true
    /// altitude, each plus its noise.
    pub fn sample(&mut self, truth: &Truth) -> SensorSample {
        let n = self.noise;
        let rng = &mut self.sensor_rng;
        let s = &truth.state;
        let mut gyro = s.rates_frd_rad_s;
        if n.gyro_std_rad_s > 0.0 {
            gyro += gauss3(rng, n.gyro_std_rad_s);
        }
        let mut accel = truth.specific_force_frd_m_s2;
        if n.accel_std_m_s2 > 0.0 {
            accel += gauss3(rng, n.accel_std_m_s2);
        }
        let mut mag = s.attitude.inverse_transform_vector(&MAG_FIELD_NED_GAUSS);
        if n.mag_std_gauss > 0.0 {
            mag += gauss3(rng, n.mag_std_gauss);
        }
        let mut alt = -s.position_ned_m.z;
        if n.baro_std_m > 0.0 {
            alt += gauss(rng, n.baro_std_m);
        }
        SensorSample {
            time_s: truth.time_s,
            gyro_frd_rad_s: gyro,
            accel_frd_m_s2: accel,
            mag_frd_gauss: mag,
            abs_pressure_hpa: isa_pressure_hpa(alt),
            pressure_alt_m: alt,
            temperature_degc: TEMPERATURE_DEGC,
        }
    }

    /// The state estimate the plant reports (`ODOMETRY`): `state` with noise on the attitude
    /// (a small body-frame rotation `exp(δ)`, δ ~ N(0, σ²) per axis), body rates, altitude
    /// (z) and climb rate (v_z). Horizontal position and velocity are exact. When all four of
    /// those standard deviations are 0, returns `state` bit-identical and draws nothing.
    pub fn observe_state(&mut self, state: &RigidState) -> RigidState {
        let n = self.noise;
        let rng = &mut self.state_rng;
        let mut out = *state;
        if n.attitude_std_rad > 0.0 {
            let delta = gauss3(rng, n.attitude_std_rad);
            out.attitude = UnitQuaternion::new_normalize(
                (state.attitude * UnitQuaternion::from_scaled_axis(delta)).into_inner(),
            );
        }
        if n.rate_std_rad_s > 0.0 {
            out.rates_frd_rad_s += gauss3(rng, n.rate_std_rad_s);
        }
        if n.altitude_std_m > 0.0 {
            out.position_ned_m.z += gauss(rng, n.altitude_std_m);
        }
        if n.climb_rate_std_m_s > 0.0 {
            out.velocity_ned_m_s.z += gauss(rng, n.climb_rate_std_m_s);
        }
        out
    }
}

/// How the simulated GPS ([`Gps`]) corrupts the truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GpsNoise {
    /// Exact position and velocity.
    #[default]
    Exact,
    /// PX4 SITL's SIH GPS (`sensor_gps_sim`): first-order Gauss–Markov noise per axis, updated
    /// at each fix, position x_{k+1} = 0.76 x_k + 0.016 w (down: 0.024 w), velocity
    /// v_{k+1} = 0.54 v_k + 0.02 w (down: 0.024 w), w ~ N(0, 1); stationary standard deviations
    /// 2.5 cm north/east, 3.7 cm down, 2.4 cm/s north/east, 2.9 cm/s down.
    Px4Sih,
}

/// GPS fix rate \[Hz\]: PX4 SIH's `sensor_gps_sim` runs every 125 ms.
pub const GPS_RATE_HZ: f64 = 8.0;

/// PX4 SIH's Gauss–Markov position noise: the decay per fix and the drive standard deviations
/// (north/east, down) \[m\].
const GPS_POS_MARKOV: f64 = 0.76;
const GPS_POS_DRIVE_M: [f64; 3] = [0.016, 0.016, 0.024];
/// The same for the velocity \[m/s\].
const GPS_VEL_MARKOV: f64 = 0.54;
const GPS_VEL_DRIVE_M_S: [f64; 3] = [0.02, 0.02, 0.024];

/// One GPS fix (the content of `HIL_GPS`), in the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// Sim time of the fix \[s\].
    pub time_s: f64,
    /// Position, NED \[m\].
    pub position_ned_m: Vector3<f64>,
    /// Velocity, NED \[m/s\].
    pub velocity_ned_m_s: Vector3<f64>,
}

/// A seeded GPS receiver: a fix at every multiple of 1 / [`GPS_RATE_HZ`] (the first sample at
/// or after it), with the noise of [`GpsNoise`] drawn from its own stream (2) of the scenario's
/// ChaCha8 seed, so it never changes the `HIL_SENSOR` or state-estimate sequences.
#[derive(Debug, Clone)]
pub struct Gps {
    noise: GpsNoise,
    rng: ChaCha8Rng,
    pos_noise_m: Vector3<f64>,
    vel_noise_m_s: Vector3<f64>,
    /// Index of the last fix period served.
    last_fix: Option<i64>,
}

impl Gps {
    /// A receiver with `noise`, seeded with `seed`.
    pub fn new(noise: GpsNoise, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        Self {
            noise,
            rng,
            pos_noise_m: Vector3::zeros(),
            vel_noise_m_s: Vector3::zeros(),
            last_fix: None,
        }
    }

    /// The noise model.
    pub fn noise(&self) -> GpsNoise {
        self.noise
    }

    /// A fix of `truth` when a new fix period has begun at `truth.time_s` (8 Hz), else `None`.
    /// Call at every sample; repeated calls in the same period return `None`.
    pub fn sample_if_due(&mut self, truth: &Truth) -> Option<GpsFix> {
        let t = truth.time_s;
        if !t.is_finite() {
            return None;
        }
        // A tolerance of 1e-6 periods so that t = k / 8 computed as k · dt counts as period k.
        let period = (t * GPS_RATE_HZ + 1e-6).floor() as i64;
        if self.last_fix.is_some_and(|last| period <= last) {
            return None;
        }
        self.last_fix = Some(period);
        if self.noise == GpsNoise::Px4Sih {
            for i in 0..3 {
                let wp = gauss(&mut self.rng, GPS_POS_DRIVE_M[i]);
                self.pos_noise_m[i] = GPS_POS_MARKOV * self.pos_noise_m[i] + wp;
                let wv = gauss(&mut self.rng, GPS_VEL_DRIVE_M_S[i]);
                self.vel_noise_m_s[i] = GPS_VEL_MARKOV * self.vel_noise_m_s[i] + wv;
            }
        }
        Some(GpsFix {
            time_s: t,
            position_ned_m: truth.state.position_ned_m + self.pos_noise_m,
            velocity_ned_m_s: truth.state.velocity_ned_m_s + self.vel_noise_m_s,
        })
    }
}
