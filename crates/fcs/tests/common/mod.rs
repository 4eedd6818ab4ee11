//! A closed loop for the integration tests: a plant from `ftquad-plant` (dev-dependency
//! only), `dobc::Dobc`, and the fcs pieces wired as the autopilot wires them.
#![allow(dead_code)]

use dobc::kinematics::{RigidState, paper_state, rigid_state};
use dobc::{Dobc, Model, Reference, State, StepStatus, Vec4, Vehicle};
use fcs::detector::{DetectorEvent, DetectorParams, FaultDetector};
use fcs::modes::{FlightControl, Inputs, Outputs};
use fcs::params::ParamStore;
use fcs::text::Notice;
use plant::{FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};

pub const DT: f64 = 1e-3;

pub struct Sim {
    pub plant: Box<dyn Plant>,
    pub dobc: Dobc,
    pub fc: FlightControl,
    pub params: ParamStore,
    pub det: FaultDetector,
    pub vehicle: Vehicle,
    pub status: StepStatus,
    pub force_n: Vec4,
    pub out: Option<Outputs>,
    pub notices: Vec<Notice>,
    pub events: Vec<DetectorEvent>,
    pub sim_link_alive: bool,
    pub gcs_silence_s: Option<f64>,
    pub k: u64,
}

impl Sim {
    /// The rigid body with ground contact, resting on the ground, disarmed.
    pub fn rigid_on_ground(faults: FaultSchedule) -> Self {
        let vehicle = Vehicle::paper();
        let plant = RigidBody::new(vehicle, RigidState::default(), faults, RigidBodyOptions::default());
        Self::with(Box::new(plant), vehicle, false)
    }

    /// The paper plant hovering at `h_m`, armed in hold.
    pub fn paper_hover(h_m: f64, faults: FaultSchedule) -> Self {
        let vehicle = Vehicle::paper();
        let s = State::new(Vec4::new(0.0, 0.0, 0.0, h_m), Vec4::zeros());
        let plant = PaperPlant::new(Model::new(vehicle).unwrap(), s, faults);
        let mut sim = Self::with(Box::new(plant), vehicle, false);
        sim.fc.command(fcs::modes::Command::Arm, 0.0, &s, true, &sim.params).unwrap();
        sim
    }

    /// The rigid body in free flight (no ground) hovering at `h_m`, armed in hold.
    pub fn rigid_hover(h_m: f64, faults: FaultSchedule) -> Self {
        let vehicle = Vehicle::paper();
        let s = State::new(Vec4::new(0.0, 0.0, 0.0, h_m), Vec4::zeros());
        let options = RigidBodyOptions { ground_contact: false, ..RigidBodyOptions::default() };
        let plant = RigidBody::new(vehicle, rigid_state(&s, [0.0, 0.0], [0.0, 0.0]), faults, options);
        let mut sim = Self::with(Box::new(plant), vehicle, false);
        sim.fc.command(fcs::modes::Command::Arm, 0.0, &s, true, &sim.params).unwrap();
        sim
    }

    pub fn with(plant: Box<dyn Plant>, vehicle: Vehicle, _armed: bool) -> Self {
        let params = ParamStore::new();
        let state = paper_state(&plant.truth().state);
        let dobc = Dobc::new(Model::new(vehicle).unwrap(), params.gains(), params.law(), DT, &state);
        Self {
            fc: FlightControl::new(&vehicle, &state),
            plant,
            dobc,
            params,
            det: FaultDetector::new(),
            vehicle,
            status: StepStatus::default(),
            force_n: Vec4::zeros(),
            out: None,
            notices: vec![],
            events: vec![],
            sim_link_alive: true,
            gcs_silence_s: None,
            k: 0,
        }
    }

    pub fn time_s(&self) -> f64 {
        self.k as f64 * DT
    }

    pub fn state(&self) -> State {
        paper_state(&self.plant.truth().state)
    }

    /// One control step then one plant step; `mission` is evaluated at the mission time.
    pub fn step_with(&mut self, state: State, mission: Option<&dyn Fn(f64) -> Reference>) -> Outputs {
        let t = self.time_s();
        let mission_reference = match (self.fc.mission_time_s(t), mission) {
            (Some(tm), Some(f)) => Some(f(tm)),
            (None, Some(f)) => Some(f(0.0)),
            _ => None,
        };
        let inputs = Inputs {
            time_s: t,
            state,
            force_cmd_n: self.force_n,
            sim_link_alive: self.sim_link_alive,
            gcs_silence_s: self.gcs_silence_s,
            mission_reference,
        };
        let out = self.fc.step(&inputs, &self.params);
        while let Some(n) = self.fc.pop_notice() {
            self.notices.push(n);
        }
        if out.just_armed {
            self.dobc.reset_observer(&out.control_state);
            self.det.reset();
        }
        if out.armed {
            self.dobc.set_law(self.params.law());
            self.dobc.set_gains(self.params.gains(), &out.control_state);
            self.status = self.dobc.step(&out.control_state, &out.reference);
            self.force_n = self.status.force_n;
            let dp = DetectorParams::from_params(&self.params, self.vehicle.hover_force_n());
            for e in self.det.update(t, &self.status.df_hat, &self.status.force_n, &dp).iter() {
                self.events.push(*e);
            }
        } else {
            self.force_n = Vec4::zeros();
        }
        self.plant.step(DT, &self.force_n);
        self.k += 1;
        self.out = Some(out);
        out
    }

    pub fn step(&mut self) -> Outputs {
        let s = self.state();
        self.step_with(s, None)
    }

    pub fn run_for(&mut self, seconds: f64) -> Outputs {
        let n = (seconds / DT).round() as u64;
        let mut out = self.step();
        for _ in 1..n {
            out = self.step();
        }
        out
    }

    pub fn has_notice(&self, text: &str) -> bool {
        self.notices.iter().any(|n| n.text.as_str().contains(text))
    }
}
