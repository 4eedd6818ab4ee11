//! Per-motor fault detection and isolation on the observer's estimate ΔF̂ (eq. 13, corrected:
//! ΔF̂ = ẑ + P), as `dobc::StepStatus::df_hat` gives it every control step.
//!
//! The estimate of each motor follows its own loss with the first-order lag 1/aᵢ (docs/math.md:
//! the estimation error obeys ė = −A e + dΔF/dt, eq. 18, whatever the controller does), so a
//! loss on one motor shows in that motor's estimate only: isolation is the index of the
//! estimate that passes the threshold.
//!
//! Per motor, with `loss = −ΔF̂ᵢ` low-passed at `FD_LPF_HZ`:
//!
//! - **detected** when its *isolated* loss, `loss − max |loss_j|` over the other motors not
//!   already flagged, exceeds `max(FD_LOSS_FRAC · m g/4, FD_LOSS_MIN_N)` for `FD_TRIG_S`
//!   (a motor fault moves its own estimate; wind moves several at once, as a pair of
//!   opposite sign from a drag moment or all four alike from a vertical gust, and this margin
//!   keeps that from reading as a motor: `docs/fault-detection.md`, "Wind");
//! - **cleared** when `loss < FD_CLEAR_FRAC · that level` has held for `FD_CLEAR_S`;
//! - while flagged, a **changed** report follows when the estimate has moved by more than 15 %
//!   (and a quarter of the trigger level) since the last report, at most every 0.5 s, so the
//!   ground station sees the converged size of the loss, not only its first crossing.
//!
//! - **common mode**: when all four filtered estimates have one sign, each beyond the trigger
//!   level, and agree within [`COMMON_MODE_SPREAD_FRAC`] of their mean for [`COMMON_MODE_S`],
//!   the cause is the model, not four motors (an `F_max` or output mapping that disagrees with
//!   the plant, a wrong mass): one warning ([`FaultDetector::take_common_mode`], "all 4 motors
//!   2.0 N lost alike: F_max or mapping?", within `STATUSTEXT`'s 50 characters), again
//!   only after the estimates have stopped agreeing. No motor is flagged for it: the isolation
//!   margin above is zero when all four move alike.
//!
//! Events become `STATUSTEXT` ([`DetectorEvent::notice`]: "motor 2: thrust loss 30 % (2.1 N)")
//! and the `SYS_STATUS` motor-outputs health bit ([`FaultDetector::healthy`]).
//! Measured delays, isolation and false alarms: `docs/fault-detection.md`.

use crate::params::{Param, ParamStore};
use crate::text::{Notice, Severity, Text};
use dobc::Vec4;

/// Detector settings, in SI, from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorParams {
    /// Loss above which a motor counts as failing \[N\].
    pub trigger_n: f64,
    /// Persistence above `trigger_n` before a motor is flagged \[s\].
    pub trigger_s: f64,
    /// Loss below which a flagged motor counts as recovered \[N\].
    pub clear_n: f64,
    /// Persistence below `clear_n` before the flag clears \[s\].
    pub clear_s: f64,
    /// Cutoff of the low-pass on ΔF̂ \[Hz\]; 0 = none.
    pub lpf_hz: f64,
    /// Hover force per motor m g / 4, the reference for fractions when a command is ~0 \[N\].
    pub hover_force_n: f64,
}

impl DetectorParams {
    /// From `FD_*` and the hover force per motor `hover_force_n` = m g / 4 \[N\].
    pub fn from_params(p: &ParamStore, hover_force_n: f64) -> Self {
        let trigger_n =
            (p.f64(Param::FD_LOSS_FRAC) * hover_force_n).max(p.f64(Param::FD_LOSS_MIN_N));
        Self {
            trigger_n,
            trigger_s: p.f64(Param::FD_TRIG_S),
            clear_n: p.f64(Param::FD_CLEAR_FRAC) * trigger_n,
            clear_s: p.f64(Param::FD_CLEAR_S),
            lpf_hz: p.f64(Param::FD_LPF_HZ),
            hover_force_n,
        }
    }
}

/// What the detector reports. `motor_index` is 0-based (motor 1 is 0), like `plant` and the
/// force vectors; texts say `motor_index + 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DetectorEvent {
    /// A motor started failing.
    Detected {
        /// 0-based motor.
        motor_index: usize,
        /// Autopilot-clock time \[s\].
        time_s: f64,
        /// Estimated lost force −ΔF̂ (filtered) \[N\].
        loss_n: f64,
        /// Lost fraction of the force commanded to that motor (of the hover force when the
        /// command is below a tenth of it).
        loss_frac: f64,
    },
    /// The estimate of a flagged motor moved substantially (converging or growing).
    Changed {
        /// 0-based motor.
        motor_index: usize,
        /// Autopilot-clock time \[s\].
        time_s: f64,
        /// Estimated lost force \[N\].
        loss_n: f64,
        /// Lost fraction of the commanded force.
        loss_frac: f64,
    },
    /// A flagged motor is back to normal.
    Cleared {
        /// 0-based motor.
        motor_index: usize,
        /// Autopilot-clock time \[s\].
        time_s: f64,
    },
}

impl DetectorEvent {
    /// The `STATUSTEXT` for this event, e.g. "motor 2: thrust loss 30 % (2.1 N)".
    pub fn notice(&self) -> Notice {
        match *self {
            DetectorEvent::Detected {
                motor_index,
                time_s,
                loss_n,
                loss_frac,
            } => Notice {
                time_s,
                severity: Severity::Critical,
                text: Text::format(format_args!(
                    "motor {}: thrust loss {:.0} % ({:.1} N)",
                    motor_index + 1,
                    100.0 * loss_frac,
                    loss_n
                )),
            },
            DetectorEvent::Changed {
                motor_index,
                time_s,
                loss_n,
                loss_frac,
            } => Notice {
                time_s,
                severity: Severity::Warning,
                text: Text::format(format_args!(
                    "motor {}: thrust loss now {:.0} % ({:.1} N)",
                    motor_index + 1,
                    100.0 * loss_frac,
                    loss_n
                )),
            },
            DetectorEvent::Cleared {
                motor_index,
                time_s,
            } => Notice {
                time_s,
                severity: Severity::Notice,
                text: Text::format(format_args!("motor {}: thrust recovered", motor_index + 1)),
            },
        }
    }

    /// The 0-based motor of the event.
    pub fn motor_index(&self) -> usize {
        match *self {
            DetectorEvent::Detected { motor_index, .. }
            | DetectorEvent::Changed { motor_index, .. }
            | DetectorEvent::Cleared { motor_index, .. } => motor_index,
        }
    }
}

/// The events of one update (at most two per motor), without allocation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DetectorEvents {
    items: [Option<DetectorEvent>; 8],
    len: usize,
}

impl DetectorEvents {
    fn push(&mut self, e: DetectorEvent) {
        if self.len < self.items.len() {
            self.items[self.len] = Some(e);
            self.len += 1;
        }
    }

    /// The events, in motor order.
    pub fn iter(&self) -> impl Iterator<Item = &DetectorEvent> {
        self.items[..self.len].iter().flatten()
    }

    /// Number of events.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Minimum time between two reports about one flagged motor \[s\].
const CHANGE_REPORT_MIN_S: f64 = 0.5;
/// All four estimates agree when their spread (max − min) is within this fraction of their
/// mean magnitude.
pub const COMMON_MODE_SPREAD_FRAC: f64 = 0.25;
/// ... for this long \[s\]: longer than a vertical gust moves all four alike, far shorter
/// than a mapping error lasts (the whole flight).
pub const COMMON_MODE_S: f64 = 2.0;

/// The detector state: per motor, the filtered loss and the persistence timers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultDetector {
    loss_n: Vec4,
    above_since_s: [Option<f64>; 4],
    below_since_s: [Option<f64>; 4],
    flagged: [bool; 4],
    reported_n: [f64; 4],
    reported_at_s: [f64; 4],
    last_time_s: Option<f64>,
    /// Since when all four estimates agree (common mode), if they do.
    common_since_s: Option<f64>,
    /// The common-mode warning was given for the current episode.
    common_reported: bool,
    /// A common-mode warning not yet taken.
    common_pending: Option<Notice>,
}

impl FaultDetector {
    /// No motor flagged, filters empty.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets everything (on arming, or after an observer reset).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Which motors are flagged (0-based).
    pub fn flagged(&self) -> [bool; 4] {
        self.flagged
    }

    /// True when no motor is flagged: the `SYS_STATUS` motor-outputs health bit.
    pub fn healthy(&self) -> bool {
        !self.flagged.iter().any(|f| *f)
    }

    /// The filtered loss per motor, −ΔF̂ low-passed \[N\] (positive = force lost).
    pub fn loss_n(&self) -> &Vec4 {
        &self.loss_n
    }

    /// One update at autopilot time `time_s` \[s\] with the observer's `df_hat_n` \[N\] and the
    /// forces commanded at that step `force_cmd_n` \[N\] (after limiting). Non-finite input or
    /// time that does not advance is ignored (state kept, no events). Allocation-free.
    pub fn update(
        &mut self,
        time_s: f64,
        df_hat_n: &Vec4,
        force_cmd_n: &Vec4,
        p: &DetectorParams,
    ) -> DetectorEvents {
        let mut ev = DetectorEvents::default();
        if !time_s.is_finite() || !df_hat_n.iter().all(|v| v.is_finite()) {
            return ev;
        }
        let dt = match self.last_time_s {
            Some(t) if time_s <= t => return ev,
            Some(t) => time_s - t,
            None => 0.0,
        };
        let first = self.last_time_s.is_none();
        self.last_time_s = Some(time_s);
        let alpha = if first || p.lpf_hz <= 0.0 {
            1.0
        } else {
            -(-std::f64::consts::TAU * p.lpf_hz * dt).exp_m1()
        };
        for i in 0..4 {
            let raw = -df_hat_n[i];
            self.loss_n[i] += alpha * (raw - self.loss_n[i]);
        }
        self.watch_common_mode(time_s, p);
        for i in 0..4 {
            let loss = self.loss_n[i];
            // Isolation margin: what a loss on motor i alone explains is its excess over the
            // largest estimate (either sign) of the other motors not already flagged. A motor
            // fault moves one estimate; an external wrench (wind drag and its moment, a vertical
            // gust) moves several together, in pairs of opposite sign or all alike.
            let others = (0..4)
                .filter(|&j| j != i && !self.flagged[j])
                .map(|j| self.loss_n[j].abs())
                .fold(0.0, f64::max);
            let isolated = loss - others;
            let cmd = force_cmd_n[i];
            let base = if cmd.is_finite() && cmd > 0.1 * p.hover_force_n {
                cmd
            } else {
                p.hover_force_n
            };
            let frac = loss / base;
            if !self.flagged[i] {
                if isolated > p.trigger_n {
                    let since = *self.above_since_s[i].get_or_insert(time_s);
                    if time_s - since >= p.trigger_s - 1e-9 {
                        self.flagged[i] = true;
                        self.below_since_s[i] = None;
                        self.reported_n[i] = loss;
                        self.reported_at_s[i] = time_s;
                        ev.push(DetectorEvent::Detected {
                            motor_index: i,
                            time_s,
                            loss_n: loss,
                            loss_frac: frac,
                        });
                    }
                } else {
                    self.above_since_s[i] = None;
                }
            } else if loss < p.clear_n {
                let since = *self.below_since_s[i].get_or_insert(time_s);
                if time_s - since >= p.clear_s - 1e-9 {
                    self.flagged[i] = false;
                    self.above_since_s[i] = None;
                    self.below_since_s[i] = None;
                    ev.push(DetectorEvent::Cleared {
                        motor_index: i,
                        time_s,
                    });
                }
            } else {
                self.below_since_s[i] = None;
                let moved = (loss - self.reported_n[i]).abs();
                if moved > (0.15 * self.reported_n[i].abs()).max(0.25 * p.trigger_n)
                    && time_s - self.reported_at_s[i] >= CHANGE_REPORT_MIN_S
                {
                    self.reported_n[i] = loss;
                    self.reported_at_s[i] = time_s;
                    ev.push(DetectorEvent::Changed {
                        motor_index: i,
                        time_s,
                        loss_n: loss,
                        loss_frac: frac,
                    });
                }
            }
        }
        ev
    }

    /// The common-mode warning raised by the last updates, once (`None` when there is none).
    pub fn take_common_mode(&mut self) -> Option<Notice> {
        self.common_pending.take()
    }

    fn watch_common_mode(&mut self, time_s: f64, p: &DetectorParams) {
        let l = &self.loss_n;
        let (lo, hi) = (l.min(), l.max());
        let mean = l.mean();
        let agree = (lo > p.trigger_n || hi < -p.trigger_n)
            && hi - lo <= COMMON_MODE_SPREAD_FRAC * mean.abs();
        if !agree {
            self.common_since_s = None;
            // A new episode only once the estimates are back near zero.
            if l.amax() < p.trigger_n {
                self.common_reported = false;
            }
            return;
        }
        let since = *self.common_since_s.get_or_insert(time_s);
        if !self.common_reported && time_s - since >= COMMON_MODE_S - 1e-9 {
            self.common_reported = true;
            let what = if mean > 0.0 { "lost" } else { "gained" };
            self.common_pending = Some(Notice {
                time_s,
                severity: Severity::Warning,
                text: Text::format(format_args!(
                    "all 4 motors {:.1} N {what} alike: F_max or mapping?",
                    mean.abs()
                )),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> DetectorParams {
        DetectorParams::from_params(&ParamStore::new(), 4.905)
    }

    #[test]
    fn defaults_give_the_documented_levels() {
        let p = params();
        // max(0.08 · 4.905, 0.3) = 0.3924 N; clear at half of it.
        assert!((p.trigger_n - 0.3924).abs() < 1e-6);
        assert!((p.clear_n - 0.1962).abs() < 1e-6);
    }

    #[test]
    fn persistence_hysteresis_and_texts() {
        let mut p = params();
        p.lpf_hz = 0.0;
        let mut d = FaultDetector::new();
        let cmd = Vec4::repeat(7.0);
        let dt = 1e-3;
        let mut df = Vec4::zeros();
        let mut events = vec![];
        for k in 0..=3000 {
            let t = k as f64 * dt;
            // Motor 2 loses 2.1 N from 0.5 s to 1.5 s; a 50 ms blip on motor 4 at 2 s.
            df[1] = if (0.5..1.5).contains(&t) { -2.1 } else { 0.0 };
            df[3] = if (2.0..2.05).contains(&t) { -3.0 } else { 0.0 };
            for e in d.update(t, &df, &cmd, &p).iter() {
                events.push(*e);
            }
            if (0.61..1.5).contains(&t) {
                assert!(!d.healthy());
            }
        }
        assert_eq!(events.len(), 2, "{events:?}");
        match events[0] {
            DetectorEvent::Detected {
                motor_index,
                time_s,
                loss_n,
                loss_frac,
            } => {
                assert_eq!(motor_index, 1);
                assert!((time_s - 0.6).abs() < 1.5e-3, "detected at {time_s}");
                assert!((loss_n - 2.1).abs() < 1e-12 && (loss_frac - 0.3).abs() < 1e-12);
                assert_eq!(
                    events[0].notice().text.as_str(),
                    "motor 2: thrust loss 30 % (2.1 N)"
                );
            }
            e => panic!("{e:?}"),
        }
        match events[1] {
            DetectorEvent::Cleared {
                motor_index: 1,
                time_s,
            } => assert!((time_s - 2.5).abs() < 1.5e-3),
            e => panic!("{e:?}"),
        }
        assert!(d.healthy());
        assert_eq!(
            events[1].notice().text.as_str(),
            "motor 2: thrust recovered"
        );
    }

    /// Runs `d` for `seconds` at 1 kHz from `t0` with the estimate `df`; returns the events and
    /// the common-mode warnings.
    fn run(
        d: &mut FaultDetector,
        p: &DetectorParams,
        t0: f64,
        seconds: f64,
        df: Vec4,
    ) -> (Vec<DetectorEvent>, Vec<Notice>) {
        let (mut events, mut warnings) = (vec![], vec![]);
        for k in 0..(seconds * 1000.0).round() as u64 {
            let t = t0 + k as f64 * 1e-3;
            events.extend(d.update(t, &df, &Vec4::repeat(5.0), p).iter().copied());
            warnings.extend(d.take_common_mode());
        }
        (events, warnings)
    }

    #[test]
    fn four_estimates_alike_warn_once_and_flag_no_motor() {
        let p = params();
        let mut d = FaultDetector::new();
        // An F_max the plant disagrees with: about -2 N on every motor (what a controller with
        // 20 % too small an F_max reads against a normalised-rotor-speed plant), ±0.2 N apart.
        let df = Vec4::new(2.0, 2.2, 2.0, 2.2);
        let (events, warnings) = run(&mut d, &p, 0.0, 1.9, df);
        assert!(events.is_empty() && warnings.is_empty(), "before 2 s");
        let (events, warnings) = run(&mut d, &p, 1.9, 3.0, df);
        assert!(events.is_empty(), "no motor flagged: {events:?}");
        assert!(d.healthy());
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        // 2 s after the filtered estimates pass the trigger level (a few ms after the start).
        assert!(
            (2.0..2.1).contains(&warnings[0].time_s),
            "{}",
            warnings[0].time_s
        );
        assert_eq!(
            warnings[0].text.as_str(),
            "all 4 motors 2.1 N gained alike: F_max or mapping?"
        );
        // Back to zero, then lost alike: a new episode, warned again.
        run(&mut d, &p, 4.9, 0.5, Vec4::zeros());
        let (_, warnings) = run(&mut d, &p, 5.4, 2.5, Vec4::repeat(-1.5));
        assert_eq!(warnings.len(), 1);
        assert!(
            warnings[0]
                .text
                .as_str()
                .starts_with("all 4 motors 1.5 N lost alike")
        );
    }

    #[test]
    fn one_motor_or_a_spread_is_not_common_mode() {
        let p = params();
        // One motor lost: flagged, no warning.
        let mut d = FaultDetector::new();
        let (events, warnings) = run(&mut d, &p, 0.0, 4.0, Vec4::new(0.0, -2.0, 0.0, 0.0));
        assert!(warnings.is_empty());
        assert!(matches!(
            events[0],
            DetectorEvent::Detected { motor_index: 1, .. }
        ));
        // All four beyond the trigger but far apart (a drag moment and a gust): no warning.
        let mut d = FaultDetector::new();
        let (_, warnings) = run(&mut d, &p, 0.0, 4.0, Vec4::new(-0.5, -1.5, -0.5, -1.5));
        assert!(warnings.is_empty());
        // Alike but below the trigger level: no warning.
        let mut d = FaultDetector::new();
        let (_, warnings) = run(&mut d, &p, 0.0, 4.0, Vec4::repeat(-0.3));
        assert!(warnings.is_empty());
    }

    #[test]
    fn non_finite_input_and_stalled_clock_are_ignored() {
        let p = params();
        let mut d = FaultDetector::new();
        d.update(0.0, &Vec4::zeros(), &Vec4::repeat(5.0), &p);
        assert!(
            d.update(0.001, &Vec4::repeat(f64::NAN), &Vec4::repeat(5.0), &p)
                .is_empty()
        );
        assert!(
            d.update(0.0, &Vec4::repeat(-9.0), &Vec4::repeat(5.0), &p)
                .is_empty()
        );
        assert_eq!(*d.loss_n(), Vec4::zeros());
    }
}
