//! C² references ξ1d(t) with exact first and second derivatives, as the composite law
//! (eqs. 25–26) needs them: ξ1d, ξ̇1d and ξ̈1d.
//!
//! Each axis (φ, θ, ψ, h) is a sum of [`Term`]s; a term is an amplitude times a product of
//! optional factors — a sine, a cosine and a quintic smoothstep — so a term with no factor is
//! a constant. Derivatives follow from the product rule, exactly (no finite differences).
//! The terms are stored once, when the scenario is loaded; [`Trajectory::eval`] does not
//! allocate.

use dobc::kinematics::smoothstep5;
use dobc::{Reference, Vec4};

/// A value with its first and second time derivatives.
type Jet = (f64, f64, f64);

/// Product rule for second-order jets: (ab)' = a'b + ab', (ab)'' = a''b + 2a'b' + ab''.
fn mul(a: Jet, b: Jet) -> Jet {
    (
        a.0 * b.0,
        a.1 * b.0 + a.0 * b.1,
        a.2 * b.0 + 2.0 * a.1 * b.1 + a.0 * b.2,
    )
}

/// A sinusoidal factor, `sin(ω (t − start) + phase)` or `cos(ω (t − start) + phase)`.
///
/// The shift by `start_s` only moves the phase: the factor is not zero before `start_s`
/// (multiply by a [`SmoothStep`] to fade it in).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonic {
    /// Angular frequency ω [rad/s].
    pub omega_rad_s: f64,
    /// Time origin of the phase [s].
    pub start_s: f64,
    /// Phase at `t = start_s` [rad].
    pub phase_rad: f64,
}

impl Harmonic {
    /// `sin(ω t)`-type factor with start 0 and phase 0.
    pub fn new(omega_rad_s: f64) -> Self {
        Self {
            omega_rad_s,
            start_s: 0.0,
            phase_rad: 0.0,
        }
    }

    fn argument(&self, t_s: f64) -> f64 {
        self.omega_rad_s * (t_s - self.start_s) + self.phase_rad
    }

    /// `sin(·)` and its two derivatives at `t_s`.
    pub fn sin_jet(&self, t_s: f64) -> (f64, f64, f64) {
        let (s, c) = self.argument(t_s).sin_cos();
        let w = self.omega_rad_s;
        (s, w * c, -w * w * s)
    }

    /// `sin(·)` and its first four derivatives at `t_s`.
    pub fn sin_jet4(&self, t_s: f64) -> Jet4 {
        let (s, c) = self.argument(t_s).sin_cos();
        let w = self.omega_rad_s;
        let (w2, w3) = (w * w, w * w * w);
        [s, w * c, -w2 * s, -w3 * c, w2 * w2 * s]
    }

    /// `cos(·)` and its first four derivatives at `t_s`.
    pub fn cos_jet4(&self, t_s: f64) -> Jet4 {
        let (s, c) = self.argument(t_s).sin_cos();
        let w = self.omega_rad_s;
        let (w2, w3) = (w * w, w * w * w);
        [c, -w * s, -w2 * c, w3 * s, w2 * w2 * c]
    }

    /// `cos(·)` and its two derivatives at `t_s`.
    pub fn cos_jet(&self, t_s: f64) -> (f64, f64, f64) {
        let (s, c) = self.argument(t_s).sin_cos();
        let w = self.omega_rad_s;
        (c, -w * s, -w * w * c)
    }
}

/// A quintic smoothstep factor `s5((t − start) / duration)`: 0 before `start_s`, 1 after
/// `start_s + duration_s`, C² in between ([`dobc::kinematics::smoothstep5`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothStep {
    /// Time the step begins to rise [s].
    pub start_s: f64,
    /// Rise time [s], > 0.
    pub duration_s: f64,
}

impl SmoothStep {
    /// The factor and its two time derivatives at `t_s` (chain rule: d/dt = (1/duration) d/dx).
    pub fn jet(&self, t_s: f64) -> (f64, f64, f64) {
        let inv = 1.0 / self.duration_s;
        let (s, ds, dds) = smoothstep5((t_s - self.start_s) * inv);
        (s, ds * inv, dds * inv * inv)
    }
}

impl SmoothStep {
    /// The factor and its first four time derivatives at `t_s`. The quintic's third and fourth
    /// derivatives (60 − 360x + 360x², −360 + 720x inside, 0 outside) step at both ends: a
    /// smoothstep is C² only, which is why horizontal position terms refuse it.
    pub fn jet4(&self, t_s: f64) -> Jet4 {
        let inv = 1.0 / self.duration_s;
        let x = (t_s - self.start_s) * inv;
        let (s, ds, dds) = smoothstep5(x);
        let (d3, d4) = if (0.0..1.0).contains(&x) {
            (60.0 - 360.0 * x + 360.0 * x * x, -360.0 + 720.0 * x)
        } else {
            (0.0, 0.0)
        };
        let inv2 = inv * inv;
        [s, ds * inv, dds * inv2, d3 * inv2 * inv, d4 * inv2 * inv2]
    }
}

/// A value with its first four time derivatives.
pub type Jet4 = [f64; 5];

/// Leibniz rule to fourth order: (ab)⁽ⁿ⁾ = Σₖ C(n, k) a⁽ᵏ⁾ b⁽ⁿ⁻ᵏ⁾.
fn mul4(a: Jet4, b: Jet4) -> Jet4 {
    const C: [[f64; 5]; 5] = [
        [1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0],
    ];
    let mut out = [0.0; 5];
    for (n, o) in out.iter_mut().enumerate() {
        for k in 0..=n {
            *o += C[n][k] * a[k] * b[n - k];
        }
    }
    out
}

/// One term of an axis: `amp × [sin] × [cos] × [smoothstep]`, each factor optional.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// Amplitude, in the axis' unit (rad for angles, m for h).
    pub amp: f64,
    /// Optional sine factor.
    pub sin: Option<Harmonic>,
    /// Optional cosine factor.
    pub cos: Option<Harmonic>,
    /// Optional smoothstep factor.
    pub smoothstep: Option<SmoothStep>,
}

impl Term {
    /// A constant term.
    pub fn constant(amp: f64) -> Self {
        Self {
            amp,
            sin: None,
            cos: None,
            smoothstep: None,
        }
    }

    /// True when the term has no factor (a constant).
    pub fn is_constant(&self) -> bool {
        self.sin.is_none() && self.cos.is_none() && self.smoothstep.is_none()
    }

    /// Value, first and second time derivative at `t_s`, by the product rule.
    pub fn jet(&self, t_s: f64) -> (f64, f64, f64) {
        let mut j: Jet = (self.amp, 0.0, 0.0);
        if let Some(h) = &self.sin {
            j = mul(j, h.sin_jet(t_s));
        }
        if let Some(h) = &self.cos {
            j = mul(j, h.cos_jet(t_s));
        }
        if let Some(s) = &self.smoothstep {
            j = mul(j, s.jet(t_s));
        }
        j
    }
}

impl Term {
    /// Value and first four time derivatives at `t_s`, by the Leibniz rule.
    pub fn jet4(&self, t_s: f64) -> Jet4 {
        let mut j: Jet4 = [self.amp, 0.0, 0.0, 0.0, 0.0];
        if let Some(h) = &self.sin {
            j = mul4(j, h.sin_jet4(t_s));
        }
        if let Some(h) = &self.cos {
            j = mul4(j, h.cos_jet4(t_s));
        }
        if let Some(s) = &self.smoothstep {
            j = mul4(j, s.jet4(t_s));
        }
        j
    }
}

/// The sum of an axis' terms and its first four derivatives at `t_s`. Allocation-free.
pub fn sum_jet4(terms: &[Term], t_s: f64) -> Jet4 {
    let mut out = [0.0; 5];
    for term in terms {
        for (o, v) in out.iter_mut().zip(term.jet4(t_s)) {
            *o += v;
        }
    }
    out
}

/// A horizontal position reference (north, east) in NED, each axis a sum of [`Term`]s: the
/// position loop's input, with derivatives up to the fourth (its tilt's second derivative
/// needs the snap). [`crate::Scenario`] refuses smoothstep factors here (C² only).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HorizontalTrajectory {
    axes: [Vec<Term>; 2],
}

impl HorizontalTrajectory {
    /// From the terms of the north (x) and east (y) axes.
    pub fn new(axes: [Vec<Term>; 2]) -> Self {
        Self { axes }
    }

    /// The terms of axis `axis` (0 = north, 1 = east).
    ///
    /// # Panics
    /// If `axis > 1`.
    pub fn terms(&self, axis: usize) -> &[Term] {
        &self.axes[axis]
    }

    /// The reference at `t_s`. Allocation-free.
    pub fn eval(&self, t_s: f64) -> fcs::position::HorizontalReference {
        let [n, e] = [sum_jet4(&self.axes[0], t_s), sum_jet4(&self.axes[1], t_s)];
        fcs::position::HorizontalReference {
            pos_ne_m: [n[0], e[0]],
            vel_ne_m_s: [n[1], e[1]],
            acc_ne_m_s2: [n[2], e[2]],
            jerk_ne_m_s3: [n[3], e[3]],
            snap_ne_m_s4: [n[4], e[4]],
        }
    }

    /// An upper bound on the horizontal acceleration's magnitude over all time,
    /// Σ |amp| (Σ ω)² over the terms of both axes (a product of harmonics is one harmonic
    /// per frequency sum; constants contribute nothing).
    pub fn accel_bound_m_s2(&self) -> f64 {
        self.axes
            .iter()
            .flatten()
            .map(|t| {
                let w = t.sin.map_or(0.0, |h| h.omega_rad_s.abs())
                    + t.cos.map_or(0.0, |h| h.omega_rad_s.abs());
                t.amp.abs() * w * w
            })
            .sum()
    }
}

/// The four-axis reference ξ1d = (φd, θd, ψd, hd), each a sum of [`Term`]s.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    axes: [Vec<Term>; 4],
}

impl Trajectory {
    /// A trajectory from the terms of each axis, in (φ, θ, ψ, h) order. An empty axis is
    /// identically 0. The terms are taken as given; [`crate::Scenario`] validates them
    /// (finite, smoothstep durations > 0, tilt inside the envelope) when it loads a file.
    pub fn new(axes: [Vec<Term>; 4]) -> Self {
        Self { axes }
    }

    /// Holds `pos` with zero derivatives.
    pub fn hold(pos: Vec4) -> Self {
        Self::new([0, 1, 2, 3].map(|i| vec![Term::constant(pos[i])]))
    }

    /// The terms of axis `axis` (0 = φ, 1 = θ, 2 = ψ, 3 = h).
    ///
    /// # Panics
    /// If `axis > 3`.
    pub fn terms(&self, axis: usize) -> &[Term] {
        &self.axes[axis]
    }

    /// Axis `axis` and its first four derivatives at `t_s` (for the altitude's ḧd, h⃛d, h⁗d
    /// that the position loop's tilt map needs). Allocation-free.
    pub fn jet4(&self, axis: usize, t_s: f64) -> Jet4 {
        sum_jet4(&self.axes[axis], t_s)
    }

    /// ξ1d, ξ̇1d, ξ̈1d at `t_s`. Allocation-free.
    pub fn eval(&self, t_s: f64) -> Reference {
        let mut r = Reference::default();
        for (i, terms) in self.axes.iter().enumerate() {
            for term in terms {
                let (v, d, dd) = term.jet(t_s);
                r.pos[i] += v;
                r.vel[i] += d;
                r.acc[i] += dd;
            }
        }
        r
    }

    /// An upper bound on |ξ1d| of axis `axis` over all time: the constant terms add up
    /// exactly, every other term is bounded by |amp| (|sin|, |cos|, s5 ≤ 1).
    pub fn abs_bound(&self, axis: usize) -> f64 {
        let terms = &self.axes[axis];
        let constant: f64 = terms
            .iter()
            .filter(|t| t.is_constant())
            .map(|t| t.amp)
            .sum();
        let varying: f64 = terms
            .iter()
            .filter(|t| !t.is_constant())
            .map(|t| t.amp.abs())
            .sum();
        constant.abs() + varying
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_rule_matches_finite_differences_on_a_three_factor_term() {
        let term = Term {
            amp: 0.7,
            sin: Some(Harmonic {
                omega_rad_s: 1.3,
                start_s: 0.4,
                phase_rad: 0.2,
            }),
            cos: Some(Harmonic {
                omega_rad_s: 0.6,
                start_s: -1.0,
                phase_rad: 1.1,
            }),
            smoothstep: Some(SmoothStep {
                start_s: 0.5,
                duration_s: 2.0,
            }),
        };
        let h = 1e-5;
        for &t in &[0.7, 1.2, 1.9, 2.4] {
            let (_, d, dd) = term.jet(t);
            let (vp, dp, _) = term.jet(t + h);
            let (vm, dm, _) = term.jet(t - h);
            // Central differences: error O(h²) ≈ 1e-10 times the third derivative (< 10 here).
            assert!(((vp - vm) / (2.0 * h) - d).abs() < 1e-8, "t = {t}");
            assert!(((dp - dm) / (2.0 * h) - dd).abs() < 1e-8, "t = {t}");
        }
    }

    #[test]
    fn jet4_agrees_with_jet_and_with_finite_differences() {
        let term = Term {
            amp: 0.7,
            sin: Some(Harmonic {
                omega_rad_s: 1.3,
                start_s: 0.4,
                phase_rad: 0.2,
            }),
            cos: Some(Harmonic::new(0.6)),
            smoothstep: Some(SmoothStep {
                start_s: 0.5,
                duration_s: 2.0,
            }),
        };
        let h = 1e-4;
        for &t in &[0.7, 1.2, 1.9, 2.4, 3.0] {
            let j = term.jet4(t);
            let (v, d, dd) = term.jet(t);
            assert!((j[0] - v).abs() < 1e-15 && (j[1] - d).abs() < 1e-14);
            assert!((j[2] - dd).abs() < 1e-13);
            let (p, m) = (term.jet4(t + h), term.jet4(t - h));
            // Central differences, O(h²) times the next derivative (< 100): < 1e-6.
            assert!(((p[2] - m[2]) / (2.0 * h) - j[3]).abs() < 1e-6, "t = {t}");
            assert!(((p[3] - m[3]) / (2.0 * h) - j[4]).abs() < 1e-6, "t = {t}");
        }
    }

    #[test]
    fn term_without_factors_is_a_constant_with_zero_derivatives() {
        assert_eq!(Term::constant(2.5).jet(3.0), (2.5, 0.0, 0.0));
        let r = Trajectory::hold(Vec4::new(0.1, 0.2, 0.3, 5.0)).eval(7.0);
        assert_eq!(r.pos, Vec4::new(0.1, 0.2, 0.3, 5.0));
        assert_eq!(r.vel, Vec4::zeros());
        assert_eq!(r.acc, Vec4::zeros());
    }

    #[test]
    fn abs_bound_adds_constants_exactly_and_varying_terms_by_magnitude() {
        let mut theta = vec![Term::constant(0.05), Term::constant(-0.01)];
        theta.push(Term {
            cos: Some(Harmonic::new(0.5)),
            ..Term::constant(-0.05)
        });
        let traj = Trajectory::new([vec![], theta, vec![], vec![]]);
        assert!((traj.abs_bound(1) - 0.09).abs() < 1e-15);
        assert_eq!(traj.abs_bound(0), 0.0);
    }
}
