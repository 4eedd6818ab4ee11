//! The outer position loop: a horizontal NED position reference (with its derivatives up to the
//! fourth) and the measured horizontal position and velocity in, the roll and pitch references
//! (φd, θd) with their exact first and second derivatives out — what the inner law of
//! eqs. (25)–(26) needs as the first two entries of ξ1d, ξ̇1d, ξ̈1d. The altitude channel keeps
//! the thrust: the loop only tilts the thrust vector, and takes the altitude reference's
//! acceleration (and its derivatives) into the tilt so that the vertical specific force the
//! h-loop asks for is what it gets.
//!
//! Per step (`docs/math.md`, "The outer position loop"):
//!
//! 1. **Feedback** (cascaded P–P, PD when unsaturated): the velocity command
//!    v_c = v_r + sat(k_p (p_r − p), V_fb), the acceleration command
//!    u = sat(k_v (v_c − v), A_fb), each `sat` a radial clamp on the NE disc.
//! 2. **Command filter** (command-filtered backstepping, Farrell, Polycarpou, Sharma, Dong 2009):
//!    u passes through a critically damped second-order filter per axis,
//!    ü_f = ω² (u − u_f) − 2 ω u̇_f, integrated exactly with u held over the step. Its state gives
//!    u_f and u̇_f and its right-hand side ü_f, consistent derivatives with ü_f continuous
//!    whenever u is. The filter's impulse response ω² t e^{−ωt} is non-negative, so started at
//!    rest inside the disc |u| ≤ A_fb it stays inside (its output is a convex combination of
//!    past inputs).
//! 3. **Feedforward** of the reference's acceleration, jerk and snap, unfiltered (no lag):
//!    a = a_r + u_f, ȧ = j_r + u̇_f, ä = s_r + ü_f.
//! 4. **Exact inverse of the thrust direction** at the reference yaw ψd, with the vertical
//!    specific force w = g + ḧd: in the yaw frame a_fwd = cos ψ a_n + sin ψ a_e,
//!    a_rgt = −sin ψ a_n + cos ψ a_e, and θd = atan(−a_fwd / w), φd = atan(a_rgt cos θd / w).
//!    Then tan(tilt) = |a| / w exactly (cos φd cos θd = w / √(w² + |a|²)). The derivatives come
//!    from the same formula evaluated on second-order jets (forward-mode differentiation, exact
//!    to rounding), so ξ̇1d, ξ̈1d are the true derivatives of ξ1d.
//! 5. **Tilt limit**: if |a| > w tan(tilt_max) the acceleration jet is projected radially onto
//!    that circle (value continuous; the flag [`PositionOutput::tilt_limited`] says the
//!    derivatives are those of the projected curve). With the reference's acceleration below
//!    `A_ref` and `A_ref + A_fb ≤ (g − ḧd) tan(tilt_max)`, the projection never acts.
//!
//! Pure: no allocation, no clock; time enters as the fixed period given to [`PositionLoop::new`].

use std::fmt;

/// A value with its first and second time derivatives: forward-mode differentiation to second
/// order (the chain rule through sin, cos, atan, sqrt and division, exactly).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet {
    /// Value.
    pub v: f64,
    /// First time derivative.
    pub d: f64,
    /// Second time derivative.
    pub dd: f64,
}

impl Jet {
    /// A jet from its three parts.
    pub const fn new(v: f64, d: f64, dd: f64) -> Self {
        Self { v, d, dd }
    }

    /// A constant.
    pub const fn constant(v: f64) -> Self {
        Self { v, d: 0.0, dd: 0.0 }
    }

    fn is_finite(&self) -> bool {
        self.v.is_finite() & self.d.is_finite() & self.dd.is_finite()
    }

    fn add(self, o: Jet) -> Jet {
        Jet::new(self.v + o.v, self.d + o.d, self.dd + o.dd)
    }

    fn scale(self, k: f64) -> Jet {
        Jet::new(k * self.v, k * self.d, k * self.dd)
    }

    fn neg(self) -> Jet {
        self.scale(-1.0)
    }

    fn mul(self, o: Jet) -> Jet {
        Jet::new(
            self.v * o.v,
            self.d * o.v + self.v * o.d,
            self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        )
    }

    /// g(self) for a function with g(x), g'(x), g''(x) given: (g∘x)'' = g'' ẋ² + g' ẍ.
    fn compose(self, g: f64, g1: f64, g2: f64) -> Jet {
        Jet::new(g, g1 * self.d, g2 * self.d * self.d + g1 * self.dd)
    }

    fn recip(self) -> Jet {
        let r = 1.0 / self.v;
        self.compose(r, -r * r, 2.0 * r * r * r)
    }

    fn div(self, o: Jet) -> Jet {
        self.mul(o.recip())
    }

    fn sin_cos(self) -> (Jet, Jet) {
        let (s, c) = self.v.sin_cos();
        (self.compose(s, c, -s), self.compose(c, -s, -c))
    }

    fn atan(self) -> Jet {
        let q = 1.0 / (1.0 + self.v * self.v);
        self.compose(self.v.atan(), q, -2.0 * self.v * q * q)
    }

    fn sqrt(self) -> Jet {
        let r = self.v.sqrt();
        self.compose(r, 0.5 / r, -0.25 / (r * self.v))
    }
}

/// A horizontal reference in NED: position and its first four time derivatives, north then
/// east. Snap (the fourth derivative) is needed because the tilt follows the acceleration, and
/// the inner law needs the tilt's second derivative.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HorizontalReference {
    /// Position (north, east) [m].
    pub pos_ne_m: [f64; 2],
    /// Velocity [m/s].
    pub vel_ne_m_s: [f64; 2],
    /// Acceleration [m/s²].
    pub acc_ne_m_s2: [f64; 2],
    /// Jerk [m/s³].
    pub jerk_ne_m_s3: [f64; 2],
    /// Snap [m/s⁴].
    pub snap_ne_m_s4: [f64; 2],
}

impl HorizontalReference {
    /// Holds `pos_ne_m` with zero derivatives.
    pub fn hold(pos_ne_m: [f64; 2]) -> Self {
        Self {
            pos_ne_m,
            ..Self::default()
        }
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        [
            self.pos_ne_m,
            self.vel_ne_m_s,
            self.acc_ne_m_s2,
            self.jerk_ne_m_s3,
            self.snap_ne_m_s4,
        ]
        .iter()
        .all(|p| p[0].is_finite() & p[1].is_finite())
    }
}

/// The measured horizontal state in NED.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HorizontalState {
    /// Position (north, east) [m].
    pub pos_ne_m: [f64; 2],
    /// Velocity (north, east) [m/s].
    pub vel_ne_m_s: [f64; 2],
}

/// What the altitude and yaw channels ask for this step, as jets: ψd (rad) and the altitude
/// reference's acceleration ḧd with its two derivatives (m/s², up positive).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OtherAxes {
    /// ψd, ψ̇d, ψ̈d [rad, rad/s, rad/s²].
    pub yaw_rad: Jet,
    /// ḧd, h⃛d, h⁗d [m/s², m/s³, m/s⁴].
    pub h_acc_m_s2: Jet,
}

/// Gains and limits of the position loop (all finite and > 0; [`PositionConfig::validate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionConfig {
    /// Position gain k_p: velocity correction per metre of error [1/s].
    pub k_pos_1_s: f64,
    /// Velocity gain k_v: acceleration per m/s of velocity error [1/s].
    pub k_vel_1_s: f64,
    /// Command-filter natural frequency ω (critically damped) [rad/s].
    pub filter_omega_rad_s: f64,
    /// Largest velocity correction |k_p e_p| [m/s].
    pub vel_correction_max_m_s: f64,
    /// Largest feedback acceleration |u| [m/s²].
    pub accel_feedback_max_m_s2: f64,
    /// Largest tilt acos(cos φd cos θd) [rad], below 60°.
    pub tilt_max_rad: f64,
    /// Gravitational acceleration g [m/s²].
    pub gravity_m_s2: f64,
}

impl Default for PositionConfig {
    /// Gains chosen against the paper's inner loop (K1 = K2 = 2, inner error poles −2 ± j):
    /// k_p = 1 /s, k_v = 2 /s put the outer poles at −1 ± j without the filter (half the
    /// inner loop's rate); with the ω = 10 rad/s filter the linearised loop's roots are
    /// −1.29 ± 1.50j, −3.74 and −13.68 (`docs/math.md`). Limits: 2 m/s velocity correction,
    /// 3 m/s² feedback acceleration, 35° tilt, g = 9.81 m/s².
    fn default() -> Self {
        Self {
            k_pos_1_s: 1.0,
            k_vel_1_s: 2.0,
            filter_omega_rad_s: 10.0,
            vel_correction_max_m_s: 2.0,
            accel_feedback_max_m_s2: 3.0,
            tilt_max_rad: 35f64.to_radians(),
            gravity_m_s2: 9.81,
        }
    }
}

/// Largest tilt limit accepted, 60° (the scenario envelope of Assumption 2).
pub const MAX_TILT_LIMIT_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// Smallest vertical specific force used in the tilt map, as a fraction of g: a reference
/// asking to fall faster than half of g is clamped there (the tilt map divides by it).
pub const MIN_VERTICAL_SPECIFIC_FORCE_G: f64 = 0.5;

/// Largest |position error| and |velocity error| component fed to the gains [m, m/s]: beyond
/// this the error only sets the direction (keeps the arithmetic finite for any finite input).
const ERROR_CLAMP: f64 = 1e9;

/// Largest |acceleration|, |jerk| and |snap| component of the reference's feedforward
/// [m/s², m/s³, m/s⁴]: far beyond any vehicle (the tilt limit binds long before); keeps the
/// chain rule finite for any finite input.
pub const FEEDFORWARD_CLAMP: f64 = 1e4;

/// Why a [`PositionConfig`] was refused: the field and the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionConfigError {
    /// The field name.
    pub field: &'static str,
    /// Why.
    pub reason: String,
}

impl fmt::Display for PositionConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl std::error::Error for PositionConfigError {}

impl PositionConfig {
    /// Checks every field (finite, > 0, tilt limit below 60°) for a loop period `dt_s`: the
    /// filter must also be resolved by the loop (ω dt ≤ 0.5).
    pub fn validate(&self, dt_s: f64) -> Result<(), PositionConfigError> {
        let fields = [
            ("k_pos_1_s", self.k_pos_1_s),
            ("k_vel_1_s", self.k_vel_1_s),
            ("filter_omega_rad_s", self.filter_omega_rad_s),
            ("vel_correction_max_m_s", self.vel_correction_max_m_s),
            ("accel_feedback_max_m_s2", self.accel_feedback_max_m_s2),
            ("tilt_max_rad", self.tilt_max_rad),
            ("gravity_m_s2", self.gravity_m_s2),
        ];
        for (field, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(PositionConfigError {
                    field,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        if self.tilt_max_rad >= MAX_TILT_LIMIT_RAD {
            return Err(PositionConfigError {
                field: "tilt_max_rad",
                reason: format!(
                    "must be below 60° ({MAX_TILT_LIMIT_RAD:.4} rad), got {}",
                    self.tilt_max_rad
                ),
            });
        }
        if !(dt_s.is_finite() && dt_s > 0.0) || self.filter_omega_rad_s * dt_s > 0.5 {
            return Err(PositionConfigError {
                field: "filter_omega_rad_s",
                reason: format!(
                    "ω dt must be ≤ 0.5 for the loop to resolve the filter, got ω = {} rad/s at dt = {dt_s} s",
                    self.filter_omega_rad_s
                ),
            });
        }
        Ok(())
    }

    /// The linearised closed loop's characteristic polynomial per horizontal axis, with a
    /// perfect inner loop (the vehicle's acceleration is the filter's output):
    /// s²(s + ω)² + ω² k_v (s + k_p), coefficients from s⁴ down to s⁰.
    pub fn characteristic_polynomial(&self) -> [f64; 5] {
        let (w, kv, kp) = (self.filter_omega_rad_s, self.k_vel_1_s, self.k_pos_1_s);
        [1.0, 2.0 * w, w * w, w * w * kv, w * w * kv * kp]
    }
}

/// Roll and pitch references with their derivatives, and what the loop did to get them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionOutput {
    /// φd, φ̇d, φ̈d [rad, rad/s, rad/s²].
    pub roll_rad: Jet,
    /// θd, θ̇d, θ̈d [rad, rad/s, rad/s²].
    pub pitch_rad: Jet,
    /// The horizontal acceleration the tilt asks for (north, east), after the tilt limit
    /// [m/s²].
    pub accel_ne_m_s2: [f64; 2],
    /// The tilt acos(cos φd cos θd) [rad].
    pub tilt_rad: f64,
    /// The feedback acceleration command u before the filter (north, east) [m/s²].
    pub feedback_ne_m_s2: [f64; 2],
    /// The acceleration was projected onto the tilt limit this step.
    pub tilt_limited: bool,
    /// An input was not finite: the step was refused and the previous output is held.
    pub input_rejected: bool,
}

impl PositionOutput {
    /// Writes φd, θd and their derivatives into the first two axes of an inner-loop reference.
    pub fn apply(&self, reference: &mut dobc::Reference) {
        for (i, j) in [self.roll_rad, self.pitch_rad].into_iter().enumerate() {
            reference.pos[i] = j.v;
            reference.vel[i] = j.d;
            reference.acc[i] = j.dd;
        }
    }
}

/// The position loop: configuration, period and the command filter's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionLoop {
    config: PositionConfig,
    dt_s: f64,
    /// Filter state per axis: u_f, u̇_f.
    filt: [[f64; 2]; 2],
    /// exp-related constants of the exact filter step: e^{−ω dt}.
    decay: f64,
    last: PositionOutput,
}

/// Radial clamp of a 2-vector to radius `r` (r > 0).
fn clamp_disc(v: [f64; 2], r: f64) -> [f64; 2] {
    let n = v[0].hypot(v[1]);
    if n > r {
        [v[0] * (r / n), v[1] * (r / n)]
    } else {
        v
    }
}

impl PositionLoop {
    /// A loop with `config` at period `dt_s`, filter at rest (u_f = u̇_f = 0).
    pub fn new(config: PositionConfig, dt_s: f64) -> Result<Self, PositionConfigError> {
        config.validate(dt_s)?;
        Ok(Self {
            config,
            dt_s,
            filt: [[0.0; 2]; 2],
            decay: (-config.filter_omega_rad_s * dt_s).exp(),
            last: PositionOutput::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PositionConfig {
        &self.config
    }

    /// The last output.
    pub fn last(&self) -> &PositionOutput {
        &self.last
    }

    /// Puts the command filter at rest at the horizontal acceleration that the attitude
    /// (φ, θ) gives at yaw ψ with vertical specific force `w_m_s2` (the exact inverse of step 4:
    /// a_fwd = −w tan θ, a_rgt = w tan φ / cos θ, rotated to NE): a loop taking over from an
    /// attitude reference starts at that attitude, so φd and θd do not jump. Non-finite inputs
    /// put it at rest at zero.
    pub fn seed_from_attitude(&mut self, roll_rad: f64, pitch_rad: f64, yaw_rad: f64, w_m_s2: f64) {
        let a_fwd = -w_m_s2 * pitch_rad.tan();
        let a_rgt = w_m_s2 * roll_rad.tan() / pitch_rad.cos();
        let (s, c) = yaw_rad.sin_cos();
        let a = [c * a_fwd - s * a_rgt, s * a_fwd + c * a_rgt];
        let a = if a.iter().all(|v| v.is_finite()) {
            clamp_disc(a, FEEDFORWARD_CLAMP)
        } else {
            [0.0; 2]
        };
        self.filt = [[a[0], 0.0], [a[1], 0.0]];
    }

    /// One step at the sample: the reference, the measured state and the other axes' jets in,
    /// φd and θd with their derivatives out. The command filter then advances by one period
    /// with this step's command held.
    pub fn step(
        &mut self,
        reference: &HorizontalReference,
        state: &HorizontalState,
        other: &OtherAxes,
    ) -> PositionOutput {
        let finite = reference.is_finite()
            && state
                .pos_ne_m
                .iter()
                .chain(&state.vel_ne_m_s)
                .all(|v| v.is_finite())
            && other.yaw_rad.is_finite()
            && other.h_acc_m_s2.is_finite();
        if !finite {
            self.last.input_rejected = true;
            return self.last;
        }
        let c = self.config;
        // 1. Feedback, cascaded P–P with radial limits.
        let corr = [0, 1].map(|i| {
            let e = (reference.pos_ne_m[i] - state.pos_ne_m[i]).clamp(-ERROR_CLAMP, ERROR_CLAMP);
            c.k_pos_1_s * e
        });
        let corr = clamp_disc(corr, c.vel_correction_max_m_s);
        let u = [0, 1].map(|i| {
            let ev = (reference.vel_ne_m_s[i] + corr[i] - state.vel_ne_m_s[i])
                .clamp(-ERROR_CLAMP, ERROR_CLAMP);
            c.k_vel_1_s * ev
        });
        let u = clamp_disc(u, c.accel_feedback_max_m_s2);
        // 2.–3. Filter output plus feedforward, as jets per axis.
        let w2 = c.filter_omega_rad_s * c.filter_omega_rad_s;
        let two_w = 2.0 * c.filter_omega_rad_s;
        let mut acc = [Jet::default(); 2];
        for i in 0..2 {
            let [x, v] = self.filt[i];
            let a = w2 * (u[i] - x) - two_w * v;
            let ff = |r: f64| r.clamp(-FEEDFORWARD_CLAMP, FEEDFORWARD_CLAMP);
            acc[i] = Jet::new(
                ff(reference.acc_ne_m_s2[i]) + x,
                ff(reference.jerk_ne_m_s3[i]) + v,
                ff(reference.snap_ne_m_s4[i]) + a,
            );
        }
        // 4.–5. Tilt limit and the exact inverse of the thrust direction.
        let g = c.gravity_m_s2;
        let mut w = other.h_acc_m_s2.add(Jet::constant(g));
        if w.v < MIN_VERTICAL_SPECIFIC_FORCE_G * g {
            w = Jet::constant(MIN_VERTICAL_SPECIFIC_FORCE_G * g);
        }
        let tan_max = c.tilt_max_rad.tan();
        let norm2 = acc[0].mul(acc[0]).add(acc[1].mul(acc[1]));
        let limit = w.scale(tan_max);
        let tilt_limited = norm2.v > limit.v * limit.v;
        if tilt_limited {
            let k = limit.div(norm2.sqrt());
            acc = [acc[0].mul(k), acc[1].mul(k)];
        }
        let (s, co) = other.yaw_rad.sin_cos();
        let a_fwd = co.mul(acc[0]).add(s.mul(acc[1]));
        let a_rgt = s.neg().mul(acc[0]).add(co.mul(acc[1]));
        let pitch = a_fwd.neg().div(w).atan();
        let (_, cos_pitch) = pitch.sin_cos();
        let roll = a_rgt.mul(cos_pitch).div(w).atan();
        let tilt_rad = (acc[0].v.hypot(acc[1].v) / w.v).atan();
        // Advance the filter exactly over dt with u held (critically damped, e = x − u):
        // e(t) = (e0 + (v0 + ω e0) t) e^{−ωt}, ė(t) = (v0 − ω (v0 + ω e0) t) e^{−ωt}.
        let (om, dt, decay) = (c.filter_omega_rad_s, self.dt_s, self.decay);
        for (f, ui) in self.filt.iter_mut().zip(u) {
            let [x, v] = *f;
            let e0 = x - ui;
            let c2 = v + om * e0;
            *f = [ui + (e0 + c2 * dt) * decay, (v - om * c2 * dt) * decay];
        }
        self.last = PositionOutput {
            roll_rad: roll,
            pitch_rad: pitch,
            accel_ne_m_s2: [acc[0].v, acc[1].v],
            tilt_rad,
            feedback_ne_m_s2: u,
            tilt_limited,
            input_rejected: false,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central differences of a jet-valued function of t agree with its d and dd.
    fn check_jet(f: impl Fn(f64) -> Jet, t: f64) {
        let h = 1e-4;
        let (m, z, p) = (f(t - h), f(t), f(t + h));
        // O(h²) truncation times the third derivative (< 100 here) plus rounding / h².
        assert!(((p.v - m.v) / (2.0 * h) - z.d).abs() < 1e-6, "d at {t}");
        assert!(((p.d - m.d) / (2.0 * h) - z.dd).abs() < 1e-6, "dd at {t}");
        assert!(
            ((p.v - 2.0 * z.v + m.v) / (h * h) - z.dd).abs() < 1e-4,
            "dd2 at {t}"
        );
    }

    #[test]
    fn jet_chain_rule_matches_finite_differences() {
        let x = |t: f64| Jet::new(t.sin() + 2.0, t.cos(), -t.sin());
        let y = |t: f64| Jet::new(0.3 * t * t, 0.6 * t, 0.6);
        for &t in &[0.2, 0.9, 1.7] {
            check_jet(|t| x(t).mul(y(t)), t);
            check_jet(|t| y(t).div(x(t)), t);
            check_jet(|t| y(t).atan(), t);
            check_jet(|t| x(t).sqrt(), t);
            check_jet(|t| x(t).sin_cos().0.add(y(t).sin_cos().1), t);
        }
    }
}
