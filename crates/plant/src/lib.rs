//! # ftquad-plant — the physics
//!
//! Pure: no I/O, no clock, no allocation per step. Two models share one interface, [`Plant`]:
//!
//! - [`PaperPlant`]: the paper's model, eq. (1)/(7), exactly, for reproduction;
//! - [`RigidBody`]: a 6-DoF rigid body (quaternion attitude, NED position/velocity, body rates
//!   with gyroscopic coupling, thrust and yaw torque per rotor from the vehicle geometry,
//!   optional first-order motor lag, ground contact, wind with seeded turbulence and discrete
//!   gusts acting through linear and quadratic drag and its moment, rotational damping).
//!
//! Both integrate with classical RK4 over one step with the commanded forces held
//! (zero-order hold); faults ([`FaultSchedule`]) are evaluated at the RK4 stage times. Both are
//! usable as `Box<dyn Plant + Send>`. Near hover and at small angles the two agree to second
//! order in angles and rates (`tests/rigid_body_agrees_with_paper_model.rs` measures it).
//!
//! [`sensors`] turns a [`Truth`] into noisy, seeded, deterministic sensor readings
//! (`HIL_SENSOR`) and a noisy state estimate (`ODOMETRY`).

mod faults;
mod paper;
pub mod rigid_body;
pub mod sensors;

pub use faults::{FaultEvent, FaultKind, FaultSchedule};
pub use paper::PaperPlant;
pub use rigid_body::{
    Gust, MAX_GUSTS, MAX_SUBSTEPS, RigidBody, RigidBodyError, RigidBodyOptions, Turbulence,
};

use dobc::Vec4;
use dobc::kinematics::RigidState;
use nalgebra::Vector3;

/// What the plant knows at a sample: the truth, for the sim link and the truth log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Sim time \[s\].
    pub time_s: f64,
    /// Rigid-body state (NED / FRD).
    pub state: RigidState,
    /// Specific force (accelerometer reading without noise) in FRD \[m/s²\].
    pub specific_force_frd_m_s2: Vector3<f64>,
    /// Forces commanded over the step that ended at `time_s` (held into the next one until a
    /// new command arrives) \[N\], motors 1..4.
    pub force_cmd_n: Vec4,
    /// Forces the rotors produce at `time_s` with that command, after faults and motor lag \[N\].
    pub force_applied_n: Vec4,
    /// True fault ΔF at `time_s` for that command (after clamping the applied force to ≥ 0)
    /// \[N\]; ≤ 0 for losses.
    pub delta_f_n: Vec4,
    /// The vehicle rests on the ground.
    pub on_ground: bool,
}

/// A simulated vehicle.
pub trait Plant {
    /// The current truth.
    fn truth(&self) -> Truth;
    /// Sim time \[s\].
    fn time_s(&self) -> f64;
    /// Integrates over `[t, t + dt_s]` with `force_cmd_n` held (zero-order hold), by RK4.
    /// Non-finite commands are treated as zero force (a dead motor), never propagated; a `dt_s`
    /// that is not finite and positive leaves the plant unchanged.
    fn step(&mut self, dt_s: f64, force_cmd_n: &Vec4);
    /// The paper's generalised coordinates ξ of the current state,
    /// `dobc::kinematics::paper_state(&self.truth().state)`; plants that hold ξ directly return
    /// it without the round trip through a quaternion.
    fn paper_state(&self) -> dobc::State {
        dobc::kinematics::paper_state(&self.truth().state)
    }
    /// The faults applied by this plant; mutable for live injection.
    fn faults_mut(&mut self) -> &mut FaultSchedule;
    /// The faults applied by this plant.
    fn faults(&self) -> &FaultSchedule;
}

/// Sim time kept as `epoch + n · dt` rather than a running sum, so that after any number of
/// equal steps the time is exactly the sample time k·dt the controller and the logs use (a sum
/// drifts by ~1e-11 s over 25 000 steps). A change of step length starts a new epoch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct StepClock {
    epoch_s: f64,
    dt_s: f64,
    steps: u64,
}

impl StepClock {
    /// Current time [s].
    pub(crate) fn time_s(&self) -> f64 {
        self.epoch_s + self.steps as f64 * self.dt_s
    }

    /// The time after one more step of `dt_s`, without taking it.
    pub(crate) fn peek_after(&self, dt_s: f64) -> f64 {
        if dt_s == self.dt_s {
            self.epoch_s + (self.steps + 1) as f64 * self.dt_s
        } else {
            self.time_s() + dt_s
        }
    }

    /// Takes a step of `dt_s`.
    pub(crate) fn advance(&mut self, dt_s: f64) {
        if dt_s != self.dt_s {
            *self = Self {
                epoch_s: self.time_s(),
                dt_s,
                steps: 0,
            };
        }
        self.steps += 1;
    }
}

#[cfg(test)]
mod clock_tests {
    use super::StepClock;

    #[test]
    fn sample_times_are_exact_multiples_of_dt() {
        let mut c = StepClock::default();
        for _ in 0..25_000 {
            c.advance(1e-3);
        }
        assert_eq!(c.time_s(), 25_000.0 * 1e-3);
        assert_eq!(c.peek_after(1e-3), 25_001.0 * 1e-3);
        c.advance(0.5);
        assert_eq!(c.time_s(), 25.0 + 0.5);
    }
}
