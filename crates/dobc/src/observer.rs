//! The fault observer of Proposition 1, eqs. (10)–(13), with the eq. (13) correction.

use crate::model::{Model, State};
use crate::Vec4;

/// Discrete-time coefficients of the observer for one loop period `dt` and gain `A`.
///
/// The observer state obeys (eq. 12 with (17) substituted, NOTES.md)
///
/// ```text
/// dẑ/dt = −A ẑ + r(ξ, F),   r = −(∂P/∂ξ1) ξ2 − A B⁻¹ G⁻¹ f(ξ2) − A (F + P)
/// ```
///
/// The loop samples ξ at t_k and holds F_k over [t_k, t_k + dt]. We integrate the linear part
/// exactly and hold `r` at its sampled value (exponential Euler, per component since A is
/// diagonal):
///
/// ```text
/// ẑ_{k+1} = Φ ẑ_k + Γ r_k,   Φ = e^{−A dt},   Γ = (I − e^{−A dt}) A⁻¹
/// ```
///
/// This equals forward Euler to first order in `A dt` (for the paper, `A dt = 0.01`) and,
/// unlike forward Euler, is stable for every `A > 0` and `dt > 0`, so a ground station that sets
/// a large `DOBC_Ai` cannot make the observer diverge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretisation {
    /// `e^{−aᵢ dt}` per motor.
    pub phi: Vec4,
    /// `(1 − e^{−aᵢ dt}) / aᵢ` per motor [s].
    pub gamma: Vec4,
    /// The period these coefficients are for [s].
    pub dt_s: f64,
}

impl Discretisation {
    /// Coefficients for gain diagonal `a` [1/s] (each > 0) and period `dt_s` [s] (> 0).
    pub fn new(a: &Vec4, dt_s: f64) -> Self {
        let phi = a.map(|ai| (-ai * dt_s).exp());
        // (1 − e^{−x})/a computed as −expm1(−x)/a keeps precision for small a dt.
        let gamma = a.map(|ai| -(-ai * dt_s).exp_m1() / ai);
        Self { phi, gamma, dt_s }
    }
}

/// Observer state ẑ (eq. 10: z = ΔF − P(ξ1, ξ2)).
///
/// The estimate of the force lost by each motor is ΔF̂ = ẑ + P(ξ1, ξ2) — eq. (13) as the proof
/// (eq. 20) uses it; the printed `dẑ/dt + P` is a misprint (NOTES.md, correction 1). Forces are
/// negative for lost thrust.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultObserver {
    z_hat: Vec4,
}

impl FaultObserver {
    /// An observer whose estimate at `state` is exactly zero: ẑ(0) = −P(ξ(0)).
    pub fn new(model: &Model, a: &Vec4, state: &State) -> Self {
        Self { z_hat: -Self::p(model, a, state) }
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

    /// `(∂P/∂ξ1) ξ2 = A B⁻¹ (0, 0, 0, m ḣ (φ̇ tan φ + θ̇ tan θ) / (cos φ cos θ))` (NOTES.md):
    /// only the altitude entry of `G⁻¹` depends on ξ1.
    pub fn dp_dxi1_xi2(model: &Model, a: &Vec4, state: &State) -> Vec4 {
        let (phi, theta) = (state.xi1[0], state.xi1[1]);
        let (dphi, dtheta, dh) = (state.xi2[0], state.xi2[1], state.xi2[3]);
        let m = model.vehicle().mass_kg;
        let c = model.tilt_cosine(&state.xi1);
        let w = m * dh * (dphi * phi.tan() + dtheta * theta.tan()) / c;
        a.component_mul(&(model.b_inv().column(3) * w))
    }

    /// The estimate ΔF̂ = ẑ + P(ξ1, ξ2), eq. (13) corrected [N per motor].
    pub fn estimate(&self, model: &Model, a: &Vec4, state: &State) -> Vec4 {
        self.z_hat + Self::p(model, a, state)
    }

    /// The part of dẑ/dt that does not depend on ẑ, `r(ξ, F)` (see [`Discretisation`]).
    /// `force_n` is the force the controller actually commanded to the rotors after limiting.
    pub fn drive(model: &Model, a: &Vec4, state: &State, force_n: &Vec4) -> Vec4 {
        let p = Self::p(model, a, state);
        let f_term = model.b_inv() * model.g_inv_diag(&state.xi1).component_mul(&model.f(&state.xi2));
        -Self::dp_dxi1_xi2(model, a, state) - a.component_mul(&f_term) - a.component_mul(&(force_n + p))
    }

    /// dẑ/dt, eq. (12) with (17) substituted: `−A ẑ + r(ξ, F)`.
    pub fn z_dot(&self, model: &Model, a: &Vec4, state: &State, force_n: &Vec4) -> Vec4 {
        -a.component_mul(&self.z_hat) + Self::drive(model, a, state, force_n)
    }

    /// Advances ẑ over one loop period with the state sampled at its start and the force held.
    pub fn advance(&mut self, model: &Model, a: &Vec4, disc: &Discretisation, state: &State, force_n: &Vec4) {
        let r = Self::drive(model, a, state, force_n);
        self.z_hat = disc.phi.component_mul(&self.z_hat) + disc.gamma.component_mul(&r);
    }
}
