//! Fault detection and isolation on closed loops: every motor, 15/30/60 % losses, abrupt and
//! ramped, on the paper plant and the rigid body (with state noise), and 10 minutes of
//! healthy flight without a false alarm. Bounds come from the measurement in
//! `docs/fault-detection.md` (`cargo run --release -p ftquad-fcs --example fd_measure`).

mod common;

use common::{Detection, PlantKind, Sim, false_alarm_run, measure_detection, moderate_noise};
use dobc::Vehicle;
use fcs::detector::{DetectorEvent, DetectorParams};
use fcs::params::ParamStore;
use plant::{FaultEvent, FaultKind, FaultSchedule};

fn trigger_n() -> f64 {
    DetectorParams::from_params(&ParamStore::new(), Vehicle::paper().hover_force_n()).trigger_n
}

/// The fault was felt (the true loss passed the trigger level), the right motor was flagged
/// first and no other motor at all; returns the delay after onset [s].
fn right_motor(d: &Detection) -> f64 {
    assert!(
        d.true_crossing_s.is_some(),
        "motor {} {:.0} %: the fault never reached the trigger level",
        d.motor + 1,
        100.0 * d.fraction
    );
    let (who, t) = d.first.unwrap_or_else(|| {
        panic!(
            "motor {} {:.0} % ramp {} s: not detected",
            d.motor + 1,
            100.0 * d.fraction,
            d.ramp_s
        )
    });
    assert_eq!(
        who,
        d.motor,
        "{:.0} % loss on motor {} flagged motor {}",
        100.0 * d.fraction,
        d.motor + 1,
        who + 1
    );
    assert!(
        !d.wrong_motor_flagged,
        "another motor was flagged too: {d:?}"
    );
    t
}

#[test]
fn abrupt_losses_are_isolated_within_0_3_s_on_the_paper_plant() {
    for frac in [0.15, 0.30, 0.60] {
        for m in 0..4 {
            let d = measure_detection(PlantKind::Paper, m, frac, 0.0, None);
            let t = right_motor(&d);
            // Measured 205 / 158 / 136 ms for 15 / 30 / 60 %; the goal is 0.3 s.
            let bound = if frac < 0.2 { 0.25 } else { 0.2 };
            assert!(
                t <= bound,
                "motor {} {:.0} %: detected after {t} s",
                m + 1,
                100.0 * frac
            );
            // The size reported once converged is the true loss within 10 % (measured ≤ 1.5 %).
            let (loss_n, _, true_n) = d.reported_last;
            assert!(
                (loss_n - true_n).abs() <= 0.1 * true_n,
                "reported {loss_n} N, true {true_n} N"
            );
        }
    }
}

#[test]
fn abrupt_and_ramped_losses_are_isolated_on_the_rigid_body_with_state_noise() {
    for (ramp, bound) in [(0.0, 0.3), (1.0, 0.35)] {
        for frac in [0.15, 0.30, 0.60] {
            for m in 0..4 {
                let d = measure_detection(
                    PlantKind::Rigid,
                    m,
                    frac,
                    ramp,
                    Some((moderate_noise(), 7 + m as u64)),
                );
                let t = right_motor(&d);
                // Abrupt: measured ≤ 224 ms from onset. Ramped over 1 s (quintic): the loss
                // only reaches the trigger level 0.3–0.5 s in; measured ≤ 260 ms after that.
                let delay = if ramp > 0.0 {
                    t - d.true_crossing_s.unwrap()
                } else {
                    t
                };
                assert!(
                    delay <= bound,
                    "motor {} {:.0} % ramp {ramp}: delay {delay} s",
                    m + 1,
                    100.0 * frac
                );
            }
        }
    }
}

#[test]
fn motor_lag_adds_little_delay() {
    for m in 0..4 {
        let d = measure_detection(PlantKind::RigidLag, m, 0.15, 0.0, None);
        // Measured 213 ms with a 20 ms lag (205 ms without).
        assert!(right_motor(&d) <= 0.25);
    }
}

#[test]
fn ten_minutes_of_healthy_flight_raise_no_false_alarm() {
    let trigger = trigger_n();
    for (kind, noise) in [
        (PlantKind::Paper, None),
        (PlantKind::Rigid, Some((moderate_noise(), 42))),
    ] {
        let r = false_alarm_run(kind, 600.0, noise);
        assert!(
            r.max_alt_err_m < 0.01,
            "{kind:?}: did not fly the references ({} m)",
            r.max_alt_err_m
        );
        assert_eq!(r.detections, 0, "{kind:?}: false alarm");
        // Measured largest filtered estimate 0.000 N (paper, exact state) and 0.164 N (rigid
        // body, moderate noise) against a trigger of 0.392 N.
        assert!(
            r.max_loss_n < 0.6 * trigger,
            "{kind:?}: estimate reached {} N of {trigger} N",
            r.max_loss_n
        );
    }
}

#[test]
fn a_fault_that_ends_is_cleared_and_health_restored() {
    let faults = FaultSchedule::new(vec![FaultEvent {
        motor: 2,
        start_s: 1.0,
        ramp_s: 0.0,
        end_s: Some(3.0),
        kind: FaultKind::Partial { fraction: 0.3 },
    }]);
    let mut sim = Sim::paper_hover(5.0, faults);
    sim.params.set("COM_DISARM_PRFLT", 0.0).unwrap();
    sim.run_for(2.0);
    assert!(!sim.det.healthy() && sim.det.flagged() == [false, false, true, false]);
    sim.run_for(2.0);
    assert!(!sim.det.healthy(), "cleared before FD_CLEAR_S");
    sim.run_for(2.0);
    assert!(sim.det.healthy());
    assert!(
        sim.events.iter().all(|e| e.motor_index() == 2),
        "{:?}",
        sim.events
    );
    let cleared = sim.events.iter().find_map(|e| match e {
        DetectorEvent::Cleared { time_s, .. } => Some(*time_s),
        _ => None,
    });
    // The estimate decays with 1/a = 0.1 s through the 5 Hz filter to below 0.196 N in about
    // 0.3 s, then FD_CLEAR_S = 1 s: measured 4.275 s.
    let t = cleared.expect("not cleared");
    assert!(t > 4.0 && t < 4.6, "cleared at {t}");
    let detected = sim.events[0].notice();
    assert!(
        detected.text.as_str().starts_with("motor 3: thrust loss "),
        "{}",
        detected.text
    );
}
