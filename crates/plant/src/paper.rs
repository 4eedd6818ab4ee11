//! The paper's model, eq. (1)/(7), exactly: small-angle Newton–Euler in (φ, θ, ψ, h).

use crate::{FaultSchedule, Plant, StepClock, Truth};
use dobc::kinematics::rigid_state;
use dobc::{Model, State, Vec4};
use nalgebra::Vector3;

/// Eq. (7) integrated by classical RK4 with the command held over the step and the faults
/// evaluated at the stage times t, t + dt/2, t + dt. No ground, no horizontal motion, no motor
/// dynamics: exactly what the paper simulates.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperPlant {
    model: Model,
    state: State,
    clock: StepClock,
    faults: FaultSchedule,
    force_cmd_n: Vec4,
    force_applied_n: Vec4,
}

impl PaperPlant {
    /// A plant at `initial` at time 0.
    pub fn new(model: Model, initial: State, faults: FaultSchedule) -> Self {
        let hover = Vec4::repeat(model.vehicle().hover_force_n());
        Self {
            model,
            state: initial,
            clock: StepClock::default(),
            faults,
            force_cmd_n: hover,
            force_applied_n: hover,
        }
    }

    /// The paper state ξ.
    pub fn state(&self) -> &State {
        &self.state
    }
}

fn axpy(s: &State, k: &State, h: f64) -> State {
    State {
        xi1: s.xi1 + k.xi1 * h,
        xi2: s.xi2 + k.xi2 * h,
    }
}

impl Plant for PaperPlant {
    fn truth(&self) -> Truth {
        let s = &self.state;
        let thrust = self.force_applied_n.sum();
        Truth {
            time_s: self.clock.time_s(),
            state: rigid_state(s, [0.0, 0.0], [0.0, 0.0]),
            // The accelerometer sees thrust / m along −z body (the paper model has no drag).
            specific_force_frd_m_s2: Vector3::new(0.0, 0.0, -thrust / self.model.vehicle().mass_kg),
            force_cmd_n: self.force_cmd_n,
            force_applied_n: self.force_applied_n,
            delta_f_n: self.force_applied_n - self.force_cmd_n,
            on_ground: false,
        }
    }

    fn time_s(&self) -> f64 {
        self.clock.time_s()
    }

    fn paper_state(&self) -> State {
        self.state
    }

    fn step(&mut self, dt_s: f64, force_cmd_n: &Vec4) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let cmd = force_cmd_n.map(|f| if f.is_finite() { f } else { 0.0 });
        let (t, s, h) = (self.clock.time_s(), self.state, dt_s);
        let t_next = self.clock.peek_after(h);
        // The faults at the three distinct stage times t, t + h/2, t + h, each evaluated once.
        let f0 = self.faults.apply(t, &cmd);
        let f_mid = self.faults.apply(t + h / 2.0, &cmd);
        let f1 = self.faults.apply(t_next, &cmd);
        let m = &self.model;
        let k1 = m.state_dot(&s, &f0);
        let k2 = m.state_dot(&axpy(&s, &k1, h / 2.0), &f_mid);
        let k3 = m.state_dot(&axpy(&s, &k2, h / 2.0), &f_mid);
        let k4 = m.state_dot(&axpy(&s, &k3, h), &f1);
        self.state = State {
            xi1: s.xi1 + (k1.xi1 + 2.0 * k2.xi1 + 2.0 * k3.xi1 + k4.xi1) * (h / 6.0),
            xi2: s.xi2 + (k1.xi2 + 2.0 * k2.xi2 + 2.0 * k3.xi2 + k4.xi2) * (h / 6.0),
        };
        self.clock.advance(h);
        self.force_cmd_n = cmd;
        // Applied force at the new sample time with the held command.
        self.force_applied_n = f1;
    }

    fn faults_mut(&mut self) -> &mut FaultSchedule {
        &mut self.faults
    }

    fn faults(&self) -> &FaultSchedule {
        &self.faults
    }
}
