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
