//! Priority-aware control allocation: from the rotor forces the law demands to forces each
//! rotor can give, `[0, F_max]`, giving up yaw first, then collective thrust, and keeping roll
//! and pitch.
//!
//! The law (eq. 25) demands `F_d = −ΔF̂ + B⁻¹ w` with `w = (τx/l, τy/l, τz, T)`. Moving the
//! command along the yaw and thrust columns of `B⁻¹`,
//!
//! ```text
//! F(y, t) = F_d + y · B⁻¹e₃ + t · B⁻¹e₄
//! ```
//!
//! changes the produced wrench `B (F + ΔF)` by exactly `(0, 0, y, t)`, whatever the fault: roll
//! and pitch are untouched. The allocation picks, in this order:
//!
//! 1. `F_d` itself when every entry is inside `[0, F_max]` (the result is then bit-identical to
//!    the demand: no arithmetic is done on it);
//! 2. else `t = 0` and the yaw shift `y` of smallest |y| that brings every rotor inside;
//! 3. else the thrust shift `t` of smallest |t| for which some yaw shift fits, and at that `t`
//!    the yaw shift of smallest |y|;
//! 4. else (roll and pitch alone cannot be produced within the limits at any yaw and thrust)
//!    each rotor is clipped to `[0, F_max]`, as [`crate::saturate`] does.
//!
//! Step 2 is an interval intersection over the four rotors; step 3 eliminates `y` from the
//! eight linear constraints (Fourier–Motzkin: every lower bound on `y` must stay below every
//! upper bound), which leaves an interval for `t`. Both are closed forms over fixed-size
//! arrays: no iteration, no allocation. `docs/math.md` ("Priority-aware allocation") gives
//! the equations; PX4's `ControlAllocationSequentialDesaturation` follows the same priorities
//! with a two-pass heuristic instead of the exact intervals.

use crate::Vec4;

/// How demanded rotor forces outside `[0, F_max]` are brought inside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Allocation {
    /// Give up yaw first, then collective thrust only as far as needed; keep roll and pitch
    /// (the module docs). Inside the limits the demand is passed unchanged.
    #[default]
    Prioritized,
    /// Clip each rotor to `[0, F_max]` independently ([`crate::saturate`]): every axis loses
    /// what the clipped rotors carried.
    Clip,
}

impl Allocation {
    /// The name used in scenario files ("prioritized", "clip").
    pub fn name(self) -> &'static str {
        match self {
            Allocation::Prioritized => "prioritized",
            Allocation::Clip => "clip",
        }
    }
}

/// Which rule produced the command (the numbered steps of the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AllocationStage {
    /// The demand was inside the limits and is commanded as it is.
    #[default]
    Exact,
    /// Yaw torque was changed; roll, pitch and thrust are as demanded.
    YawGivenUp,
    /// Yaw torque and collective thrust were changed (thrust by as little as fits); roll and pitch are as demanded.
    ThrustShifted,
    /// Roll and pitch could not be kept: every rotor was clipped.
    Clipped,
}

/// What one allocation did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AllocationResult {
    /// The forces to command, each in `[0, F_max]` [N].
    pub force_n: Vec4,
    /// Per motor: its demand was outside `[0, F_max]`.
    pub saturated: [bool; 4],
    /// Which rule produced `force_n`.
    pub stage: AllocationStage,
    /// Yaw torque added to the demand, `y` [N m] (0 unless the yaw or thrust rule applied).
    pub yaw_shift_n_m: f64,
    /// Collective thrust added to the demand, `t` [N] (0 unless the thrust rule applied;
    /// negative when thrust was reduced).
    pub thrust_shift_n: f64,
}

/// The yaw and thrust columns of `B⁻¹`: how each rotor's force moves per N m of yaw torque and
/// per N of collective thrust.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Directions {
    pub(crate) yaw: Vec4,
    pub(crate) thrust: Vec4,
}

/// The interval `[lo, hi]` of `s` for which `lo_f ≤ f + s a ≤ hi_f`, as the affine bounds
/// `s ≥ l0 + l1 t`, `s ≤ u0 + u1 t` when `f` itself moves as `f + t c` (`t` another shift).
/// `a = 0` gives no bound on `s` (the caller checks `f` itself); `None` then.
#[inline]
fn bounds_on_yaw(f: f64, a: f64, c: f64, hi_f: f64) -> Option<((f64, f64), (f64, f64))> {
    if a == 0.0 {
        return None;
    }
    // f + t c + s a ∈ [0, hi_f]  ⇔  s ∈ [(0 − f − t c)/a, (hi_f − f − t c)/a] (swapped if a < 0).
    let low = (-f / a, -c / a);
    let high = ((hi_f - f) / a, -c / a);
    Some(if a > 0.0 { (low, high) } else { (high, low) })
}

/// The point of `[lo, hi]` nearest to 0 (`lo ≤ hi` expected; rounding may leave `lo` a few ulps
/// above `hi`, then `lo` or `hi` is returned and the final clip absorbs the difference).
#[inline]
fn nearest_to_zero(lo: f64, hi: f64) -> f64 {
    if lo > 0.0 {
        lo
    } else if hi < 0.0 {
        hi
    } else {
        0.0
    }
}

/// Relative slack allowed when deciding that an interval is empty: intervals built from the
/// same data can come out a few ulps inverted at a vertex of the feasible set.
const EMPTY_TOLERANCE: f64 = 1e-12;

/// Allocates `demand_n` within `[0, force_max_n]` with `directions` (the yaw and thrust columns
/// of `B⁻¹`) by `mode`. See the module docs for the rules.
pub(crate) fn allocate(
    mode: Allocation,
    directions: &Directions,
    demand_n: &Vec4,
    force_max_n: f64,
) -> AllocationResult {
    // The common case, every rotor inside: nothing to compute.
    if demand_n.iter().all(|&f| (0.0..=force_max_n).contains(&f)) {
        return AllocationResult {
            force_n: *demand_n,
            ..AllocationResult::default()
        };
    }
    let (clipped, saturated) = crate::saturate(demand_n, force_max_n);
    let exact = AllocationResult {
        force_n: *demand_n,
        saturated,
        ..AllocationResult::default()
    };
    if !saturated.iter().any(|s| *s) {
        return exact;
    }
    let fallback = AllocationResult {
        force_n: clipped,
        saturated,
        stage: AllocationStage::Clipped,
        ..AllocationResult::default()
    };
    if mode == Allocation::Clip {
        return fallback;
    }
    let (a, c) = (&directions.yaw, &directions.thrust);
    let scale = force_max_n.max(demand_n.amax());
    let tol = EMPTY_TOLERANCE * scale;

    // Per rotor, the bounds on the yaw shift y as affine functions of the thrust shift t:
    // y ≥ l0 + l1 t and y ≤ u0 + u1 t; rotors with no yaw authority bound t directly.
    let mut lower = [(f64::NEG_INFINITY, 0.0); 4];
    let mut upper = [(f64::INFINITY, 0.0); 4];
    let mut t_lo = f64::NEG_INFINITY;
    let mut t_hi = f64::INFINITY;
    let mut yaw_free_ok = true;
    for i in 0..4 {
        match bounds_on_yaw(demand_n[i], a[i], c[i], force_max_n) {
            Some((l, u)) => {
                lower[i] = l;
                upper[i] = u;
            }
            None => {
                // 0 ≤ f + t c ≤ F_max must hold through t alone.
                let f = demand_n[i];
                if !(-tol..=force_max_n + tol).contains(&f) {
                    yaw_free_ok = false;
                }
                if c[i] != 0.0 {
                    let (p, q) = (-f / c[i], (force_max_n - f) / c[i]);
                    let (p, q) = if c[i] > 0.0 { (p, q) } else { (q, p) };
                    t_lo = t_lo.max(p);
                    t_hi = t_hi.min(q);
                } else if !(-tol..=force_max_n + tol).contains(&f) {
                    // Neither yaw nor thrust moves this rotor: nothing but clipping helps.
                    return fallback;
                }
            }
        }
    }

    // Rule 2: t = 0.
    let y_lo = lower.iter().map(|l| l.0).fold(f64::NEG_INFINITY, f64::max);
    let y_hi = upper.iter().map(|u| u.0).fold(f64::INFINITY, f64::min);
    if yaw_free_ok && y_lo <= y_hi + tol {
        let y = nearest_to_zero(y_lo, y_hi);
        return finish(
            demand_n,
            a,
            c,
            y,
            0.0,
            force_max_n,
            saturated,
            AllocationStage::YawGivenUp,
        );
    }

    // Rule 3: every lower bound on y must stay below every upper bound:
    // l0_i + l1_i t ≤ u0_j + u1_j t  ⇔  (l1_i − u1_j) t ≤ u0_j − l0_i.
    for l in lower.iter().filter(|l| l.0.is_finite()) {
        for u in upper.iter().filter(|u| u.0.is_finite()) {
            let slope = l.1 - u.1;
            let room = u.0 - l.0;
            if slope > 0.0 {
                t_hi = t_hi.min(room / slope);
            } else if slope < 0.0 {
                t_lo = t_lo.max(room / slope);
            } else if room < -tol {
                return fallback;
            }
        }
    }
    if t_lo > t_hi + tol {
        return fallback;
    }
    let t = nearest_to_zero(t_lo, t_hi);
    let y_lo = lower
        .iter()
        .map(|l| l.0 + l.1 * t)
        .fold(f64::NEG_INFINITY, f64::max);
    let y_hi = upper
        .iter()
        .map(|u| u.0 + u.1 * t)
        .fold(f64::INFINITY, f64::min);
    let y = if y_lo.is_finite() || y_hi.is_finite() {
        nearest_to_zero(y_lo, y_hi)
    } else {
        0.0
    };
    finish(
        demand_n,
        a,
        c,
        y,
        t,
        force_max_n,
        saturated,
        AllocationStage::ThrustShifted,
    )
}

/// `F_d + y a + t c`, clipped to the limits (which only removes rounding: `y`, `t` were chosen
/// to fit) and reported.
#[allow(clippy::too_many_arguments)]
#[inline]
fn finish(
    demand_n: &Vec4,
    a: &Vec4,
    c: &Vec4,
    y: f64,
    t: f64,
    force_max_n: f64,
    saturated: [bool; 4],
    stage: AllocationStage,
) -> AllocationResult {
    let shifted = demand_n + a * y + c * t;
    let force_n = shifted.map(|f| f.clamp(0.0, force_max_n));
    AllocationResult {
        force_n,
        saturated,
        stage,
        yaw_shift_n_m: y,
        thrust_shift_n: t,
    }
}
