//! The fault observer of Proposition 1, eqs. (10)–(13), with the eq. (13) correction.

use crate::Vec4;
use crate::model::{MIN_TILT_COSINE, Model, State};

/// Observer state ẑ (eq. 10: z = ΔF − P(ξ1, ξ2)).
///
/// The estimate of the force lost by each motor is ΔF̂ = ẑ + P(ξ1, ξ2) — eq. (13) as the proof
/// (eq. 20) uses it; the printed `dẑ/dt + P` is a misprint (docs/math.md, correction 1). Forces are
/// negative for lost thrust.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultObserver {
    z_hat: Vec4,
}

impl FaultObserver {
    /// An observer whose estimate at `state` is exactly zero: ẑ(0) = −P(ξ(0)).
    pub fn new(model: &Model, a: &Vec4, state: &State) -> Self {
        Self {
            z_hat: -Self::p(model, a, state),
        }
    }

    /// An observer with a given internal state ẑ.
    pub fn from_z(z_hat: Vec4) -> Self {
        Self { z_hat }
    }

    /// The internal state ẑ.
    pub fn z_hat(&self) -> &Vec4 {
        &self.z_hat
    }

    /// `P(ξ1, ξ2) = A B⁻¹ G⁻¹(ξ1) ξ2`, eq. (11).
    pub fn p(model: &Model, a: &Vec4, state: &State) -> Vec4 {
        a.component_mul(&(model.b_inv() * model.g_inv_diag(&state.xi1).component_mul(&state.xi2)))
    }

    /// `(∂P/∂ξ1) ξ2 = A B⁻¹ (0, 0, 0, m ḣ (φ̇ tan φ + θ̇ tan θ) / (cos φ cos θ))` (docs/math.md):
    /// only the altitude entry of `G⁻¹` depends on ξ1.
    pub fn dp_dxi1_xi2(model: &Model, a: &Vec4, state: &State) -> Vec4 {
        Terms::new(model, a, state).dp_dxi1_xi2
    }

    /// The estimate ΔF̂ = ẑ + P(ξ1, ξ2), eq. (13) corrected [N per motor].
    pub fn estimate(&self, model: &Model, a: &Vec4, state: &State) -> Vec4 {
        self.z_hat + Self::p(model, a, state)
    }

    /// The part of dẑ/dt that does not depend on ẑ, `r(ξ, F)`: `dẑ/dt = −A ẑ + r`.
    /// `force_n` is the force the controller actually commanded to the rotors after limiting.
    pub fn drive(model: &Model, a: &Vec4, state: &State, force_n: &Vec4) -> Vec4 {
        Self::drive_with(model, a, &Terms::new(model, a, state), force_n)
    }

    /// [`FaultObserver::drive`] with the state's shared terms already computed.
    pub(crate) fn drive_with(model: &Model, a: &Vec4, terms: &Terms, force_n: &Vec4) -> Vec4 {
        let f_term = model.b_inv() * terms.g_inv.component_mul(&terms.f);
        -terms.dp_dxi1_xi2 - a.component_mul(&f_term) - a.component_mul(&(force_n + terms.p))
    }

    /// dẑ/dt, eq. (12) with (17) substituted: `−A ẑ + r(ξ, F)`.
    pub fn z_dot(&self, model: &Model, a: &Vec4, state: &State, force_n: &Vec4) -> Vec4 {
        -a.component_mul(&self.z_hat) + Self::drive(model, a, state, force_n)
    }

    /// Advances ẑ over one loop period `dt_s` with the state sampled at its start and the
    /// limited force held: forward Euler, `ẑ_{k+1} = ẑ_k + dt (−A ẑ_k + r(ξ_k, F_k))`.
    ///
    /// Why forward Euler and not an exponential integrator: the estimate is
    /// ΔF̂_{k+1} = ẑ_{k+1} + P(ξ_{k+1}), and the plant's own motion moves P by
    /// `∫ Ṗ dt = ∫ [(∂P/∂ξ1) ξ2 + A B⁻¹G⁻¹ f] dt + A dt (F_k + ΔF̄)` over the step. With forward
    /// Euler the `A dt F_k` terms cancel exactly, leaving the discrete twin of eq. (18):
    ///
    /// ```text
    /// e_{k+1} = (1 − A dt) e_k + (ΔF_{k+1} − ΔF_k) + A dt (ΔF_k − ΔF̄) − q_k
    /// ```
    ///
    /// where ΔF̄ is the mean of ΔF over the step and `q_k` the quadrature error of the ξ-only
    /// terms (O(dt²), ~1e-7 N per step on the paper scenario). Any other weighting of the step
    /// (e.g. `(1 − e^{−A dt})/A` in place of `dt`) leaves a bias proportional to the hover force
    /// (≈ A dt / 2 · F ≈ 25 mN in the paper scenario). Forward Euler is stable for `a dt < 2` and free of sign-alternating error for `a dt ≤ 1`;
    /// the gains accepted ([`crate::Gains::is_valid_for`]) stay within [`crate::MAX_GAIN_DT`].
    pub fn advance(&mut self, model: &Model, a: &Vec4, dt_s: f64, state: &State, force_n: &Vec4) {
        self.z_hat += self.z_dot(model, a, state, force_n) * dt_s;
    }

    /// [`FaultObserver::advance`] with the state's shared terms already computed.
    pub(crate) fn advance_with(
        &mut self,
        model: &Model,
        a: &Vec4,
        dt_s: f64,
        terms: &Terms,
        force_n: &Vec4,
    ) {
        let r = Self::drive_with(model, a, terms, force_n);
        self.z_hat += (r - a.component_mul(&self.z_hat)) * dt_s;
    }
}

/// What the observer and the law both need from one sampled state, computed once per step:
/// `G⁻¹(ξ1)`, `f(ξ2)`, `P(ξ1, ξ2)` and `(∂P/∂ξ1) ξ2`. The angles enter only through
/// `sin` and `cos` of φ and θ: one `sin_cos` each, `tan = sin / cos` (within an ulp or two of
/// libm's `tan`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Terms {
    pub(crate) g_inv: Vec4,
    pub(crate) f: Vec4,
    pub(crate) p: Vec4,
    pub(crate) dp_dxi1_xi2: Vec4,
}

impl Terms {
    pub(crate) fn new(model: &Model, a: &Vec4, state: &State) -> Self {
        let (s_phi, c_phi) = crate::trig::sin_cos(state.xi1[0]);
        let (s_theta, c_theta) = crate::trig::sin_cos(state.xi1[1]);
        let c = (c_phi * c_theta).max(MIN_TILT_COSINE);
        let g_inv = model.g_inv_diag_from_cosines(c);
        let (dphi, dtheta, dh) = (state.xi2[0], state.xi2[1], state.xi2[3]);
        let w =
            model.vehicle().mass_kg * dh * (dphi * (s_phi / c_phi) + dtheta * (s_theta / c_theta))
                / c;
        Self {
            g_inv,
            f: model.f(&state.xi2),
            p: a.component_mul(&(model.b_inv() * g_inv.component_mul(&state.xi2))),
            dp_dxi1_xi2: a.component_mul(&(model.b_inv().column(3) * w)),
        }
    }
}
