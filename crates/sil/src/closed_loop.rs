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
//! No heap allocation per step: the sample log is reserved up front (tested in
//! `tests/no_allocation_in_step.rs`).

use crate::record::{RunRecord, Sample};
use dobc::kinematics::RigidState;
use dobc::kinematics::paper_state;
use dobc::recovery::{Landing, LandingGains, Recovery, RecoveryGains, RecoveryTarget, YawDrag};
use dobc::{Dobc, Gains, Law, Model, Reference, State};
use fcs::detector::{DetectorParams, FaultDetector};
use plant::Plant;
use plant::sensors::Sensors;
use scenario::{PositionFrontEnd, Scenario};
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
        }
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
            vehicle,
            drag,
            gains,
            detector: FaultDetector::new(),
            detector_params,
            detected_s: None,
            total_since: None,
            switch: None,
            target_ne_m: None,
            force_n: None,
            landing: Landing::new(LandingGains::default()).ok(),
            land_at_s: None,
            land_after_s: None,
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
        if let Some(h) = &mut self.recovery {
            h.landing = Landing::new(gains).ok();
            h.land_at_s = at_s;
            h.land_after_s = after_switch_s;
        }
        self
    }

    /// The recovery's timeline so far (`None` without [`ClosedLoop::with_recovery`]).
    pub fn recovery_status(&self) -> Option<RecoveryStatus> {
        self.recovery.as_ref().map(|h| RecoveryStatus {
            detected_s: h.detected_s,
            switched_s: h.switch.as_ref().map(|(t, _)| *t),
            lost_motor: h.switch.as_ref().map(|(_, r)| r.roles().lost),
            land_commanded_s: h.landing.as_ref().and_then(Landing::commanded_s),
            landed_s: h.landing.as_ref().and_then(Landing::landed_s),
        })
    }

    /// Horizontal position (north, east) [m] the recovery holds; without one it holds where
    /// the vehicle was at the switch.
    pub fn set_recovery_target_ne(&mut self, ne_m: [f64; 2]) {
        if let Some(h) = &mut self.recovery {
            h.target_ne_m = Some(ne_m);
        }
    }

    /// The loop for `scenario` flown by `law`: the scenario's plant, noise and seed, model,
    /// gains and period.
    pub fn for_scenario(scenario: &Scenario, law: Law) -> Self {
        let cl = Self::new(
            scenario.build_plant(),
            Sensors::new(scenario.noise, scenario.seed),
            scenario.model,
            scenario.gains,
            law,
            scenario.dt_s,
        );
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
            .and_then(|h| h.force_n)
            .unwrap_or(self.controller.last().force_n);
        self.plant.step(self.dt_s, &force_n);
        self.k += 1;
        (self.true_state, self.seen_state, self.seen_rigid) =
            observe(self.plant.as_ref(), &mut self.sensors);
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

/// The fraction of its command a flagged motor's estimated loss must reach before the recovery
/// takes over: a loss this large leaves no yaw-balanced hover on a quad.
pub const RECOVERY_LOSS_FRACTION: f64 = 0.9;

/// How long the observer's estimate alone must say "total loss" on one motor (and not on the
/// others) before the recovery takes over [s].
pub const RECOVERY_PERSIST_S: f64 = 0.02;

/// When the recovery noticed and took over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryStatus {
    /// First time the detector flagged a motor [s].
    pub detected_s: Option<f64>,
    /// Time the relaxed-hover controller took over [s].
    pub switched_s: Option<f64>,
    /// The motor it flies without (0-based).
    pub lost_motor: Option<usize>,
    /// Time the landing was commanded (timeline or failsafe) [s].
    pub land_commanded_s: Option<f64>,
    /// Time the rotors stopped on the ground [s].
    pub landed_s: Option<f64>,
}

/// The detector, the switch and the recovery controller beside the law.
#[derive(Debug)]
struct RecoveryHook {
    vehicle: dobc::Vehicle,
    drag: YawDrag,
    gains: RecoveryGains,
    detector: FaultDetector,
    detector_params: DetectorParams,
    detected_s: Option<f64>,
    /// The motor whose estimate says "total loss" and since when.
    total_since: Option<(usize, f64)>,
    switch: Option<(f64, Recovery)>,
    target_ne_m: Option<[f64; 2]>,
    /// The forces to hold over the next step once switched.
    force_n: Option<dobc::Vec4>,
    /// The landing phase after the switch.
    landing: Option<Landing>,
    /// Land command time [s] and failsafe delay after the switch [s].
    land_at_s: Option<f64>,
    land_after_s: Option<f64>,
}

impl RecoveryHook {
    /// Updates the detector with the law's step; once switched, the recovery's output.
    /// The recovery controller reads the state the controller sees (`truth`: the plant's truth
    /// through the scenario's state noise, if any).
    fn step(
        &mut self,
        t_s: f64,
        status: &dobc::StepStatus,
        h_ref_m: f64,
        truth: &dobc::kinematics::RigidState,
    ) -> Option<dobc::recovery::RecoveryOutput> {
        if self.switch.is_none() {
            self.detector
                .update(t_s, &status.df_hat, &status.force_n, &self.detector_params);
            let flagged = self.detector.flagged();
            if self.detected_s.is_none() && flagged.iter().any(|f| *f) {
                self.detected_s = Some(t_s);
            }
            // The estimate's own path: motor i's estimated loss −ΔF̂ᵢ has stayed at or above
            // RECOVERY_LOSS_FRACTION of its command for RECOVERY_PERSIST_S while every other
            // motor's stays below a third of its own. Faster than the detector's flag (which
            // also waits for FD_TRIG_S on a low-passed estimate): a lost rotor's corner drops
            // with nothing that can lift it until the spin builds up, so every millisecond
            // before the switch is tilt to recover from (docs/math.md).
            let df = &status.df_hat;
            let cmd = &status.force_n;
            let total = |i: usize| -df[i] >= RECOVERY_LOSS_FRACTION * cmd[i].max(1e-9);
            let quiet = |i: usize| df[i].abs() < cmd[i].max(1e-9) / 3.0;
            let candidate = (0..4).find(|&i| total(i) && (0..4).all(|j| j == i || quiet(j)));
            match (candidate, self.total_since) {
                (Some(i), Some((j, _))) if i == j => {}
                (Some(i), _) => self.total_since = Some((i, t_s)),
                (None, _) => self.total_since = None,
            }
            let by_estimate = self
                .total_since
                .filter(|(_, since)| t_s - since >= RECOVERY_PERSIST_S - 1e-9)
                .map(|(i, _)| i);
            let loss = self.detector.loss_n();
            let by_flag = (0..4)
                .find(|&i| flagged[i] && loss[i] >= RECOVERY_LOSS_FRACTION * cmd[i].max(1e-9));
            let lost = by_estimate.or(by_flag);
            if let Some(i) = lost
                && let Ok(r) = Recovery::new(self.vehicle, self.drag, i, self.gains)
            {
                let p = truth.position_ned_m;
                self.target_ne_m.get_or_insert([p.x, p.y]);
                self.switch = Some((t_s, r));
            }
        }
        let (switched_s, r) = self.switch.as_ref()?;
        let ne = self.target_ne_m.unwrap_or_default();
        let mut position_ned_m = truth.position_ned_m;
        (position_ned_m.x, position_ned_m.y, position_ned_m.z) = (ne[0], ne[1], -h_ref_m);
        let target = RecoveryTarget { position_ned_m };
        let out = match &mut self.landing {
            Some(landing) => {
                let due = self.land_at_s.is_some_and(|t| t_s >= t - 1e-9)
                    || self
                        .land_after_s
                        .is_some_and(|d| t_s - switched_s >= d - 1e-9);
                if due {
                    landing.command(t_s, -truth.position_ned_m.z);
                }
                landing.step(r, t_s, truth, &target)
            }
            None => r.step(truth, &target),
        };
        self.force_n = Some(out.force_n);
        Some(out)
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
    mut closed_loop: ClosedLoop,
    steps: u64,
    mut reference: impl FnMut(f64) -> Reference,
) -> RunRecord {
    let law = closed_loop.controller().law();
    let mut samples = Vec::with_capacity(usize::try_from(steps).map_or(0, |n| n.saturating_add(1)));
    let start = Instant::now();
    for k in 0..=steps {
        let r = reference(closed_loop.time_s());
        samples.push(closed_loop.control(&r));
        if k < steps {
            closed_loop.advance();
        }
    }
    RunRecord {
        law,
        samples,
        wall_s: start.elapsed().as_secs_f64(),
        position: Vec::new(),
    }
}

/// Runs `closed_loop` for samples k = 0 … `steps` with φd, θd from `front` (the position loop)
/// and ψd, hd from the scenario, and returns the record with its position samples.
pub fn simulate_position(
    mut closed_loop: ClosedLoop,
    steps: u64,
    mut front: PositionFrontEnd,
) -> RunRecord {
    let law = closed_loop.controller().law();
    let n = usize::try_from(steps).map_or(0, |n| n.saturating_add(1));
    let mut samples = Vec::with_capacity(n);
    let mut position = Vec::with_capacity(n);
    let start = Instant::now();
    for k in 0..=steps {
        let truth = closed_loop.plant().truth();
        let (p, v) = (truth.state.position_ned_m, truth.state.velocity_ned_m_s);
        let (r, p) = front.reference(closed_loop.time_s(), [p.x, p.y, p.z], [v.x, v.y, v.z]);
        closed_loop.set_recovery_target_ne(p.reference.pos_ne_m);
        samples.push(closed_loop.control(&r));
        position.push(p);
        if k < steps {
            closed_loop.advance();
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
    if let Some(front) = PositionFrontEnd::for_scenario(scenario) {
        return simulate_position(
            ClosedLoop::for_scenario(scenario, law),
            scenario.steps,
            front,
        );
    }
    let reference = &scenario.reference;
    simulate(
        ClosedLoop::for_scenario(scenario, law),
        scenario.steps,
        |t| reference.eval(t),
    )
}
