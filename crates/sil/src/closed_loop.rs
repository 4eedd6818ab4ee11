//! The closed loop in one process, exactly as `docs/paper-scenario.md` defines it.
//!
//! At t_k = k dt the controller samples the plant's truth (through the scenario's state noise,
//! if any), evaluates the reference, and runs one [`Dobc::step`] (observer estimate, eq. (13)
//! corrected; law, eq. (25); limiting to [0, F_max]; observer advance). The plant is then
//! integrated over [t_k, t_k + dt] with the limited force held (zero-order hold, RK4 inside the
//! plant). Samples k = 0 … N are logged; there is no plant step after the last one.
//!
//! A scenario that flies the outer position loop (`reference.x_m`/`y_m` or `[[waypoint]]`s,
//! rigid body only) runs [`run_position_in_process`]: at each sample the horizontal reference
//! (terms, or the waypoint follower given the vehicle's position) and the plant's true
//! horizontal position and velocity go through [`scenario::PositionFrontEnd`] (the
//! `fcs::position::PositionLoop` the autopilot also flies), whose φd, θd and derivatives
//! replace the first two axes of the reference before the same [`ClosedLoop::control`]. The scenario's state noise has no horizontal terms, so the loop sees
//! the true horizontal state.
//!
//! A scenario with `sim.state = "estimator"` flies on the onboard estimator instead
//! ([`ClosedLoop::with_estimator`]): at each sample the plant's simulated `HIL_SENSOR` reading
//! (`Sensors::sample`, the stream plant-sim sends) and, at 8 Hz, its GPS fix go through
//! `scenario::OnboardEstimator` (the filter the autopilot runs), whose estimate is the state
//! the controller and the position loop see.
//!
//! No heap allocation per step: the sample log is reserved up front (tested in
//! `tests/no_allocation_in_step.rs`).

use crate::record::{RunRecord, Sample};
use dobc::kinematics::RigidState;
use dobc::kinematics::paper_state;
use dobc::recovery::{LandingGains, RecoveryGains, YawDrag};
use dobc::{Dobc, Gains, Law, Model, Reference, State};
use fcs::detector::{DetectorParams, FaultDetector};
use fcs::recovery_switch::RecoverySwitch;
pub use fcs::recovery_switch::{RECOVERY_LOSS_FRACTION, RECOVERY_PERSIST_S, RecoveryStatus};
use plant::Plant;
use plant::sensors::{Gps, Sensors};
use scenario::{OnboardEstimator, PositionFrontEnd, Scenario};
use std::time::Instant;

/// A plant, the sensors the controller looks through, and the controller, stepped in lockstep
/// at a fixed period.
///
/// Call [`ClosedLoop::control`] at each sample, then [`ClosedLoop::advance`] to integrate the
/// plant to the next sample.
pub struct ClosedLoop {
    plant: Box<dyn Plant + Send>,
    sensors: Sensors,
    controller: Dobc,
    dt_s: f64,
    k: u64,
    /// The true and the observed state at the current sample.
    true_state: State,
    seen_state: State,
    /// The full state the controller sees, when state noise makes it differ from the truth.
    seen_rigid: Option<RigidState>,
    /// Complete-loss recovery, when the scenario asks for it.
    recovery: Option<RecoveryHook>,
    /// `sim.state = "estimator"`: the GPS and the onboard estimator the controller sees
    /// through (the scenario's state noise is then unused), and its latest estimate.
    onboard: Option<Onboard>,
}

/// The sensors-to-state path of an estimator scenario: the same `HIL_SENSOR` stream as
/// plant-sim sends (`Sensors::sample`), the GPS at 8 Hz, and the filter.
#[derive(Debug, Clone)]
struct Onboard {
    gps: Gps,
    filter: OnboardEstimator,
    seen: dobc::kinematics::RigidState,
}

impl Onboard {
    /// Feeds the sample at the plant's current time and returns the truth and the estimate
    /// in paper coordinates.
    fn observe(&mut self, plant: &dyn Plant, sensors: &mut Sensors) -> (State, State) {
        let truth = plant.truth();
        self.filter.sensors(&sensors.sample(&truth));
        if let Some(fix) = self.gps.sample_if_due(&truth) {
            self.filter.gps(&fix);
        }
        self.seen = self.filter.state();
        (paper_state(&truth.state), paper_state(&self.seen))
    }
}

impl std::fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("truth", &self.plant.truth())
            .field("controller", &self.controller)
            .field("dt_s", &self.dt_s)
            .field("k", &self.k)
            .finish()
    }
}

impl ClosedLoop {
    /// A loop around `plant` at period `dt_s`. The controller's observer starts with ΔF̂ = 0 at
    /// the first state it sees (ẑ(0) = −P(ξ(0)), docs/paper-scenario.md).
    pub fn new(
        plant: Box<dyn Plant + Send>,
        mut sensors: Sensors,
        model: Model,
        gains: Gains,
        law: Law,
        dt_s: f64,
    ) -> Self {
        let (true_state, seen_state, seen_rigid) = observe(plant.as_ref(), &mut sensors);
        let controller = Dobc::new(model, gains, law, dt_s, &seen_state);
        Self {
            plant,
            sensors,
            controller,
            dt_s,
            k: 0,
            true_state,
            seen_state,
            seen_rigid,
            recovery: None,
            onboard: None,
        }
    }

    /// Flies on the onboard estimator instead of the state noise: from now on the controller
    /// sees `filter`'s estimate from the sensors (`Sensors::sample`) and `gps`; the observer
    /// restarts at the first estimate (ΔF̂ = 0 there). Call before the first step.
    pub fn with_estimator(mut self, gps: Gps, filter: OnboardEstimator) -> Self {
        let mut onboard = Onboard {
            gps,
            filter,
            seen: dobc::kinematics::RigidState::default(),
        };
        (self.true_state, self.seen_state) =
            onboard.observe(self.plant.as_ref(), &mut self.sensors);
        self.seen_rigid = Some(onboard.seen);
        self.controller.reset_observer(&self.seen_state);
        self.onboard = Some(onboard);
        self
    }

    /// The NED position and velocity the controller sees: the estimate on an estimator
    /// scenario, else the plant's truth (the state noise has no horizontal terms).
    pub fn seen_position_velocity_ned(&self) -> ([f64; 3], [f64; 3]) {
        let s = match &self.onboard {
            Some(o) => o.seen,
            None => self.plant.truth().state,
        };
        let (p, v) = (s.position_ned_m, s.velocity_ned_m_s);
        ([p.x, p.y, p.z], [v.x, v.y, v.z])
    }

    /// Arms complete-loss recovery: the fault detector watches the observer's estimate, and
    /// once it isolates a motor whose estimated loss is at least [`RECOVERY_LOSS_FRACTION`] of
    /// its command, the relaxed-hover controller ([`dobc::recovery::Recovery`]) flies on the
    /// other three rotors. `drag` is the rotational damping it assumes.
    pub fn with_recovery(
        mut self,
        vehicle: dobc::Vehicle,
        drag: YawDrag,
        gains: RecoveryGains,
    ) -> Self {
        let detector_params =
            DetectorParams::from_params(&fcs::params::ParamStore::new(), vehicle.hover_force_n());
        self.recovery = Some(RecoveryHook {
            detector: FaultDetector::new(),
            detector_params,
            switch: RecoverySwitch::new(vehicle, drag, gains),
        });
        self
    }

    /// The recovery's landing: descent `gains`, the land command at `at_s` (taking effect once
    /// switched) and the failsafe landing `after_switch_s` after the switch. Without a call the
    /// recovery holds its spinning hover to the end.
    pub fn with_recovery_landing(
        mut self,
        gains: LandingGains,
        at_s: Option<f64>,
        after_switch_s: Option<f64>,
    ) -> Self {
        if let Some(h) = self.recovery.take() {
            self.recovery = Some(RecoveryHook {
                switch: h.switch.with_landing(gains, at_s, after_switch_s),
                ..h
            });
        }
        self
    }

    /// The recovery's timeline so far (`None` without [`ClosedLoop::with_recovery`]).
    pub fn recovery_status(&self) -> Option<RecoveryStatus> {
        self.recovery.as_ref().map(|h| h.switch.status())
    }

    /// Horizontal position (north, east) [m] the recovery holds; without one it holds where
    /// the vehicle was at the switch.
    pub fn set_recovery_target_ne(&mut self, ne_m: [f64; 2]) {
        if let Some(h) = &mut self.recovery {
            h.switch.set_target_ne(ne_m);
        }
    }

    /// The loop for `scenario` flown by `law`: the scenario's plant, noise and seed, model,
    /// gains and period.
    pub fn for_scenario(scenario: &Scenario, law: Law) -> Self {
        let mut cl = Self::new(
            scenario.build_plant(),
            Sensors::new(scenario.noise, scenario.seed),
            scenario.model,
            scenario.gains,
            law,
            scenario.dt_s,
        );
        if let Some(filter) = OnboardEstimator::for_scenario(scenario) {
            cl = cl.with_estimator(Gps::new(scenario.gps_noise, scenario.seed), filter);
        }
        let cl = match (scenario.recovery, &scenario.plant) {
            (Some(gains), scenario::PlantKind::RigidBody(o)) => cl.with_recovery(
                scenario.vehicle,
                YawDrag {
                    linear_n_m_s_rad: o.angular_damping_n_m_s_rad.into(),
                    quadratic_n_m_s2_rad2: o.angular_drag_n_m_s2_rad2.into(),
                },
                gains,
            ),
            _ => cl,
        };
        match scenario.recovery_landing {
            Some(l) => cl.with_recovery_landing(l.gains, l.at_s, l.after_switch_s),
            None => cl,
        }
    }

    /// The current sample time t_k = k dt [s].
    pub fn time_s(&self) -> f64 {
        self.k as f64 * self.dt_s
    }

    /// The control step at the current sample t_k, with the reference at t_k. Returns what was
    /// logged. Call once per sample, then [`ClosedLoop::advance`].
    pub fn control(&mut self, reference: &Reference) -> Sample {
        let t_s = self.time_s();
        let status = self.controller.step(&self.seen_state, reference);
        let mut force_n = status.force_n;
        let mut saturated = status.saturated;
        if let Some(hook) = &mut self.recovery {
            let seen = self.seen_rigid.unwrap_or_else(|| self.plant.truth().state);
            if let Some(out) = hook.step(t_s, &status, reference.pos[3], &seen) {
                force_n = out.force_n;
                saturated = out.saturated;
            }
        }
        Sample {
            t_s,
            state: self.seen_state,
            true_state: self.true_state,
            reference: *reference,
            df_hat_n: status.df_hat,
            df_true_n: self.plant.faults().delta_f(t_s, &force_n),
            force_n,
            force_demand_n: status.force_demand_n,
            saturated,
            s1: status.s1,
            s2: status.s2,
        }
    }

    /// Integrates the plant over [t_k, t_k + dt] with the last commanded (limited) force held,
    /// and samples the new truth.
    pub fn advance(&mut self) {
        let force_n = self
            .recovery
            .as_ref()
            .and_then(|h| h.switch.force_n().copied())
            .unwrap_or(self.controller.last().force_n);
        self.plant.step(self.dt_s, &force_n);
        self.k += 1;
        (self.true_state, self.seen_state, self.seen_rigid) = match &mut self.onboard {
            Some(o) => {
                let (t, seen) = o.observe(self.plant.as_ref(), &mut self.sensors);
                (t, seen, Some(o.seen))
            }
            None => observe(self.plant.as_ref(), &mut self.sensors),
        };
    }

    /// The plant.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// The controller.
    pub fn controller(&self) -> &Dobc {
        &self.controller
    }
}

/// The detector beside the law and the shared switch ([`fcs::recovery_switch`], the one the
/// autopilot flies).
#[derive(Debug)]
struct RecoveryHook {
    detector: FaultDetector,
    detector_params: DetectorParams,
    switch: RecoverySwitch,
}

impl RecoveryHook {
    /// Updates the detector with the law's step (until the switch); once switched, the
    /// recovery's output. The recovery controller reads the plant's truth (the scenario's state
    /// noise is not applied to it: no quaternion noise model exists yet).
    fn step(
        &mut self,
        t_s: f64,
        status: &dobc::StepStatus,
        h_ref_m: f64,
        truth: &dobc::kinematics::RigidState,
    ) -> Option<dobc::recovery::RecoveryOutput> {
        if !self.switch.switched() {
            self.detector
                .update(t_s, &status.df_hat, &status.force_n, &self.detector_params);
        }
        self.switch
            .step(t_s, status, &self.detector, h_ref_m, truth)
    }
}

/// The true paper state and the one the controller sees. Without state noise they are the same
/// and come straight from [`Plant::paper_state`] (no quaternion round trip for the paper plant,
/// which is most of the cost of a step; the round trip changes ξ by ~1e-16).
fn observe(plant: &dyn Plant, sensors: &mut Sensors) -> (State, State, Option<RigidState>) {
    if sensors.noise().has_state_noise() {
        let truth = plant.truth();
        let seen = sensors.observe_state(&truth.state);
        (paper_state(&truth.state), paper_state(&seen), Some(seen))
    } else {
        let s = plant.paper_state();
        (s, s, None)
    }
}

/// Runs `closed_loop` for samples k = 0 … `steps` with the reference `reference(t_k)`, and
/// returns the record. The wall time covers the loop and its logging.
pub fn simulate(
    closed_loop: ClosedLoop,
    steps: u64,
    reference: impl FnMut(f64) -> Reference,
) -> RunRecord {
    simulate_with_progress(closed_loop, steps, reference, &mut |_| {})
}

/// [`simulate`], calling `progress` with the time of every [`PROGRESS_EVERY_STEPS`]-th sample.
fn simulate_with_progress(
    closed_loop: ClosedLoop,
    steps: u64,
    reference: impl FnMut(f64) -> Reference,
    progress: &mut dyn FnMut(f64),
) -> RunRecord {
    let law = closed_loop.controller().law();
    let mut samples = Vec::with_capacity(usize::try_from(steps).map_or(0, |n| n.saturating_add(1)));
    let wall_s = simulate_with(closed_loop, steps, reference, |s| {
        if samples.len() as u64 % PROGRESS_EVERY_STEPS == 0 {
            progress(s.t_s);
        }
        samples.push(*s);
    });
    RunRecord {
        law,
        samples,
        wall_s,
        position: Vec::new(),
    }
}

/// [`simulate`] without a log: each sample goes to `sink` in time order, as it is flown.
/// Returns the wall time of the loop [s].
pub fn simulate_with(
    mut closed_loop: ClosedLoop,
    steps: u64,
    mut reference: impl FnMut(f64) -> Reference,
    mut sink: impl FnMut(&Sample),
) -> f64 {
    let start = Instant::now();
    for k in 0..=steps {
        let r = reference(closed_loop.time_s());
        sink(&closed_loop.control(&r));
        if k < steps {
            closed_loop.advance();
        }
    }
    start.elapsed().as_secs_f64()
}

/// Runs `closed_loop` for samples k = 0 … `steps` with φd, θd from `front` (the position loop)
/// and ψd, hd from the scenario, and returns the record with its position samples.
pub fn simulate_position(
    closed_loop: ClosedLoop,
    steps: u64,
    front: PositionFrontEnd,
) -> RunRecord {
    simulate_position_with_progress(closed_loop, steps, front, &mut |_| {})
}

/// Steps between two calls of a flight's progress hook (1 s of flight at 1 kHz).
pub const PROGRESS_EVERY_STEPS: u64 = 1000;

/// [`simulate_position`], calling `progress` with the sim time every
/// [`PROGRESS_EVERY_STEPS`] steps.
fn simulate_position_with_progress(
    mut closed_loop: ClosedLoop,
    steps: u64,
    mut front: PositionFrontEnd,
    progress: &mut dyn FnMut(f64),
) -> RunRecord {
    let law = closed_loop.controller().law();
    let n = usize::try_from(steps).map_or(0, |n| n.saturating_add(1));
    let mut samples = Vec::with_capacity(n);
    let mut position = Vec::with_capacity(n);
    let start = Instant::now();
    for k in 0..=steps {
        let (p, v) = closed_loop.seen_position_velocity_ned();
        let (r, p) = front.reference(closed_loop.time_s(), p, v);
        closed_loop.set_recovery_target_ne(p.reference.pos_ne_m);
        samples.push(closed_loop.control(&r));
        position.push(p);
        if k < steps {
            closed_loop.advance();
        }
        if k % PROGRESS_EVERY_STEPS == 0 {
            progress(closed_loop.time_s());
        }
    }
    RunRecord {
        law,
        samples,
        wall_s: start.elapsed().as_secs_f64(),
        position,
    }
}

/// Runs `scenario` in this process with `law` flying: t_k = k dt for k = 0 … `scenario.steps`.
/// Scenarios with horizontal position references or waypoints fly the position loop
/// ([`simulate_position`]); the others their attitude references ([`simulate`]).
pub fn run_in_process(scenario: &Scenario, law: Law) -> RunRecord {
    run_in_process_with_progress(scenario, law, &mut |_| {})
}

/// [`run_in_process`], calling `progress` with the sim time flown every
/// [`PROGRESS_EVERY_STEPS`] steps (what `sil batch`'s progress bar follows).
pub fn run_in_process_with_progress(
    scenario: &Scenario,
    law: Law,
    progress: &mut dyn FnMut(f64),
) -> RunRecord {
    if let Some(front) = PositionFrontEnd::for_scenario(scenario) {
        return simulate_position_with_progress(
            ClosedLoop::for_scenario(scenario, law),
            scenario.steps,
            front,
            progress,
        );
    }
    let reference = &scenario.reference;
    simulate_with_progress(
        ClosedLoop::for_scenario(scenario, law),
        scenario.steps,
        |t| reference.eval(t),
        progress,
    )
}
