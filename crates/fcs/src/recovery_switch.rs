//! The switch to flying on three rotors: watches the observer's estimate and the fault
//! detector beside the law, and once one motor has lost (nearly) all its thrust hands the
//! rotors to the relaxed-hover controller [`dobc::recovery::Recovery`] (docs/math.md, "Flying
//! on three rotors").
//!
//! One implementation for both paths: `sil batch` (`sil::ClosedLoop` with a `[recovery]`
//! scenario, on the plant's truth) and the autopilot's flight computer (on the state received
//! over the sim link). The caller owns the [`FaultDetector`] and updates it with the law's
//! step before [`RecoverySwitch::step`]; once switched it stops updating it (the law's observer
//! is then fed forces the rotors are no longer asked for, so its estimate means nothing).
//!
//! Pure: no I/O, no clock, no allocation.

use crate::detector::FaultDetector;
use dobc::kinematics::RigidState;
use dobc::recovery::{
    Landing, LandingGains, Recovery, RecoveryGains, RecoveryOutput, RecoveryTarget, YawDrag,
};
use dobc::{StepStatus, Vec4, Vehicle};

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

/// The switch and, once it has switched, the recovery controller.
#[derive(Debug, Clone)]
pub struct RecoverySwitch {
    vehicle: Vehicle,
    drag: YawDrag,
    gains: RecoveryGains,
    detected_s: Option<f64>,
    /// The motor whose estimate says "total loss" and since when.
    total_since: Option<(usize, f64)>,
    switch: Option<(f64, Recovery)>,
    target_ne_m: Option<[f64; 2]>,
    /// The forces to hold over the next step once switched.
    force_n: Option<Vec4>,
    /// The landing phase after the switch, its descent profile, the land command time [s]
    /// and the failsafe delay after the switch [s].
    landing: Option<Landing>,
    landing_gains: LandingGains,
    land_at_s: Option<f64>,
    land_after_s: Option<f64>,
}

impl RecoverySwitch {
    /// Watching, not switched, for `vehicle` with the rotational damping `drag` the recovery
    /// controller assumes and its `gains`.
    pub fn new(vehicle: Vehicle, drag: YawDrag, gains: RecoveryGains) -> Self {
        Self {
            vehicle,
            drag,
            gains,
            detected_s: None,
            total_since: None,
            switch: None,
            target_ne_m: None,
            force_n: None,
            landing: Landing::new(LandingGains::default()).ok(),
            landing_gains: LandingGains::default(),
            land_at_s: None,
            land_after_s: None,
        }
    }

    /// The landing after the switch: descent `gains`, the land command at `at_s` (taking effect
    /// once switched) and the failsafe landing `after_switch_s` after the switch. Without it the
    /// recovery holds its spinning hover until told otherwise.
    pub fn with_landing(
        mut self,
        gains: LandingGains,
        at_s: Option<f64>,
        after_switch_s: Option<f64>,
    ) -> Self {
        self.landing = Landing::new(gains).ok();
        self.landing_gains = gains;
        self.land_at_s = at_s;
        self.land_after_s = after_switch_s;
        self
    }

    /// The timeline so far.
    pub fn status(&self) -> RecoveryStatus {
        RecoveryStatus {
            detected_s: self.detected_s,
            switched_s: self.switch.as_ref().map(|(t, _)| *t),
            lost_motor: self.switch.as_ref().map(|(_, r)| r.roles().lost),
            land_commanded_s: self.landing.as_ref().and_then(Landing::commanded_s),
            landed_s: self.landing.as_ref().and_then(Landing::landed_s),
        }
    }

    /// The recovery controller has taken over.
    pub fn switched(&self) -> bool {
        self.switch.is_some()
    }

    /// The recovery controller, once switched.
    pub fn recovery(&self) -> Option<&Recovery> {
        self.switch.as_ref().map(|(_, r)| r)
    }

    /// The forces the recovery commanded at its last step (`None` before the switch).
    pub fn force_n(&self) -> Option<&Vec4> {
        self.force_n.as_ref()
    }

    /// Horizontal position (north, east) [m] the recovery holds; without one it holds where
    /// the vehicle was at the switch.
    pub fn set_target_ne(&mut self, ne_m: [f64; 2]) {
        self.target_ne_m = Some(ne_m);
    }

    /// Back to watching (a new flight: disarmed, re-armed).
    pub fn reset(&mut self) {
        *self = Self::new(self.vehicle, self.drag, self.gains).with_landing(
            self.landing_gains,
            self.land_at_s,
            self.land_after_s,
        );
    }

    /// One step at `t_s` after the law's `status`, with `detector` already updated with that
    /// status (while not switched), holding altitude `h_ref_m` in state `state`. Before the
    /// switch: decides; `None` while the law keeps flying. From the switch on: the recovery's
    /// output, whose forces replace the law's.
    pub fn step(
        &mut self,
        t_s: f64,
        status: &StepStatus,
        detector: &FaultDetector,
        h_ref_m: f64,
        state: &RigidState,
    ) -> Option<RecoveryOutput> {
        if self.switch.is_none() {
            let flagged = detector.flagged();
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
            let loss = detector.loss_n();
            let by_flag = (0..4)
                .find(|&i| flagged[i] && loss[i] >= RECOVERY_LOSS_FRACTION * cmd[i].max(1e-9));
            let lost = by_estimate.or(by_flag);
            if let Some(i) = lost
                && let Ok(r) = Recovery::new(self.vehicle, self.drag, i, self.gains)
            {
                let p = state.position_ned_m;
                self.target_ne_m.get_or_insert([p.x, p.y]);
                self.switch = Some((t_s, r));
            }
        }
        let (switched_s, r) = self.switch.as_ref()?;
        let ne = self.target_ne_m.unwrap_or_default();
        let mut position_ned_m = state.position_ned_m;
        (position_ned_m.x, position_ned_m.y, position_ned_m.z) = (ne[0], ne[1], -h_ref_m);
        let target = RecoveryTarget { position_ned_m };
        let out = match &mut self.landing {
            Some(landing) => {
                let due = self.land_at_s.is_some_and(|t| t_s >= t - 1e-9)
                    || self
                        .land_after_s
                        .is_some_and(|d| t_s - switched_s >= d - 1e-9);
                if due {
                    landing.command(t_s, -state.position_ned_m.z);
                }
                landing.step(r, t_s, state, &target)
            }
            None => r.step(state, &target),
        };
        self.force_n = Some(out.force_n);
        Some(out)
    }
}
