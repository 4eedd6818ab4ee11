//! A closed loop for the integration tests: a plant from `ftquad-plant` (dev-dependency
//! only), `dobc::Dobc`, and the fcs pieces wired as the autopilot wires them.
#![allow(dead_code)]

use dobc::kinematics::{RigidState, paper_state, rigid_state};
use dobc::{Dobc, Model, Reference, State, StepStatus, Vec4, Vehicle};
use fcs::detector::{DetectorEvent, DetectorParams, FaultDetector};
use fcs::modes::{FlightControl, Inputs, Outputs};
use fcs::params::ParamStore;

use fcs::text::Notice;
use plant::sensors::{SensorNoise, Sensors};
use plant::{FaultEvent, FaultKind, FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};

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
    pub sensors: Option<Sensors>,
    /// Pass the true horizontal position and velocity to `fcs` (position-holding modes).
    pub position: bool,
}

impl Sim {
    /// The rigid body with ground contact, resting on the ground, disarmed.
    pub fn rigid_on_ground(faults: FaultSchedule) -> Self {
        let vehicle = Vehicle::paper();
        let plant = RigidBody::new(
            vehicle,
            RigidState::default(),
            faults,
            RigidBodyOptions::default(),
        );
        Self::with(Box::new(plant), vehicle, false)
    }

    /// The paper plant hovering at `h_m`, armed in hold.
    pub fn paper_hover(h_m: f64, faults: FaultSchedule) -> Self {
        let vehicle = Vehicle::paper();
        let s = State::new(Vec4::new(0.0, 0.0, 0.0, h_m), Vec4::zeros());
        let plant = PaperPlant::new(Model::new(vehicle).unwrap(), s, faults);
        let mut sim = Self::with(Box::new(plant), vehicle, false);
        sim.fc
            .command(fcs::modes::Command::Arm, 0.0, &s, true, &sim.params)
            .unwrap();
        sim
    }

    /// The rigid body in free flight (no ground) hovering at `h_m`, armed in hold.
    pub fn rigid_hover(h_m: f64, faults: FaultSchedule) -> Self {
        let vehicle = Vehicle::paper();
        let s = State::new(Vec4::new(0.0, 0.0, 0.0, h_m), Vec4::zeros());
        let options = RigidBodyOptions {
            ground_contact: false,
            ..RigidBodyOptions::default()
        };
        let plant = RigidBody::new(
            vehicle,
            rigid_state(&s, [0.0, 0.0], [0.0, 0.0]),
            faults,
            options,
        );
        let mut sim = Self::with(Box::new(plant), vehicle, false);
        sim.fc
            .command(fcs::modes::Command::Arm, 0.0, &s, true, &sim.params)
            .unwrap();
        sim
    }

    pub fn with(plant: Box<dyn Plant>, vehicle: Vehicle, _armed: bool) -> Self {
        let params = ParamStore::new();
        let state = paper_state(&plant.truth().state);
        let dobc = Dobc::new(
            Model::new(vehicle).unwrap(),
            params.gains(),
            params.law(),
            DT,
            &state,
        );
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
            sensors: None,
            position: false,
        }
    }

    /// Gives the flight control the default position loop at this loop's period and the true
    /// horizontal state each step.
    pub fn with_position(mut self) -> Self {
        let pl = fcs::position::PositionLoop::new(fcs::position::PositionConfig::default(), DT)
            .expect("default position loop");
        self.fc.set_position_loop(pl);
        self.position = true;
        self
    }

    /// The true horizontal state (north, east).
    pub fn horizontal(&self) -> fcs::position::HorizontalState {
        let s = self.plant.truth().state;
        fcs::position::HorizontalState {
            pos_ne_m: [s.position_ned_m.x, s.position_ned_m.y],
            vel_ne_m_s: [s.velocity_ned_m_s.x, s.velocity_ned_m_s.y],
        }
    }

    pub fn time_s(&self) -> f64 {
        self.k as f64 * DT
    }

    /// The true state in the paper's coordinates.
    pub fn state(&self) -> State {
        paper_state(&self.plant.truth().state)
    }

    /// What the controller sees: the truth through the noise model, if any.
    pub fn measured_state(&mut self) -> State {
        let truth = self.plant.truth().state;
        match &mut self.sensors {
            Some(s) => paper_state(&s.observe_state(&truth)),
            None => paper_state(&truth),
        }
    }

    /// One control step then one plant step; `mission` is evaluated at the mission time.
    pub fn step_with(
        &mut self,
        state: State,
        mission: Option<&dyn Fn(f64) -> Reference>,
    ) -> Outputs {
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
            horizontal: self.position.then(|| self.horizontal()),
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
            for e in self
                .det
                .update(t, &self.status.df_hat, &self.status.force_n, &dp)
                .iter()
            {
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
        let s = self.measured_state();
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

    /// Takes off to `alt_m` above home now (the command must be accepted).
    pub fn take_off(&mut self, alt_m: f64) {
        let state = self.state();
        self.fc
            .command(
                fcs::modes::Command::Takeoff {
                    alt_above_home_m: Some(alt_m),
                },
                self.time_s(),
                &state,
                true,
                &self.params,
            )
            .unwrap();
    }

    pub fn has_notice(&self, text: &str) -> bool {
        self.notices.iter().any(|n| n.text.as_str().contains(text))
    }
}

/// The paper's references, exactly (docs/paper-scenario.md).
pub fn paper_reference(t: f64) -> Reference {
    use dobc::kinematics::smoothstep5;
    let (s, ds, dds) = smoothstep5(t / 5.0);
    let (w, dw, ddw) = smoothstep5((t - 5.0) / 2.0);
    let (sn, cs) = (0.5 * (t - 5.0)).sin_cos();
    let h = 5.0 * s + 0.5 * sn * w;
    let dh = ds + 0.25 * cs * w + 0.25 * sn * dw;
    let ddh = dds / 5.0 - 0.125 * sn * w + 0.25 * cs * dw + 0.125 * sn * ddw;
    Reference {
        pos: Vec4::new(
            0.1 * (0.5 * t).sin(),
            0.05 * (1.0 - (0.5 * t).cos()),
            0.05 * (1.0 - (0.25 * t).cos()),
            h,
        ),
        vel: Vec4::new(
            0.05 * (0.5 * t).cos(),
            0.025 * (0.5 * t).sin(),
            0.0125 * (0.25 * t).sin(),
            dh,
        ),
        acc: Vec4::new(
            -0.025 * (0.5 * t).sin(),
            0.0125 * (0.5 * t).cos(),
            0.003125 * (0.25 * t).cos(),
            ddh,
        ),
    }
}

/// Which plant a measurement flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantKind {
    /// The paper's model, eq. (1)/(7).
    Paper,
    /// The 6-DoF rigid body, free flight (no ground), instantaneous motors.
    Rigid,
    /// The rigid body with a 20 ms first-order motor lag.
    RigidLag,
}

impl PlantKind {
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Paper => "paper",
            PlantKind::Rigid => "rigid body",
            PlantKind::RigidLag => "rigid body, 20 ms motor lag",
        }
    }
}

/// Noise on the state the controller sees (ODOMETRY), a moderate IMU/estimator level.
pub fn moderate_noise() -> SensorNoise {
    SensorNoise {
        attitude_std_rad: 1e-3,
        rate_std_rad_s: 2e-3,
        altitude_std_m: 5e-3,
        climb_rate_std_m_s: 1e-2,
        ..SensorNoise::default()
    }
}

/// Parameter overrides for measurements, from `FTQUAD_FD="NAME=value,NAME=value"`.
pub fn overrides(p: &mut ParamStore) {
    if let Ok(spec) = std::env::var("FTQUAD_FD") {
        for kv in spec.split(',').filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').expect("NAME=value");
            p.set(k, v.parse().expect("number"))
                .expect("valid parameter");
        }
    }
}

fn sim_for(kind: PlantKind, initial: &State, faults: FaultSchedule) -> Sim {
    let vehicle = Vehicle::paper();
    let plant: Box<dyn Plant> = match kind {
        PlantKind::Paper => Box::new(PaperPlant::new(
            Model::new(vehicle).unwrap(),
            *initial,
            faults,
        )),
        PlantKind::Rigid | PlantKind::RigidLag => {
            let options = RigidBodyOptions {
                ground_contact: false,
                motor_time_constant_s: if kind == PlantKind::RigidLag {
                    0.02
                } else {
                    0.0
                },
                ..RigidBodyOptions::default()
            };
            Box::new(RigidBody::new(
                vehicle,
                rigid_state(initial, [0.0, 0.0], [0.0, 0.0]),
                faults,
                options,
            ))
        }
    };
    let mut sim = Sim::with(plant, vehicle, false);
    sim.params.set("COM_DISARM_PRFLT", 0.0).unwrap();
    overrides(&mut sim.params);
    sim
}

/// One fault-detection measurement.
#[derive(Debug, Clone, Copy)]
pub struct Detection {
    /// The faulted motor (0-based).
    pub motor: usize,
    /// Fraction of the commanded force lost.
    pub fraction: f64,
    /// Ramp-in time (0 = abrupt) [s].
    pub ramp_s: f64,
    /// First motor flagged, and when (after onset) [s].
    pub first: Option<(usize, f64)>,
    /// Time after onset at which the true loss first exceeded the trigger level [s].
    pub true_crossing_s: Option<f64>,
    /// Any other motor flagged during the run.
    pub wrong_motor_flagged: bool,
    /// The size reported at detection [N] and as a fraction.
    pub reported_at_detection: (f64, f64),
    /// The last size reported (Detected or Changed) [N], fraction, and the true loss then [N].
    pub reported_last: (f64, f64, f64),
}

pub const ONSET_S: f64 = 2.0;

/// Hover at 5 m in hold; at ONSET_S, `motor` loses `fraction` of its commanded force, ramped
/// over `ramp_s`; run until ONSET_S + ramp_s + 3 s.
pub fn measure_detection(
    kind: PlantKind,
    motor: usize,
    fraction: f64,
    ramp_s: f64,
    noise: Option<(SensorNoise, u64)>,
) -> Detection {
    let s0 = State::new(Vec4::new(0.0, 0.0, 0.0, 5.0), Vec4::zeros());
    let faults = FaultSchedule::new(vec![FaultEvent {
        motor,
        start_s: ONSET_S,
        ramp_s,
        end_s: None,
        kind: FaultKind::Partial { fraction },
    }]);
    let mut sim = sim_for(kind, &s0, faults);
    sim.sensors = noise.map(|(n, seed)| Sensors::new(n, seed));
    sim.fc
        .command(fcs::modes::Command::Arm, 0.0, &s0, true, &sim.params)
        .unwrap();
    let trigger = DetectorParams::from_params(&sim.params, vehicle_hover()).trigger_n;
    let mut d = Detection {
        motor,
        fraction,
        ramp_s,
        first: None,
        true_crossing_s: None,
        wrong_motor_flagged: false,
        reported_at_detection: (0.0, 0.0),
        reported_last: (0.0, 0.0, 0.0),
    };
    let n = ((ONSET_S + ramp_s + 3.0) / DT).round() as u64;
    let mut seen = 0;
    for _ in 0..n {
        sim.step();
        let t = sim.time_s();
        let true_loss = -sim.plant.truth().delta_f_n[motor];
        if d.true_crossing_s.is_none() && true_loss > trigger {
            d.true_crossing_s = Some(t - ONSET_S);
        }
        for e in &sim.events[seen..] {
            match *e {
                DetectorEvent::Detected {
                    motor_index,
                    time_s,
                    loss_n,
                    loss_frac,
                } => {
                    if d.first.is_none() {
                        d.first = Some((motor_index, time_s - ONSET_S));
                        d.reported_at_detection = (loss_n, loss_frac);
                    }
                    if motor_index != motor {
                        d.wrong_motor_flagged = true;
                    } else {
                        d.reported_last = (loss_n, loss_frac, true_loss);
                    }
                }
                DetectorEvent::Changed {
                    motor_index,
                    loss_n,
                    loss_frac,
                    ..
                } if motor_index == motor => {
                    d.reported_last = (loss_n, loss_frac, true_loss);
                }
                DetectorEvent::Changed { .. } => {}
                DetectorEvent::Cleared { .. } => {}
            }
        }
        seen = sim.events.len();
    }
    d
}

fn vehicle_hover() -> f64 {
    Vehicle::paper().hover_force_n()
}

/// A healthy flight along the paper's references (mission mode) for `seconds`.
#[derive(Debug, Clone, Copy)]
pub struct FalseAlarms {
    /// Detections (all false).
    pub detections: usize,
    /// Largest filtered loss seen on any motor [N] (the trigger is 0.39 N by default).
    pub max_loss_n: f64,
    /// Largest |altitude error| [m] (shows the loop flew the references).
    pub max_alt_err_m: f64,
    /// RMS of the filtered loss estimate over all motors [N].
    pub rms_loss_n: f64,
}

pub fn false_alarm_run(
    kind: PlantKind,
    seconds: f64,
    noise: Option<(SensorNoise, u64)>,
) -> FalseAlarms {
    let s0 = State::default();
    let mut sim = sim_for(kind, &s0, FaultSchedule::default());
    sim.sensors = noise.map(|(n, seed)| Sensors::new(n, seed));
    sim.fc = FlightControl::new_mission_armed(&sim.vehicle, &s0, 0.0);
    let traj: &dyn Fn(f64) -> Reference = &paper_reference;
    let n = (seconds / DT).round() as u64;
    let mut r = FalseAlarms {
        detections: 0,
        max_loss_n: 0.0,
        max_alt_err_m: 0.0,
        rms_loss_n: 0.0,
    };
    let (mut sum2, mut count) = (0.0, 0.0);
    for _ in 0..n {
        let s = sim.measured_state();
        let out = sim.step_with(s, Some(traj));
        if sim.time_s() > 0.5 {
            r.max_loss_n = r.max_loss_n.max(sim.det.loss_n().max());
            sum2 += sim.det.loss_n().norm_squared() / 4.0;
            count += 1.0;
        }
        r.max_alt_err_m = r
            .max_alt_err_m
            .max((sim.state().xi1[3] - out.reference.pos[3]).abs());
    }
    r.rms_loss_n = (sum2 / count).sqrt();
    r.detections = sim
        .events
        .iter()
        .filter(|e| matches!(e, DetectorEvent::Detected { .. }))
        .count();
    r
}
