//! What one run leaves behind: one [`Sample`] per control step, from which the whole report
//! (metrics, CSV, plots) is computed. `sil batch` builds these records in one process
//! ([`crate::closed_loop`]); the two-process `sil run` builds the same records by joining the
//! autopilot's flight log and the plant's truth log on sim time ([`crate::steps_csv`]).

use dobc::{Law, Reference, State, Vec4};

/// Everything logged at one sample t_k = k dt: what the controller saw and computed, and what
/// the plant really did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Sample time t_k [s] (sim time).
    pub t_s: f64,
    /// The state the controller saw: ξ1 = (φ, θ, ψ, h), ξ2 = (φ̇, θ̇, ψ̇, ḣ) [rad, m, rad/s, m/s]
    /// (the truth plus the scenario's state noise, if any).
    pub state: State,
    /// The plant's true state at t_k in the same coordinates. Tracking errors are computed
    /// from this one, so that sensor noise does not count as tracking error.
    pub true_state: State,
    /// The reference ξ1d and its first two derivatives at t_k.
    pub reference: Reference,
    /// The observer's estimate ΔF̂_k, eq. (13) corrected [N per motor].
    pub df_hat_n: Vec4,
    /// The true ΔF for the command F_k at t_k (after the applied force is clamped to ≥ 0) [N].
    pub df_true_n: Vec4,
    /// The force commanded to the rotors after limiting to [0, F_max], held over
    /// [t_k, t_k + dt] [N].
    pub force_n: Vec4,
    /// The force the law demanded before limiting, eq. (25) [N].
    pub force_demand_n: Vec4,
    /// Per motor: the demand was outside [0, F_max] and was limited.
    pub saturated: [bool; 4],
    /// S1 = ξ1 − ξ1d, with the state the controller saw.
    pub s1: Vec4,
    /// S2 = ξ2 − ξ̇1d + K1 S1, eq. (26).
    pub s2: Vec4,
}

impl Sample {
    /// True tracking error e = ξ1 − ξ1d (true state) [rad, rad, rad, m].
    pub fn tracking_error(&self) -> Vec4 {
        self.true_state.xi1 - self.reference.pos
    }

    /// Fault-estimation error e_Δ = ΔF − ΔF̂ [N per motor].
    pub fn estimate_error_n(&self) -> Vec4 {
        self.df_true_n - self.df_hat_n
    }

    /// True when any motor was limited.
    pub fn any_saturated(&self) -> bool {
        self.saturated.iter().any(|s| *s)
    }
}

/// What the outer position loop saw and did at one sample (defined with the front end that
/// produces it, shared with the autopilot).
pub use scenario::PositionSample;

/// One run of one controller on one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The law that flew.
    pub law: Law,
    /// Samples t_k = k dt, k = 0 … N, in time order.
    pub samples: Vec<Sample>,
    /// Wall-clock time the closed loop took (simulation and logging, not the report) [s].
    pub wall_s: f64,
    /// One entry per sample when the position loop flew, else empty.
    pub position: Vec<PositionSample>,
}

impl RunRecord {
    /// Control steps per second of wall time (0 when no time was measured).
    pub fn steps_per_s(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.samples.len() as f64 / self.wall_s
        } else {
            0.0
        }
    }
}
