//! Faults per motor, scheduled in time.
//!
//! A fault is a loss of force (the paper's ΔF, negative): ramped in with the quintic smoothstep
//! over `ramp_s` seconds (so ramped faults have bounded dΔF/dt, Assumption 1), or abrupt when
//! `ramp_s = 0`. Several events on one motor add up. The applied force is clamped to ≥ 0: a
//! rotor cannot push down, so the true ΔF never exceeds the command in magnitude.

use dobc::Vec4;
use dobc::kinematics::smoothstep5;
use dobc::trig::SinCos;

/// What a fault does to one motor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// An additive loss in newtons, independent of the command:
    /// `ΔF = −(bias_n + amp_n sin(omega_rad_s (t − start) + phase_rad)) · ramp(t)`.
    /// The paper's faults are all of this kind.
    Offset {
        bias_n: f64,
        amp_n: f64,
        omega_rad_s: f64,
        phase_rad: f64,
    },
    /// Loss of a fraction (0..1) of the commanded force: `ΔF = −fraction · F_cmd · ramp(t)`
    /// (MAVLink `FAILURE_TYPE_SLOW` with param4 = fraction).
    Partial { fraction: f64 },
    /// The rotor produces nothing: `ΔF = −F_cmd · ramp(t)` (`FAILURE_TYPE_OFF`).
    Total,
}

/// One scheduled fault on one motor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultEvent {
    /// Motor index, 0-based (motor 1 is 0).
    pub motor: usize,
    /// Onset time \[s\].
    pub start_s: f64,
    /// Ramp-in duration \[s\]; 0 for an abrupt fault.
    pub ramp_s: f64,
    /// Time from which the fault is gone \[s\]; `None` for permanent.
    pub end_s: Option<f64>,
    /// What the fault does.
    pub kind: FaultKind,
}

impl FaultEvent {
    /// Ramp factor in \[0, 1\] at time `t_s`.
    pub fn ramp(&self, t_s: f64) -> f64 {
        if t_s < self.start_s || self.end_s.is_some_and(|e| t_s >= e) {
            return 0.0;
        }
        // Past the ramp (the common case) skip the division: (t − start)/ramp ≥ 1 there, where
        // smoothstep5 is exactly 1, so the result is the same.
        let since = t_s - self.start_s;
        if self.ramp_s > 0.0 && since < self.ramp_s {
            smoothstep5(since / self.ramp_s).0
        } else {
            1.0
        }
    }

    /// The loss before ramping, as a part that holds over a step (bias, or the fraction of
    /// the held command) and the fluctuating sine, if any: (amplitude, ω, phase).
    fn loss_terms(&self, force_cmd_n: f64) -> (f64, Option<(f64, f64, f64)>) {
        match self.kind {
            // A constant offset (amp_n = 0, the paper's motors 2 and 3) has no sine to evaluate.
            FaultKind::Offset {
                bias_n,
                amp_n,
                omega_rad_s,
                phase_rad,
            } => (
                bias_n,
                (amp_n != 0.0).then_some((amp_n, omega_rad_s, phase_rad)),
            ),
            FaultKind::Partial { fraction } => (fraction * force_cmd_n.max(0.0), None),
            FaultKind::Total => (force_cmd_n.max(0.0), None),
        }
    }

    /// ΔF of this event alone at `t_s` for command `force_cmd_n` of its motor (before clamping).
    pub fn delta_f_n(&self, t_s: f64, force_cmd_n: f64) -> f64 {
        let r = self.ramp(t_s);
        if r == 0.0 {
            return 0.0;
        }
        let loss = match self.loss_terms(force_cmd_n) {
            (held, Some((amp, omega, phase))) => {
                held + amp * (omega * (t_s - self.start_s) + phase).sin()
            }
            (held, None) => held,
        };
        -loss * r
    }

    /// [`FaultEvent::delta_f_n`] at three times at once (an RK4 step's t, t + h/2, t + h): the
    /// fluctuating term's `sin` is evaluated once, at the first time, and moved to the others
    /// by the angle-addition identity ([`dobc::trig`], within 2 ε of libm).
    pub fn delta_f_n_at(&self, t_s: [f64; 3], force_cmd_n: f64) -> [f64; 3] {
        let [t0, t1, t2] = t_s;
        let r = [self.ramp(t0), self.ramp(t1), self.ramp(t2)];
        if r == [0.0; 3] {
            return [0.0; 3];
        }
        let loss = match self.loss_terms(force_cmd_n) {
            (held, Some((amp, omega, phase))) => {
                let base = SinCos::of(omega * (t0 - self.start_s) + phase);
                [
                    held + amp * base.sin,
                    held + amp * base.sin_at_offset(omega * (t1 - t0)),
                    held + amp * base.sin_at_offset(omega * (t2 - t0)),
                ]
            }
            (held, None) => [held; 3],
        };
        let df = |i: usize| if r[i] == 0.0 { 0.0 } else { -loss[i] * r[i] };
        [df(0), df(1), df(2)]
    }
}

/// All the faults of a run, in time. Built before the run; [`FaultSchedule::inject`] and
/// [`FaultSchedule::clear`] change it live (a ground tool's `MAV_CMD_INJECT_FAILURE`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSchedule {
    events: Vec<FaultEvent>,
}

impl FaultSchedule {
    /// A schedule of the given events.
    pub fn new(events: Vec<FaultEvent>) -> Self {
        Self { events }
    }

    /// The events.
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// The earliest onset, if any: the end of the `pre_fault` window of a report.
    pub fn first_onset_s(&self) -> Option<f64> {
        self.events.iter().map(|e| e.start_s).min_by(f64::total_cmp)
    }

    /// Adds an event (live injection).
    pub fn inject(&mut self, event: FaultEvent) {
        self.events.push(event);
    }

    /// A live injection (`MAV_CMD_INJECT_FAILURE`): the new fault replaces whatever fault has
    /// already started on its motor (a second "30 %" after a first one is 30 %, not 60 %;
    /// scheduled faults that have not started yet stay), and every event that has ended by
    /// the new one's start is dropped. So however many injections a ground tool sends, the
    /// schedule holds at most one live fault per motor besides the scenario's future ones, and
    /// the per-step cost stays bounded.
    pub fn replace(&mut self, event: FaultEvent) {
        let now = event.start_s;
        for e in &mut self.events {
            if e.motor == event.motor && e.start_s <= now && e.end_s.is_none_or(|end| end > now) {
                e.end_s = Some(now);
            }
        }
        self.prune(now);
        self.events.push(event);
    }

    /// Drops the events that contribute nothing from `t_s` on (ended at or before it).
    pub fn prune(&mut self, t_s: f64) {
        self.events
            .retain(|e| e.end_s.is_none_or(|end| end > t_s && end > e.start_s));
    }

    /// Ends, at `t_s`, every fault that has started on `motor` (0-based), or on all motors when
    /// `None` (`FAILURE_TYPE_OK`). Scheduled faults that have not started yet stay.
    pub fn clear(&mut self, motor: Option<usize>, t_s: f64) {
        for e in &mut self.events {
            if motor.is_none_or(|m| m == e.motor)
                && e.start_s <= t_s
                && e.end_s.is_none_or(|end| end > t_s)
            {
                e.end_s = Some(t_s);
            }
        }
    }

    /// Applied forces at `t_s` given the commands: `max(F_cmd + ΣΔF, 0)` per motor.
    /// Allocation-free.
    pub fn apply(&self, t_s: f64, force_cmd_n: &Vec4) -> Vec4 {
        let mut out = *force_cmd_n;
        for e in &self.events {
            if e.motor < 4 {
                out[e.motor] += e.delta_f_n(t_s, force_cmd_n[e.motor]);
            }
        }
        out.map(|f| f.max(0.0))
    }

    /// [`FaultSchedule::apply`] at three times at once with the same commands (an RK4 step's
    /// stage times t, t + h/2, t + h): one pass over the events, one `sin` per fluctuating
    /// fault ([`FaultEvent::delta_f_n_at`]).
    pub fn apply_at(&self, t_s: [f64; 3], force_cmd_n: &Vec4) -> [Vec4; 3] {
        let [mut a, mut b, mut c] = [*force_cmd_n; 3];
        for e in &self.events {
            if e.motor < 4 {
                let [da, db, dc] = e.delta_f_n_at(t_s, force_cmd_n[e.motor]);
                a[e.motor] += da;
                b[e.motor] += db;
                c[e.motor] += dc;
            }
        }
        let clamp = |f: Vec4| Vec4::new(f[0].max(0.0), f[1].max(0.0), f[2].max(0.0), f[3].max(0.0));
        [clamp(a), clamp(b), clamp(c)]
    }

    /// True ΔF at `t_s` given the commands, after clamping: `apply − F_cmd`.
    pub fn delta_f(&self, t_s: f64, force_cmd_n: &Vec4) -> Vec4 {
        self.apply(t_s, force_cmd_n) - force_cmd_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_motor2() -> FaultEvent {
        FaultEvent {
            motor: 1,
            start_s: 12.0,
            ramp_s: 1.0,
            end_s: None,
            kind: FaultKind::Offset {
                bias_n: 1.4715,
                amp_n: 0.0,
                omega_rad_s: 0.0,
                phase_rad: 0.0,
            },
        }
    }

    #[test]
    fn ramped_offset_follows_smoothstep() {
        let e = paper_motor2();
        assert_eq!(e.delta_f_n(11.999, 4.9), 0.0);
        assert!((e.delta_f_n(12.5, 4.9) + 1.4715 * 0.5).abs() < 1e-12);
        assert_eq!(e.delta_f_n(20.0, 4.9), -1.4715);
    }

    #[test]
    fn applied_force_never_negative_and_clear_ends_fault() {
        let mut s = FaultSchedule::new(vec![FaultEvent {
            motor: 0,
            start_s: 1.0,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Offset {
                bias_n: 10.0,
                amp_n: 0.0,
                omega_rad_s: 0.0,
                phase_rad: 0.0,
            },
        }]);
        let cmd = Vec4::repeat(4.0);
        assert_eq!(s.apply(2.0, &cmd)[0], 0.0);
        assert_eq!(s.delta_f(2.0, &cmd)[0], -4.0);
        s.clear(Some(0), 3.0);
        assert_eq!(s.apply(3.0, &cmd)[0], 4.0);
        assert_eq!(s.apply(2.5, &cmd)[0], 0.0);
    }

    #[test]
    fn live_injections_replace_and_do_not_accumulate() {
        let scheduled = FaultEvent {
            motor: 1,
            start_s: 100.0,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Total,
        };
        let mut s = FaultSchedule::new(vec![scheduled]);
        let cmd = Vec4::repeat(5.0);
        for k in 0..10_000 {
            let t = k as f64 * 0.01;
            let fraction = if k % 2 == 0 { 0.3 } else { 0.6 };
            s.replace(FaultEvent {
                motor: 1,
                start_s: t,
                ramp_s: 0.0,
                end_s: None,
                kind: FaultKind::Partial { fraction },
            });
            if k % 3 == 0 {
                s.clear(Some(1), t + 0.005);
            }
            assert!(
                s.events().len() <= 2,
                "{} events after {k} injections",
                s.events().len()
            );
        }
        // The last injection (k = 9999 at 99.99 s, 60 %, cleared at 99.995 s) alone acts, not
        // the sum of all before it.
        assert!((s.delta_f(99.992, &cmd)[1] + 3.0).abs() < 1e-12);
        assert_eq!(s.delta_f(99.996, &cmd)[1], 0.0);
        // The scenario's future fault survived the stream of injections.
        assert_eq!(s.delta_f(150.0, &cmd)[1], -5.0);
    }

    #[test]
    fn partial_and_total_scale_with_command() {
        let p = FaultEvent {
            motor: 2,
            start_s: 0.0,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Partial { fraction: 0.3 },
        };
        assert!((p.delta_f_n(1.0, 5.0) + 1.5).abs() < 1e-12);
        let t = FaultEvent {
            kind: FaultKind::Total,
            ..p
        };
        assert_eq!(t.delta_f_n(1.0, 5.0), -5.0);
    }

    proptest::proptest! {
        /// One pass at three times equals three passes, for every kind, across onsets, ramp
        /// ends and clearing. Motors 2-4 bit for bit; the fluctuating motor 1 to what the
        /// different rounding allows: angle addition is within 2 ε of libm, and the two
        /// evaluate the sine's argument ω (t − start) + phase differently, which alone moves
        /// it by a few ulp of its size (|ω| (t + start) + |phase|), i.e. the sine by as much.
        #[test]
        fn apply_at_three_times_equals_three_applies(
            t0 in 0.0f64..4.0,
            h in 1e-4f64..2e-2,
            start in 0.0f64..4.0,
            ramp in proptest::prop_oneof![proptest::strategy::Just(0.0), 0.0f64..2.0],
            end in proptest::option::of(0.0f64..5.0),
            amp in -2.0f64..2.0,
            omega in 0.0f64..40.0,
            fraction in 0.0f64..1.0,
            cmd in 0.0f64..9.0,
        ) {
            let kinds = [
                FaultKind::Offset { bias_n: 1.0, amp_n: amp, omega_rad_s: omega, phase_rad: 0.3 },
                FaultKind::Offset { bias_n: 1.5, amp_n: 0.0, omega_rad_s: 0.0, phase_rad: 0.0 },
                FaultKind::Partial { fraction },
                FaultKind::Total,
            ];
            let events = kinds
                .iter()
                .enumerate()
                .map(|(i, &kind)| FaultEvent { motor: i, start_s: start, ramp_s: ramp, end_s: end, kind })
                .chain([FaultEvent { motor: 7, start_s: 0.0, ramp_s: 0.0, end_s: None, kind: FaultKind::Total }])
                .collect();
            let s = FaultSchedule::new(events);
            let cmd = Vec4::new(cmd, cmd + 0.5, cmd, cmd + 1.0);
            let t = [t0, t0 + h / 2.0, t0 + h];
            let at = s.apply_at(t, &cmd);
            for i in 0..3 {
                let one = s.apply(t[i], &cmd);
                let arg = omega * (t[i] + start) + 0.3;
                let tol = amp.abs() * f64::EPSILON * (2.0 + 4.0 * arg) + 4.0 * f64::EPSILON * (1.0 + cmd[0]);
                proptest::prop_assert!((at[i] - one).amax() <= tol, "t = {}: {} vs {}", t[i], at[i], one);
                proptest::prop_assert_eq!(at[i][1], one[1]);
                proptest::prop_assert_eq!(at[i][2], one[2]);
                proptest::prop_assert_eq!(at[i][3], one[3]);
            }
        }
    }
}
