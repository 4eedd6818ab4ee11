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

/// What the outer position loop saw and did at one sample (only in runs whose scenario flies
/// the position loop: `reference.x_m`/`y_m` or `[[waypoint]]`s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionSample {
    /// Sample time t_k [s].
    pub t_s: f64,
    /// True horizontal position (north, east) [m].
    pub pos_ne_m: [f64; 2],
    /// True horizontal velocity (north, east) [m/s].
    pub vel_ne_m_s: [f64; 2],
    /// The horizontal reference the loop followed.
    pub reference: fcs::position::HorizontalReference,
    /// Waypoints: the one being flown to or held at.
    pub target: Option<usize>,
    /// Waypoints: the one reached at this sample.
    pub reached: Option<usize>,
    /// Waypoints: every one reached and held.
    pub complete: bool,
    /// Waypoints, while a leg is flown (target not yet reached): distance of the vehicle from
    /// the leg's straight line [m].
    pub cross_track_m: Option<f64>,
    /// The position loop projected its acceleration onto the tilt limit.
    pub tilt_limited: bool,
}

impl PositionSample {
    /// Horizontal distance from the reference, |p − p_r| [m].
    pub fn horizontal_error_m(&self) -> f64 {
        (self.pos_ne_m[0] - self.reference.pos_ne_m[0])
            .hypot(self.pos_ne_m[1] - self.reference.pos_ne_m[1])
    }
}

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
