//! The paper's model, eq. (1)/(7), exactly: small-angle Newton–Euler in (φ, θ, ψ, h).

use crate::{FaultSchedule, Plant, StepClock, Truth};
use dobc::kinematics::rigid_state;
use dobc::trig::SinCos;
use dobc::{Model, State, Vec4};
use nalgebra::Vector3;

/// Eq. (7) integrated by classical RK4 with the command held over the step and the faults
/// evaluated at the stage times t, t + dt/2, t + dt. `cos φ cos θ` at the stages comes from
/// one `sin_cos` per angle at the step's start and the angle-addition identity
/// ([`dobc::trig`]): the same values as libm's `cos` to within 2 ε. No ground, no horizontal motion, no motor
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

/// sin and cos of φ and θ at the start of a step, from which `cos φ cos θ` at each RK4 stage
/// (angles moved by `h · k.ξ1`) follows without another libm call ([`dobc::trig`]).
struct StageTilt {
    phi: SinCos,
    theta: SinCos,
}

impl StageTilt {
    fn at(s: &State) -> Self {
        Self {
            phi: SinCos::of(s.xi1[0]),
            theta: SinCos::of(s.xi1[1]),
        }
    }

    /// The derivative of eq. (7) at the stage `s + h k` (`k = None`: at `s`).
    fn state_dot(&self, m: &Model, s: &State, k: Option<(&State, f64)>, wrench: &Vec4) -> State {
        let (stage, cosines) = match k {
            None => (*s, self.phi.cos * self.theta.cos),
            Some((k, h)) => (
                axpy(s, k, h),
                self.phi.cos_at_offset(k.xi1[0] * h) * self.theta.cos_at_offset(k.xi1[1] * h),
            ),
        };
        State {
            xi1: stage.xi2,
            xi2: m.xi2_dot_from_parts(&stage.xi2, cosines, wrench),
        }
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
        let [f0, f_mid, f1] = self.faults.apply_at([t, t + h / 2.0, t_next], &cmd);
        let m = &self.model;
        let tilt = StageTilt::at(&s);
        // One wrench B (F + ΔF) per distinct stage force: stages 2 and 3 share t + h/2.
        let (w0, w_mid, w1) = (m.wrench(&f0), m.wrench(&f_mid), m.wrench(&f1));
        let k1 = tilt.state_dot(m, &s, None, &w0);
        let k2 = tilt.state_dot(m, &s, Some((&k1, h / 2.0)), &w_mid);
        let k3 = tilt.state_dot(m, &s, Some((&k2, h / 2.0)), &w_mid);
        let k4 = tilt.state_dot(m, &s, Some((&k3, h)), &w1);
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
