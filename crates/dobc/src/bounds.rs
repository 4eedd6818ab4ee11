//! Closed-form bounds and steady states from the paper and docs/math.md: Remarks 2–3, eqs. (22)–(24),
//! condition (31), and the backstepping steady-state offset.

use crate::control::Gains;
use crate::model::Model;
use crate::{Mat4, Vec4};

/// `ρ_A = λ_min(A)` for diagonal A.
pub fn rho_a(gains: &Gains) -> f64 {
    gains.a.min()
}

/// `ρ_B = ‖B‖`, the induced 2-norm (largest singular value) of eq. (6).
pub fn rho_b(model: &Model) -> f64 {
    model.b().singular_values().max()
}

/// `ρ_G = max{l/Ix, l/Iy, 1/Iz, 1/m}`, eq. (9).
pub fn rho_g(model: &Model) -> f64 {
    let v = model.vehicle();
    let [ix, iy, iz] = v.inertia_kg_m2;
    (v.arm_m / ix)
        .max(v.arm_m / iy)
        .max(1.0 / iz)
        .max(1.0 / v.mass_kg)
}

/// Eq. (22): `B_ε = 2ε / sqrt(4 ε ρ_A − ρ_ΔF²)`, defined for ε in `(ρ_ΔF² / (4 ρ_A), ∞)`.
pub fn b_epsilon(epsilon: f64, rho_a: f64, rho_df: f64) -> Option<f64> {
    let d = 4.0 * epsilon * rho_a - rho_df * rho_df;
    (epsilon > 0.0 && d > 0.0).then(|| 2.0 * epsilon / d.sqrt())
}

/// Eq. (23): the ε that minimises eq. (22), `ρ_ΔF² / (2 ρ_A)`.
pub fn epsilon_min(rho_a: f64, rho_df: f64) -> f64 {
    rho_df * rho_df / (2.0 * rho_a)
}

/// Remark 2: the ultimate bound on the estimation error, `‖e_Δ‖ ≤ ρ_ΔF / ρ_A`, where `ρ_ΔF`
/// bounds `‖dΔF/dt‖` (eq. 8).
pub fn remark2_bound(rho_df: f64, rho_a: f64) -> f64 {
    rho_df / rho_a
}

/// Remark 3, eq. (24): the transient bound on `‖e_Δ(t)‖` given `‖e(t0)‖` and `t − t0`.
pub fn remark3_bound(e0_norm: f64, rho_df: f64, rho_a: f64, elapsed_s: f64) -> f64 {
    let b2 = (rho_df / rho_a).powi(2);
    ((e0_norm * e0_norm - b2) * (-rho_a * elapsed_s).exp() + b2)
        .max(0.0)
        .sqrt()
}

/// Left-hand side of condition (31): `ρ_K2 − ρ_G² ρ_B² ρ_ΔF² / (4 ρ_A² ε_c)`. The tracking
/// error is ultimately bounded (Prop. 2) when this is positive.
pub fn condition31_margin(model: &Model, gains: &Gains, rho_df: f64, epsilon_c: f64) -> f64 {
    let (rg, rb, ra) = (rho_g(model), rho_b(model), rho_a(gains));
    gains.k2.min() - (rg * rg * rb * rb * rho_df * rho_df) / (4.0 * ra * ra * epsilon_c)
}

/// `α_c` of eq. (32): `min{ρ_K1, condition31_margin}`; positive when Prop. 2 applies.
pub fn alpha_c(model: &Model, gains: &Gains, rho_df: f64, epsilon_c: f64) -> f64 {
    gains
        .k1
        .min()
        .min(condition31_margin(model, gains, rho_df, epsilon_c))
}

/// Steady-state tracking error of plain backstepping under a constant fault ΔF (docs/math.md):
/// with `Ṡ1 = S2 − K1 S1` and `Ṡ2 = −S1 − K2 S2 + G B ΔF`,
/// `S1_ss = (I + K1 K2)⁻¹ G(ξ1) B ΔF`. Exact for the paper model with constant G(ξ1)
/// (the tilt changes G only through cos φ cos θ).
pub fn backstepping_steady_state(model: &Model, gains: &Gains, xi1: &Vec4, df_n: &Vec4) -> Vec4 {
    let gbdf = model.g_diag(xi1).component_mul(&(model.b() * df_n));
    let k = Mat4::from_diagonal(&(Vec4::repeat(1.0) + gains.k1.component_mul(&gains.k2)));
    // Diagonal, always invertible for positive gains.
    gbdf.component_div(&k.diagonal())
}
