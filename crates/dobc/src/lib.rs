//! # ftquad-dobc — the paper, as a library
//!
//! A. Baldini, R. Felicetti, A. Freddi, S. Longhi, A. Monteriù, *Fault-Tolerant Disturbance
//! Observer Based Control for Altitude and Attitude Tracking of a Quadrotor* (2018).
//!
//! This crate is pure: no I/O, no async, no clock, no heap allocation in a control step.
//! Everything is `nalgebra` static types over `f64`.
//!
//! | paper | here |
//! |---|---|
//! | eqs. (1)–(7): model, `f`, `G`, `B` | [`Vehicle`], [`Model`] |
//! | eqs. (10)–(13), Prop. 1: fault observer (eq. 13 corrected to `ẑ + P`), forward-Euler discretisation | [`FaultObserver`] |
//! | eqs. (25)–(26), Prop. 2: composite DOBC law; plain backstepping without `−ΔF̂` | [`control_law`], [`Law`] |
//! | Remarks 2–3, condition (31) | [`bounds`] |
//! | beyond the paper: forces within `[0, F_max]`, yaw given up first, then thrust | [`allocation`] |
//! | the closed loop at a fixed rate | [`Dobc`], [`StepStatus`] |
//!
//! Frames: body axes are FRD (x forward, y right, z down); φ is roll about x, θ pitch about y,
//! ψ yaw about z (the paper's text swaps the names of φ and θ; eq. (1) does not). `h` is the
//! altitude, positive up (h = −z_NED). Rotor forces are positive upward (along −z body).
//!
//! Ordering conventions: the generalised coordinates are ξ1 = (φ, θ, ψ, h) and
//! ξ2 = (φ̇, θ̇, ψ̇, ḣ); force vectors are (F1, F2, F3, F4), motors 1..4.

pub mod allocation;
pub mod bounds;
mod control;
pub mod kinematics;
mod model;
mod observer;
pub mod recovery;
pub mod trig;
mod vehicle;

pub use allocation::{Allocation, AllocationResult, AllocationStage};
pub use control::{
    Dobc, Gains, Law, LawOutput, MAX_GAIN_DT, Reference, StepStatus, control_law, saturate,
};
pub use model::{MIN_TILT_COSINE, Model, State};
pub use observer::FaultObserver;
pub use vehicle::{Rotor, Spin, Vehicle, VehicleError};

/// Four-vector in the paper's ordering: (φ, θ, ψ, h) for states, motors 1..4 for forces.
pub type Vec4 = nalgebra::Vector4<f64>;
/// 4×4 matrix.
pub type Mat4 = nalgebra::Matrix4<f64>;

/// True when all four entries are finite (branch-free: this guards every control step).
#[inline]
pub(crate) fn all_finite(v: &Vec4) -> bool {
    v[0].is_finite() & v[1].is_finite() & v[2].is_finite() & v[3].is_finite()
}
