//! The reference shaper: raw setpoints (attitude and altitude targets from the ground station,
//! takeoff, hold, land) in, a C² reference ξ1d with exact first and second derivatives out,
//! inside a documented envelope. Eqs. (25)–(26) need ξ1d, ξ̇1d and ξ̈1d; this is where they
//! come from when a person, not a scenario file, flies the vehicle.
//!
//! Each of the four axes (φ, θ, ψ, h) is an independent jerk-limited (third-order) generator
//! [`Axis`] with state (x, v, a): every step applies one constant jerk |j| ≤ J over dt and
//! integrates exactly, so
//!
//! - the reference is C² (x, v, a continuous; a is piecewise linear, |Δa| ≤ J dt per step) and
//!   pos/vel/acc are exactly the derivatives of one piecewise-cubic curve;
//! - |a| ≤ A and |v| ≤ V hold at every sample (separate limits in the positive and negative
//!   direction, e.g. climb and descent);
//! - the jerk is the largest one toward the target that still lets the axis brake (with the
//!   same limits) to rest at or before the target: a step from rest never overshoots, and the
//!   motion is the time-optimal S-curve up to one sample; a 3-step dead-beat finish lands
//!   exactly on the target and then holds with zero jerk.
//!
//! Yaw targets are taken the short way round and the yaw reference is kept in (−π, π]
//! (shifting x and target together by 2π; vel and acc are unchanged): use [`align_yaw`] on the
//! measured ψ before forming S1 = ξ1 − ξ1d.
//!
//! Rate setpoints ([`Shaper::set_climb_rate`], [`Shaper::set_yaw_rate`]) use the same axis:
//! the rate, clamped to the envelope's climb/descent or yaw rate, becomes that axis's velocity
//! limit in the direction of motion for as long as it is commanded, and the target is put at
//! the end of the envelope in that direction (the altitude bound; for yaw, a point always
//! beyond the braking distance). The axis therefore reaches the rate along the same jerk- and
//! acceleration-limited S-curve as a position step, cruises at it exactly, and for altitude
//! brakes to rest on the envelope bound without passing it. A zero rate, [`Shaper::hold`],
//! [`Shaper::stop`] or a position target for that axis ends the rate: the axis stops where it
//! can without reversing.
//!
//! Envelope ([`ShaperLimits::from_params`]): roll and pitch targets within ±`MPC_TILTMAX_AIR`
//! and their combined tilt acos(cos φ cos θ) too (scaled down together); angular rates within
//! `MC_ROLLRATE_MAX`, `MC_PITCHRATE_MAX`, `MC_YAWRATE_MAX`; angular accelerations and jerks
//! within `SHP_RP_ACC_MAX`, `SHP_RP_JERK_MAX`, `SHP_Y_ACC_MAX`, `SHP_Y_JERK_MAX`; climb and
//! descent speed within `MPC_Z_VEL_MAX_UP` / `_DN`, vertical acceleration within
//! `MPC_ACC_UP_MAX` / `MPC_ACC_DOWN_MAX`, vertical jerk within `MPC_JERK_AUTO`; altitude
//! targets within [home, home + `SHP_ALT_MAX`]. Non-finite setpoints are refused
//! ([`SetpointError`]); out-of-envelope ones are clamped and say so ([`Clamped`]).
//!
//! Pure: no allocation, no clock; time enters as `dt_s` on the autopilot clock.

use crate::params::{Param, ParamStore};
use dobc::{Reference, Vec4};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};
use std::fmt;

/// Limits of one axis (magnitudes, all > 0), in the axis unit (rad or m) per s, s², s³.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// Largest velocity in the positive direction.
    pub vel_pos_max: f64,
    /// Largest velocity magnitude in the negative direction.
    pub vel_neg_max: f64,
    /// Largest acceleration in the positive direction.
    pub acc_pos_max: f64,
    /// Largest acceleration magnitude in the negative direction.
    pub acc_neg_max: f64,
    /// Largest jerk magnitude.
    pub jerk_max: f64,
}

impl AxisLimits {
    /// Symmetric limits.
    pub fn symmetric(vel_max: f64, acc_max: f64, jerk_max: f64) -> Self {
        Self {
            vel_pos_max: vel_max,
            vel_neg_max: vel_max,
            acc_pos_max: acc_max,
            acc_neg_max: acc_max,
            jerk_max,
        }
    }

    /// True when every limit is finite and > 0.
    pub fn is_valid(&self) -> bool {
        [
            self.vel_pos_max,
            self.vel_neg_max,
            self.acc_pos_max,
            self.acc_neg_max,
            self.jerk_max,
        ]
        .iter()
        .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// Exact integration of constant jerk `j` over `t`: (x, v, a) → (x, v, a).
fn integrate(x: f64, v: f64, a: f64, j: f64, t: f64) -> (f64, f64, f64) {
    (
        x + v * t + a * t * t / 2.0 + j * t * t * t / 6.0,
        v + a * t + j * t * t / 2.0,
        a + j * t,
    )
}

/// Velocity once the acceleration has been brought to zero at full jerk: `v + a|a|/(2J)`.
fn velocity_at_zero_acc(v: f64, a: f64, jerk_max: f64) -> f64 {
    v + a * a.abs() / (2.0 * jerk_max)
}

/// Displacement while braking from (v, a) to rest as fast as the limits allow (jerk ±J,
/// acceleration within limits): the time-optimal "stop" profile.
fn brake_displacement(v: f64, a: f64, lim: &AxisLimits) -> f64 {
    let j = lim.jerk_max;
    let v0 = velocity_at_zero_acc(v, a, j);
    if v0 > 0.0 {
        decel_displacement(v, a, lim.acc_neg_max, j, lim, false)
    } else if v0 < 0.0 {
        -decel_displacement(-v, -a, lim.acc_pos_max, j, lim, true)
    } else {
        // Only the acceleration needs removing; that brings v to exactly 0.
        let t = a.abs() / j;
        integrate(0.0, v, a, -a.signum() * j, t).0
    }
}

/// Braking displacement when a negative acceleration phase (peak magnitude ≤ `acc_max`) is
/// needed: v + a|a|/(2J) > 0. `mirrored` says the caller negated the axis (for recursion).
fn decel_displacement(
    v: f64,
    a: f64,
    acc_max: f64,
    j: f64,
    lim: &AxisLimits,
    mirrored: bool,
) -> f64 {
    if a < -acc_max {
        // Beyond the limit (the limit was just lowered): first bring a back to −acc_max.
        let t = (-acc_max - a) / j;
        let (d, v1, a1) = integrate(0.0, v, a, j, t);
        let (v1, a1) = if mirrored { (-v1, -a1) } else { (v1, a1) };
        let rest = brake_displacement(v1, a1, lim);
        return d + if mirrored { -rest } else { rest };
    }
    let ap2 = v * j + a * a / 2.0;
    let ap = ap2.max(0.0).sqrt();
    if ap <= acc_max {
        let t1 = ((a + ap) / j).max(0.0);
        let (d1, v1, a1) = integrate(0.0, v, a, -j, t1);
        let t2 = (-a1 / j).max(0.0);
        let (d2, _, _) = integrate(0.0, v1, a1, j, t2);
        d1 + d2
    } else {
        let t1 = ((a + acc_max) / j).max(0.0);
        let (d1, v1, _) = integrate(0.0, v, a, -j, t1);
        let t_hold = ((v1 - acc_max * acc_max / (2.0 * j)) / acc_max).max(0.0);
        let (d2, v2, _) = integrate(0.0, v1, -acc_max, 0.0, t_hold);
        let (d3, _, _) = integrate(0.0, v2, -acc_max, j, acc_max / j);
        d1 + d2 + d3
    }
}

/// When the dead-beat finish needs no jerk above this fraction of J, the axis is put exactly
/// on the target at rest: the jump (≤ 1e-3 J dt in acceleration, 1e-3 J dt³ in position) is
/// smaller than one admissible jerk step makes, and the held reference is then exactly
/// constant instead of dithering at the rounding level of x − target.
const SNAP_JERK_FRACTION: f64 = 1e-3;

/// Iterations of the bisections in [`Axis::step`] (resolution 2⁻⁶⁰ of the jerk range).
const BISECTIONS: usize = 60;

/// Largest `j` in `\[lo, hi\]` with `f(j) ≤ 0`, for `f` non-decreasing (returns `lo` if none).
fn last_nonpositive(lo: f64, hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    if f(hi) <= 0.0 {
        return hi;
    }
    if f(lo) > 0.0 {
        return lo;
    }
    let (mut a, mut b) = (lo, hi);
    for _ in 0..BISECTIONS {
        let m = 0.5 * (a + b);
        if f(m) <= 0.0 { a = m } else { b = m }
    }
    a
}

/// Smallest `j` in `\[lo, hi\]` with `f(j) ≥ 0`, for `f` non-decreasing (returns `hi` if none).
fn first_nonnegative(lo: f64, hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    if f(lo) >= 0.0 {
        return lo;
    }
    if f(hi) < 0.0 {
        return hi;
    }
    let (mut a, mut b) = (lo, hi);
    for _ in 0..BISECTIONS {
        let m = 0.5 * (a + b);
        if f(m) >= 0.0 { b = m } else { a = m }
    }
    b
}

/// The first jerk of the 2-step dead-beat entry into cruise at velocity `v_cruise` (reaching
/// v = v_cruise, a = 0 exactly after two samples), if both jerks are within ±J and the
/// velocity does not pass `v_cruise` on the way. Riding the velocity limit by bisection alone
/// would dither around a = 0; this lands on it.
fn cruise_entry(v: f64, a: f64, v_cruise: f64, dt: f64, jerk_max: f64) -> Option<f64> {
    // a1 = a + j0 dt, v1 = v + a dt + j0 dt²/2; then j1 = −a1/dt gives a2 = 0 and
    // v2 = v1 + a1 dt/2 = v + 1.5 a dt + j0 dt².
    let j0 = (v_cruise - v - 1.5 * a * dt) / (dt * dt);
    let a1 = a + j0 * dt;
    let j1 = -a1 / dt;
    let v1 = v + a * dt + j0 * dt * dt / 2.0;
    let passes = (v1 - v_cruise) * v_cruise.signum() > 1e-12 * v_cruise.abs().max(1.0);
    (j0.abs() <= jerk_max && j1.abs() <= jerk_max && !passes).then_some(j0)
}

/// One jerk-limited axis: state (x, v, a) and a target position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// Position \[axis unit\].
    pub x: f64,
    /// Velocity \[unit/s\].
    pub v: f64,
    /// Acceleration \[unit/s²\].
    pub a: f64,
    /// Jerk applied over the last step \[unit/s³\].
    pub jerk: f64,
    target: f64,
}

impl Axis {
    /// At rest at `x`, targeting `x`.
    pub fn at_rest(x: f64) -> Self {
        Self {
            x,
            v: 0.0,
            a: 0.0,
            jerk: 0.0,
            target: x,
        }
    }

    /// Continuing from a moving state (x, v, a), targeting its own position.
    pub fn moving(x: f64, v: f64, a: f64) -> Self {
        Self {
            x,
            v,
            a,
            jerk: 0.0,
            target: x,
        }
    }

    /// The target \[axis unit\].
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Sets the target; non-finite targets are ignored (validate before).
    pub fn set_target(&mut self, target: f64) {
        if target.is_finite() {
            self.target = target;
        }
    }

    /// Where the axis comes to rest if it brakes now as hard as `lim` allows.
    pub fn stop_position(&self, lim: &AxisLimits) -> f64 {
        self.x + brake_displacement(self.v, self.a, lim)
    }

    /// At rest on the target within `tol` (position) and `tol` per second (velocity).
    pub fn is_settled(&self, tol: f64) -> bool {
        (self.x - self.target).abs() <= tol && self.v.abs() <= tol && self.a.abs() <= tol
    }

    /// The 3-step dead-beat jerk sequence to (target, 0, 0), if it exists within `\[lo, hi\]`,
    /// keeps v and a inside `lim`, and does not cross the target before arriving.
    fn deadbeat(&self, dt: f64, lo: f64, hi: f64, lim: &AxisLimits) -> Option<[f64; 3]> {
        let e0 = self.x - self.target;
        // Φ = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]], Γ = (dt³/6, dt²/2, dt).
        let phi = Matrix3::new(1.0, dt, dt * dt / 2.0, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        let gamma = Vector3::new(dt * dt * dt / 6.0, dt * dt / 2.0, dt);
        let m = Matrix3::from_columns(&[phi * phi * gamma, phi * gamma, gamma]);
        let z0 = Vector3::new(e0, self.v, self.a);
        let js = m.try_inverse()? * (-(phi * phi * phi) * z0);
        if !js.iter().all(|j| j.is_finite()) || js[0] < lo || js[0] > hi {
            return None;
        }
        // Dead-beat plans start from states within a few samples of rest; they may cross the
        // target by at most J dt³ (4 nm for the altitude axis at 1 kHz), never more.
        let crossing_tol = lim.jerk_max * dt * dt * dt;
        let mut z = (e0, self.v, self.a);
        for k in 0..3 {
            if js[k].abs() > lim.jerk_max {
                return None;
            }
            z = integrate(z.0, z.1, z.2, js[k], dt);
            if z.1 > lim.vel_pos_max
                || z.1 < -lim.vel_neg_max
                || z.2 > lim.acc_pos_max
                || z.2 < -lim.acc_neg_max
            {
                return None;
            }
            if k < 2 && z.0 * e0.signum() < -crossing_tol {
                return None;
            }
        }
        Some([js[0], js[1], js[2]])
    }

    /// Advances by `dt_s` \[s\] (> 0) under `lim` and returns the jerk applied. Allocation-free.
    ///
    /// The jerk is chosen in three stages: (1) the range that keeps a within its limits next
    /// sample (or full jerk back toward them if a is outside, e.g. after a limit was lowered);
    /// (2) within it, the range that keeps the velocity reachable once a is zeroed,
    /// v + a|a|/(2J), within its limits; (3) within that, the dead-beat finish if it applies,
    /// else the jerk that puts the braking stop point as close to the target as possible
    /// without passing it (bisection on a monotone function).
    pub fn step(&mut self, dt_s: f64, lim: &AxisLimits) -> f64 {
        let (x, v, a) = (self.x, self.v, self.a);
        let jm = lim.jerk_max;
        let mut lo = (-jm).max((-lim.acc_neg_max - a) / dt_s);
        let mut hi = jm.min((lim.acc_pos_max - a) / dt_s);
        let j = if lo > hi {
            if a > lim.acc_pos_max { -jm } else { jm }
        } else {
            // The sampled velocity and the velocity once a is zeroed must both stay inside
            // the limits (both grow with j). Above a limit (it was just lowered) only the
            // latter is asked for: the axis brakes back in at full deceleration, no harder.
            let above = v > lim.vel_pos_max;
            let below = v < -lim.vel_neg_max;
            let v_hi = |j: f64| {
                let (_, v1, a1) = integrate(x, v, a, j, dt_s);
                let vz = velocity_at_zero_acc(v1, a1, jm);
                if above { vz } else { v1.max(vz) }
            };
            let v_lo = |j: f64| {
                let (_, v1, a1) = integrate(x, v, a, j, dt_s);
                let vz = velocity_at_zero_acc(v1, a1, jm);
                if below { vz } else { v1.min(vz) }
            };
            if v_hi(hi) > lim.vel_pos_max {
                hi = match cruise_entry(v, a, lim.vel_pos_max, dt_s, jm) {
                    Some(j) => j.clamp(lo, hi),
                    None => last_nonpositive(lo, hi, |j| v_hi(j) - lim.vel_pos_max),
                };
            }
            if v_lo(lo) < -lim.vel_neg_max {
                lo = match cruise_entry(v, a, -lim.vel_neg_max, dt_s, jm) {
                    Some(j) => j.clamp(lo, hi),
                    None => first_nonnegative(lo, hi, |j| v_lo(j) + lim.vel_neg_max),
                };
            }
            if let Some(js) = self.deadbeat(dt_s, lo, hi, lim) {
                if js.iter().all(|j| j.abs() <= SNAP_JERK_FRACTION * jm) {
                    self.x = self.target;
                    self.v = 0.0;
                    self.a = 0.0;
                    self.jerk = 0.0;
                    return 0.0;
                }
                js[0]
            } else {
                let target = self.target;
                let f = |j: f64| {
                    let (x1, v1, a1) = integrate(x, v, a, j, dt_s);
                    x1 + brake_displacement(v1, a1, lim) - target
                };
                if x + brake_displacement(v, a, lim) - target <= 0.0 {
                    last_nonpositive(lo, hi, f)
                } else {
                    first_nonnegative(lo, hi, f)
                }
            }
        };
        let (x1, v1, a1) = integrate(x, v, a, j, dt_s);
        self.x = x1;
        self.v = v1;
        self.a = a1;
        self.jerk = j;
        j
    }
}

/// Wraps an angle into (−π, π] \[rad\].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    let w = angle_rad - TAU * (angle_rad / TAU).round();
    if w <= -PI { w + TAU } else { w }
}

/// The measured yaw shifted by a multiple of 2π to lie within π of the reference yaw, so that
/// S1 = ψ − ψd (eq. 26) is the short angle between them \[rad\].
pub fn align_yaw(measured_rad: f64, reference_rad: f64) -> f64 {
    reference_rad + wrap_pi(measured_rad - reference_rad)
}

/// The envelope of the four axes, in the paper's order (φ, θ, ψ, h).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaperLimits {
    /// Per-axis rate, acceleration and jerk limits (φ, θ, ψ, h).
    pub axes: [AxisLimits; 4],
    /// Largest |φ|, |θ| and combined tilt acos(cos φ cos θ) of a target \[rad\].
    pub tilt_max_rad: f64,
    /// Lowest altitude target \[m\] (home).
    pub alt_min_m: f64,
    /// Highest altitude target \[m\] (home + `SHP_ALT_MAX`).
    pub alt_max_m: f64,
}

impl ShaperLimits {
    /// The envelope from the parameters (see the module doc) with altitudes relative to
    /// `home_h_m` \[m\].
    pub fn from_params(p: &ParamStore, home_h_m: f64) -> Self {
        use Param::*;
        let rp_acc = p.f64(SHP_RP_ACC_MAX);
        let rp_jerk = p.f64(SHP_RP_JERK_MAX);
        Self {
            axes: [
                AxisLimits::symmetric(p.f64(MC_ROLLRATE_MAX), rp_acc, rp_jerk),
                AxisLimits::symmetric(p.f64(MC_PITCHRATE_MAX), rp_acc, rp_jerk),
                AxisLimits::symmetric(
                    p.f64(MC_YAWRATE_MAX),
                    p.f64(SHP_Y_ACC_MAX),
                    p.f64(SHP_Y_JERK_MAX),
                ),
                AxisLimits {
                    vel_pos_max: p.f64(MPC_Z_VEL_MAX_UP),
                    vel_neg_max: p.f64(MPC_Z_VEL_MAX_DN),
                    acc_pos_max: p.f64(MPC_ACC_UP_MAX),
                    acc_neg_max: p.f64(MPC_ACC_DOWN_MAX),
                    jerk_max: p.f64(MPC_JERK_AUTO),
                },
            ],
            tilt_max_rad: p.f64(MPC_TILTMAX_AIR),
            alt_min_m: home_h_m,
            alt_max_m: home_h_m + p.f64(SHP_ALT_MAX),
        }
    }

    /// The same envelope with the descent rate limited to `speed_m_s` (AUTO.LAND uses
    /// `MPC_LAND_SPEED`).
    pub fn with_descent_speed(mut self, speed_m_s: f64) -> Self {
        self.axes[3].vel_neg_max = self.axes[3].vel_neg_max.min(speed_m_s);
        self
    }

    /// True when every limit is finite and positive and the altitude range is not empty.
    pub fn is_valid(&self) -> bool {
        self.axes.iter().all(AxisLimits::is_valid)
            && self.tilt_max_rad.is_finite()
            && self.tilt_max_rad > 0.0
            && self.alt_min_m.is_finite()
            && self.alt_max_m.is_finite()
            && self.alt_min_m <= self.alt_max_m
    }
}

/// A setpoint that was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetpointError {
    /// A value is NaN or infinite; names the field.
    NonFinite(&'static str),
    /// An attitude quaternion of (nearly) zero norm.
    DegenerateQuaternion,
    /// A horizontal position farther from home than `GF_MAX_HOR_DIST`.
    OutsideGeofence {
        /// Distance from home [m].
        dist_m: f64,
        /// `GF_MAX_HOR_DIST` [m].
        max_m: f64,
    },
}

impl fmt::Display for SetpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetpointError::NonFinite(field) => write!(f, "setpoint refused: {field} not finite"),
            SetpointError::DegenerateQuaternion => {
                write!(f, "setpoint refused: quaternion norm ~0")
            }
            SetpointError::OutsideGeofence { dist_m, max_m } => write!(
                f,
                "setpoint refused: x, y {dist_m:.0} m from home > GF_MAX_HOR_DIST {max_m:.0} m"
            ),
        }
    }
}

impl std::error::Error for SetpointError {}

/// Which parts of an accepted setpoint were clamped into the envelope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Clamped {
    /// Roll or pitch beyond `MPC_TILTMAX_AIR`, or their combined tilt: scaled down.
    pub tilt: bool,
    /// Altitude outside [home, home + `SHP_ALT_MAX`]: clamped.
    pub altitude: bool,
    /// Climb or descent rate beyond `MPC_Z_VEL_MAX_UP` / `_DN`, or yaw rate beyond
    /// `MC_YAWRATE_MAX`: limited to it.
    pub rate: bool,
}

impl Clamped {
    /// True when anything was clamped.
    pub fn any(&self) -> bool {
        self.tilt || self.altitude || self.rate
    }
}

/// Roll and pitch limited to ±`tilt_max` each and to a combined tilt acos(cos φ cos θ) ≤
/// `tilt_max` (both scaled by one factor, found by bisection). Returns the limited pair and
/// whether anything changed.
pub fn limit_tilt(roll_rad: f64, pitch_rad: f64, tilt_max_rad: f64) -> (f64, f64, bool) {
    let (r, p) = (
        roll_rad.clamp(-tilt_max_rad, tilt_max_rad),
        pitch_rad.clamp(-tilt_max_rad, tilt_max_rad),
    );
    let mut changed = r != roll_rad || p != pitch_rad;
    let tilt = |s: f64| ((s * r).cos() * (s * p).cos()).clamp(-1.0, 1.0).acos();
    if tilt(1.0) <= tilt_max_rad {
        return (r, p, changed);
    }
    changed = true;
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..50 {
        let m = 0.5 * (lo + hi);
        if tilt(m) <= tilt_max_rad {
            lo = m
        } else {
            hi = m
        }
    }
    (lo * r, lo * p, changed)
}

/// Roll, pitch, yaw (ZYX Euler angles, as [`dobc::kinematics`] uses) of a MAVLink attitude
/// quaternion `\[w, x, y, z\]` (body FRD → NED), normalised first. Refuses non-finite or zero
/// quaternions.
pub fn euler_from_quaternion(q_wxyz: [f64; 4]) -> Result<(f64, f64, f64), SetpointError> {
    if !q_wxyz.iter().all(|v| v.is_finite()) {
        return Err(SetpointError::NonFinite("attitude quaternion"));
    }
    let n = q_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n < 1e-6 {
        return Err(SetpointError::DegenerateQuaternion);
    }
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q_wxyz[0] / n,
        q_wxyz[1] / n,
        q_wxyz[2] / n,
        q_wxyz[3] / n,
    ));
    Ok(q.euler_angles())
}

/// The four-axis shaper. See the module documentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaper {
    axes: [Axis; 4],
    /// Commanded yaw rate \[rad/s\] (already inside the envelope), while one is followed.
    yaw_rate: Option<f64>,
    /// Commanded climb rate ḣ \[m/s\] (already inside the envelope), while one is followed.
    climb_rate: Option<f64>,
}

/// How far beyond its braking distance the yaw target of a yaw-rate setpoint is put \[rad\]:
/// the stop-point rule of [`Axis::step`] never binds, so the rate limit alone shapes the
/// motion.
const RATE_TARGET_MARGIN_RAD: f64 = 1.0;

/// Rates below this magnitude are taken as zero (stop): \[unit/s\]. A velocity limit this
/// small would be a valid but pointless creep.
const RATE_ZERO: f64 = 1e-9;

/// `rate` clamped to \[−`vel_neg_max`, `vel_pos_max`\] of `lim`, and whether it changed.
fn clamp_rate(rate: f64, lim: &AxisLimits) -> (f64, bool) {
    let c = rate.clamp(-lim.vel_neg_max, lim.vel_pos_max);
    (c, c != rate)
}

/// A rate setpoint for one axis (`slot` holds the rate being followed): the rate clamped to
/// the envelope; a zero rate stops the axis where it can without reversing (its stop
/// position passed through `bound`), once, and keeps it there when repeated.
fn follow_rate(
    slot: &mut Option<f64>,
    axis: &mut Axis,
    lim: &AxisLimits,
    rate: f64,
    bound: impl Fn(f64) -> f64,
) -> Clamped {
    let (c, clamped) = clamp_rate(rate, lim);
    if c.abs() < RATE_ZERO {
        if slot.is_none_or(|r| r != 0.0) {
            axis.target = bound(axis.stop_position(lim));
        }
        *slot = Some(0.0);
    } else {
        *slot = Some(c);
    }
    Clamped {
        rate: clamped,
        ..Clamped::default()
    }
}

/// The limits of an axis following `rate`: the velocity limit in the direction of motion is
/// |rate| (no more than the envelope's).
fn rate_limits(rate: f64, lim: &AxisLimits) -> AxisLimits {
    let mut l = *lim;
    if rate > 0.0 {
        l.vel_pos_max = rate.min(lim.vel_pos_max);
    } else {
        l.vel_neg_max = (-rate).min(lim.vel_neg_max);
    }
    l
}

impl Shaper {
    /// At rest at `pos` = (φ, θ, ψ, h) \[rad, rad, rad, m\], yaw wrapped into (−π, π].
    pub fn at_rest(pos: &Vec4) -> Self {
        let mut s = Self {
            axes: [0, 1, 2, 3].map(|i| Axis::at_rest(pos[i])),
            yaw_rate: None,
            climb_rate: None,
        };
        s.axes[2] = Axis::at_rest(wrap_pi(pos[2]));
        s
    }

    /// Continuing from a (moving) reference, each axis targeting its own position: call a
    /// `set_*` or [`Shaper::hold`] next.
    pub fn from_reference(r: &Reference) -> Self {
        let mut s = Self {
            axes: [0, 1, 2, 3].map(|i| Axis::moving(r.pos[i], r.vel[i], r.acc[i])),
            yaw_rate: None,
            climb_rate: None,
        };
        s.axes[2].x = wrap_pi(r.pos[2]);
        s.axes[2].target = s.axes[2].x;
        s
    }

    /// The current reference (pos, vel, acc) in (φ, θ, ψ, h) order.
    pub fn reference(&self) -> Reference {
        let mut r = Reference::default();
        for (i, ax) in self.axes.iter().enumerate() {
            r.pos[i] = ax.x;
            r.vel[i] = ax.v;
            r.acc[i] = ax.a;
        }
        r
    }

    /// The current targets (φ, θ, ψ, h). While a rate is followed, that axis's target is
    /// where the rate leads (the altitude bound; for yaw, a point ahead of the reference).
    pub fn targets(&self) -> Vec4 {
        Vec4::new(
            self.axes[0].target,
            self.axes[1].target,
            wrap_pi(self.axes[2].target),
            self.axes[3].target,
        )
    }

    /// One axis (0 φ, 1 θ, 2 ψ, 3 h).
    pub fn axis(&self, i: usize) -> &Axis {
        &self.axes[i]
    }

    /// Roll and pitch targets \[rad\] (clamped into the tilt envelope), and a yaw target \[rad\]
    /// if given (reached the short way round).
    pub fn set_attitude(
        &mut self,
        roll_rad: f64,
        pitch_rad: f64,
        yaw_rad: Option<f64>,
        lim: &ShaperLimits,
    ) -> Result<Clamped, SetpointError> {
        if !roll_rad.is_finite() {
            return Err(SetpointError::NonFinite("roll"));
        }
        if !pitch_rad.is_finite() {
            return Err(SetpointError::NonFinite("pitch"));
        }
        if yaw_rad.is_some_and(|y| !y.is_finite()) {
            return Err(SetpointError::NonFinite("yaw"));
        }
        let (r, p, tilt) = limit_tilt(roll_rad, pitch_rad, lim.tilt_max_rad);
        self.axes[0].set_target(r);
        self.axes[1].set_target(p);
        if let Some(y) = yaw_rad {
            self.set_yaw_unchecked(y);
        }
        Ok(Clamped {
            tilt,
            ..Clamped::default()
        })
    }

    /// A yaw target \[rad\], reached the short way round.
    pub fn set_yaw(&mut self, yaw_rad: f64) -> Result<(), SetpointError> {
        if !yaw_rad.is_finite() {
            return Err(SetpointError::NonFinite("yaw"));
        }
        self.set_yaw_unchecked(yaw_rad);
        Ok(())
    }

    fn set_yaw_unchecked(&mut self, yaw_rad: f64) {
        self.yaw_rate = None;
        let ax = &mut self.axes[2];
        ax.target = ax.x + wrap_pi(yaw_rad - ax.x);
    }

    /// Follow a yaw rate \[rad/s\] (positive clockwise seen from above, as ψ), clamped to
    /// ±`MC_YAWRATE_MAX`, until another yaw setpoint, a zero rate or [`Shaper::hold`]. A zero
    /// rate stops the yaw where it can without reversing (and keeps it there when repeated).
    pub fn set_yaw_rate(
        &mut self,
        rate_rad_s: f64,
        lim: &ShaperLimits,
    ) -> Result<Clamped, SetpointError> {
        if !rate_rad_s.is_finite() {
            return Err(SetpointError::NonFinite("yaw rate"));
        }
        Ok(follow_rate(
            &mut self.yaw_rate,
            &mut self.axes[2],
            &lim.axes[2],
            rate_rad_s,
            |y| y,
        ))
    }

    /// The yaw rate being followed \[rad/s\], if any (after clamping; 0 while stopping).
    pub fn yaw_rate(&self) -> Option<f64> {
        self.yaw_rate
    }

    /// Follow a climb rate ḣ \[m/s, up\] (−vz of NED), clamped to `MPC_Z_VEL_MAX_UP` /
    /// `MPC_Z_VEL_MAX_DN`, until an altitude target, a zero rate or [`Shaper::hold`]: the
    /// altitude reference moves at that rate and brakes to rest on the altitude envelope's
    /// bound (home, home + `SHP_ALT_MAX`) without passing it. A zero rate stops the altitude
    /// where it can without reversing (and keeps it there when repeated).
    pub fn set_climb_rate(
        &mut self,
        rate_m_s: f64,
        lim: &ShaperLimits,
    ) -> Result<Clamped, SetpointError> {
        if !rate_m_s.is_finite() {
            return Err(SetpointError::NonFinite("climb rate"));
        }
        Ok(follow_rate(
            &mut self.climb_rate,
            &mut self.axes[3],
            &lim.axes[3],
            rate_m_s,
            |h| h.clamp(lim.alt_min_m, lim.alt_max_m.max(lim.alt_min_m)),
        ))
    }

    /// The climb rate being followed \[m/s\], if any (after clamping; 0 while stopping).
    pub fn climb_rate(&self) -> Option<f64> {
        self.climb_rate
    }

    /// An altitude target h \[m, up\], clamped into [`ShaperLimits::alt_min_m`, `alt_max_m`].
    pub fn set_altitude(&mut self, h_m: f64, lim: &ShaperLimits) -> Result<Clamped, SetpointError> {
        if !h_m.is_finite() {
            return Err(SetpointError::NonFinite("altitude"));
        }
        self.climb_rate = None;
        let c = h_m.clamp(lim.alt_min_m, lim.alt_max_m);
        self.axes[3].set_target(c);
        Ok(Clamped {
            altitude: c != h_m,
            ..Clamped::default()
        })
    }

    /// Descend without a floor (AUTO.LAND): the altitude target is put far below, so the
    /// axis descends at its descent-rate limit until the mode changes.
    pub fn descend(&mut self) {
        self.climb_rate = None;
        self.axes[3].target = self.axes[3].x - 1.0e4;
    }

    /// Hold: level attitude, yaw and altitude targets at the points where those axes can
    /// come to rest without reversing (altitude clamped into the envelope).
    pub fn hold(&mut self, lim: &ShaperLimits) {
        self.yaw_rate = None;
        self.climb_rate = None;
        self.axes[0].target = 0.0;
        self.axes[1].target = 0.0;
        let y = self.axes[2].stop_position(&lim.axes[2]);
        self.axes[2].target = y;
        let h = self.axes[3].stop_position(&lim.axes[3]);
        self.axes[3].target = h.clamp(lim.alt_min_m, lim.alt_max_m.max(lim.alt_min_m));
    }

    /// Freezes every axis where it can stop (targets = stop positions, no clamping).
    pub fn stop(&mut self, lim: &ShaperLimits) {
        self.yaw_rate = None;
        self.climb_rate = None;
        for (ax, l) in self.axes.iter_mut().zip(lim.axes.iter()) {
            ax.target = ax.stop_position(l);
        }
    }

    /// Advances every axis by `dt_s` \[s\] and returns the new reference. Allocation-free.
    pub fn step(&mut self, dt_s: f64, lim: &ShaperLimits) -> Reference {
        let mut axis_lims = lim.axes;
        // The rate limits are taken against the envelope of this step (it may have been lowered
        // since the rate was set).
        if let Some(r) = self.yaw_rate.filter(|r| *r != 0.0) {
            let l = rate_limits(r, &lim.axes[2]);
            let ax = &mut self.axes[2];
            let reach = brake_displacement(ax.v, ax.a, &l).abs()
                + brake_displacement(r, 0.0, &l).abs()
                + RATE_TARGET_MARGIN_RAD;
            ax.target = ax.x + r.signum() * reach;
            axis_lims[2] = l;
        }
        if let Some(r) = self.climb_rate.filter(|r| *r != 0.0) {
            self.axes[3].target = if r > 0.0 {
                lim.alt_max_m.max(lim.alt_min_m)
            } else {
                lim.alt_min_m
            };
            axis_lims[3] = rate_limits(r, &lim.axes[3]);
        }
        for (ax, l) in self.axes.iter_mut().zip(axis_lims.iter()) {
            ax.step(dt_s, l);
        }
        let y = &mut self.axes[2];
        if y.x > PI || y.x <= -PI {
            let shift = y.x - wrap_pi(y.x);
            y.x -= shift;
            y.target -= shift;
        }
        self.reference()
    }

    /// Every axis at rest on its target within `tol`.
    pub fn is_settled(&self, tol: f64) -> bool {
        self.axes.iter().all(|a| a.is_settled(tol))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(ax: &mut Axis, lim: &AxisLimits, dt: f64, steps: usize) -> Vec<(f64, f64, f64, f64)> {
        (0..steps)
            .map(|_| {
                let j = ax.step(dt, lim);
                (ax.x, ax.v, ax.a, j)
            })
            .collect()
    }

    #[test]
    fn brake_displacement_matches_simulated_braking() {
        let lim = AxisLimits {
            vel_pos_max: 2.0,
            vel_neg_max: 1.0,
            acc_pos_max: 1.5,
            acc_neg_max: 0.7,
            jerk_max: 3.0,
        };
        for &(v, a) in &[
            (1.0, 0.0),
            (1.5, 1.0),
            (0.2, -0.5),
            (-0.8, 0.3),
            (-0.1, -1.2),
            (0.0, 0.6),
            (1.9, -0.69),
        ] {
            // Brake by simulation with a tiny step: same profile, phases resolved by the dt.
            let predicted = brake_displacement(v, a, &lim);
            let mut ax = Axis::moving(0.0, v, a);
            ax.target = predicted;
            let traj = run(&mut ax, &lim, 1e-4, 200_000);
            let (x, vf, af, _) = *traj.last().unwrap();
            assert!(
                (x - predicted).abs() < 1e-6,
                "v={v} a={a}: ended at {x}, predicted {predicted}"
            );
            assert!(vf.abs() < 1e-9 && af.abs() < 1e-9);
        }
    }

    #[test]
    fn wrap_and_align() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-15);
        assert!((align_yaw(-3.1, 3.1) - (TAU - 3.1)).abs() < 1e-12);
    }

    #[test]
    fn tilt_limit_scales_both_axes_to_the_combined_limit() {
        let (r, p, c) = limit_tilt(0.5, 0.5, 0.6);
        assert!(c);
        let tilt = (r.cos() * p.cos()).acos();
        assert!((tilt - 0.6).abs() < 1e-9 && (r - p).abs() < 1e-12);
        assert_eq!(limit_tilt(0.2, -0.3, 0.6), (0.2, -0.3, false));
        let (r, p, c) = limit_tilt(2.0, 0.0, 0.6);
        assert!(c && (r - 0.6).abs() < 1e-12 && p == 0.0);
    }

    #[test]
    fn quaternion_to_euler_matches_nalgebra() {
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.2, 2.9);
        let c = q.coords; // (i, j, k, w)
        let (r, p, y) =
            euler_from_quaternion([c.w * 3.0, c.x * 3.0, c.y * 3.0, c.z * 3.0]).unwrap();
        assert!((r - 0.1).abs() < 1e-12 && (p + 0.2).abs() < 1e-12 && (y - 2.9).abs() < 1e-12);
        assert_eq!(
            euler_from_quaternion([0.0; 4]),
            Err(SetpointError::DegenerateQuaternion)
        );
        assert_eq!(
            euler_from_quaternion([f64::NAN, 0.0, 0.0, 1.0]),
            Err(SetpointError::NonFinite("attitude quaternion"))
        );
    }
}
