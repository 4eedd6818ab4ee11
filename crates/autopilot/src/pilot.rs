//! One control step, pure: state sample in, actuator command out. No I/O, no clock: the caller
//! passes the autopilot's time (sim time in lockstep).
//!
//! At each sample: ξ from the rigid-body state (`dobc::kinematics::paper_state`: ZYX Euler
//! angles, Euler rates from body rates, h = −z), the scenario's reference at t
//! (`Trajectory::eval`, C² with exact derivatives), one [`Dobc::step`] (observer estimate,
//! eq. (13) corrected; law, eq. (25)–(26); limiting to [0, F_max]; observer advance), then the
//! vehicle's output mapping to normalised controls. The observer starts with ΔF̂ = 0 at the
//! first sample it sees, as `sil batch` does (ẑ(0) = −P(ξ(0))).

use dobc::kinematics::{RigidState, paper_state};
use dobc::{Dobc, Gains, Law, Model, Reference, State, StepStatus};
use scenario::{OutputMapping, Scenario, Trajectory};

/// What one step computed (the flight log row and the actuator message).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PilotStep {
    /// Autopilot time of the step [s].
    pub t_s: f64,
    /// The state as received, in the paper's coordinates.
    pub state: State,
    /// The reference and its derivatives at `t_s`.
    pub reference: Reference,
    /// Observer and law outputs.
    pub status: StepStatus,
    /// Normalised command per motor (output mapping of the limited forces).
    pub controls: [f64; 4],
    /// Motors armed.
    pub armed: bool,
}

/// The trajectory-mode autopilot: armed from t = 0, tracking the scenario's reference.
#[derive(Debug, Clone)]
pub struct Pilot {
    model: Model,
    gains: Gains,
    law: Law,
    dt_s: f64,
    output: OutputMapping,
    reference: Trajectory,
    controller: Option<Dobc>,
}

impl Pilot {
    /// A pilot for `scenario` flying `law` at `rate_hz` (> 0).
    pub fn new(scenario: &Scenario, law: Law, rate_hz: f64) -> Self {
        Self {
            model: scenario.model,
            gains: scenario.gains,
            law,
            dt_s: 1.0 / rate_hz,
            output: scenario.output,
            reference: scenario.reference.clone(),
            controller: None,
        }
    }

    /// The law flying.
    pub fn law(&self) -> Law {
        self.law
    }

    /// The loop period [s].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// One control step at autopilot time `t_s` with the state `state` as received.
    pub fn step(&mut self, t_s: f64, state: &RigidState) -> PilotStep {
        let xi = paper_state(state);
        let reference = self.reference.eval(t_s);
        let (model, gains, law, dt_s) = (self.model, self.gains, self.law, self.dt_s);
        let controller = self
            .controller
            .get_or_insert_with(|| Dobc::new(model, gains, law, dt_s, &xi));
        let status = controller.step(&xi, &reference);
        let force_max_n = self.model.vehicle().force_max_n;
        let controls =
            std::array::from_fn(|i| self.output.to_control(status.force_n[i], force_max_n));
        PilotStep {
            t_s,
            state: xi,
            reference,
            status,
            controls,
            armed: true,
        }
    }
}
