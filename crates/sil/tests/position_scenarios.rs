//! The shipped position scenarios, flown in process on the rigid body: first that each fault
//! was felt (the observer's ΔF̂ of the faulty motor, and the plain-backstepping run pushed off
//! its track), then that DOBC handled it (the targets of `docs/position.md`).

use dobc::Law;
use scenario::Scenario;
use sil::record::RunRecord;
use sil::{compute_report, run_in_process};
use std::path::Path;

fn load(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// ΔF̂ of `motor` (0-based) at the first sample at or after `t_s`.
fn df_hat_at(run: &RunRecord, motor: usize, t_s: f64) -> f64 {
    run.samples
        .iter()
        .find(|s| s.t_s >= t_s - 1e-9)
        .map(|s| s.df_hat_n[motor])
        .expect("sample in range")
}

#[test]
fn hover_position_holds_through_the_paper_faults() {
    let sc = load("hover-position");
    let runs = [
        run_in_process(&sc, Law::Dobc),
        run_in_process(&sc, Law::Backstepping),
    ];
    let dobc = &runs[0];
    assert_eq!(dobc.position.len(), dobc.samples.len());

    // Felt: each ramp is in 1 s after its start; 1.9 s after the start the estimate has had
    // 0.9 s (9 observer time constants) to converge. Motor 1 fluctuates between 0.5 and 1.5 N,
    // motor 2 loses 1.4715 N, motor 3 1.962 N (measured estimates within 0.03 N of those).
    assert!(
        df_hat_at(dobc, 0, 7.9).abs() < 1e-3,
        "no estimate before the first fault"
    );
    let m1 = df_hat_at(dobc, 0, 9.9);
    assert!((-1.6..=-0.4).contains(&m1), "motor 1 estimate {m1}");
    let m2 = df_hat_at(dobc, 1, 13.9);
    assert!((m2 + 1.4715).abs() < 0.1, "motor 2 estimate {m2}");
    let m3 = df_hat_at(dobc, 2, 17.9);
    assert!((m3 + 1.962).abs() < 0.1, "motor 3 estimate {m3}");

    let report = compute_report(&sc, &runs).expect("report");
    let pos = |law: Law| {
        report
            .run(law)
            .and_then(|r| r.position.clone())
            .expect("position metrics")
    };
    let (d, b) = (pos(Law::Dobc), pos(Law::Backstepping));
    // Felt horizontally: without −ΔF̂ the faults tilt the vehicle off and push it 0.30 m away
    // (measured 0.305 m).
    assert!(
        b.post_fault.horizontal_error_m.max_abs > 0.1,
        "{:?}",
        b.post_fault
    );
    // Handled: ≤ 5 mm RMS before the faults (measured 0: nothing disturbs the hover), ≤ 3 cm
    // at most through them (measured 22.3 mm).
    assert!(
        d.pre_fault.horizontal_error_m.rms <= 0.005,
        "{:?}",
        d.pre_fault
    );
    assert!(
        d.post_fault.horizontal_error_m.max_abs <= 0.03,
        "{:?}",
        d.post_fault
    );
    assert_eq!(d.tilt_limited_steps, 0);
    assert!(
        report.passed(),
        "{:?}",
        report.failures().collect::<Vec<_>>()
    );
}

#[test]
fn square_mission_is_completed_through_an_abrupt_30_percent_loss() {
    let sc = load("square-mission");
    let onset_s = sc.fault_onset_s().expect("the scenario has a fault");
    let runs = [
        run_in_process(&sc, Law::Dobc),
        run_in_process(&sc, Law::Backstepping),
    ];
    let dobc = &runs[0];

    // Felt: no estimate before the loss; 0.5 s after it (5 observer time constants) the
    // estimate of motor 1 is within 0.05 N of the true loss (−0.3 F1, about −1.5 N while
    // cruising), and the other motors' estimates stay small.
    assert!(df_hat_at(dobc, 0, onset_s - 0.01).abs() < 0.02);
    let after = dobc
        .samples
        .iter()
        .find(|s| s.t_s >= onset_s + 0.5)
        .expect("sample after onset");
    assert!(
        after.df_true_n[0] < -1.0,
        "true loss {}",
        after.df_true_n[0]
    );
    assert!(
        (after.df_hat_n[0] - after.df_true_n[0]).abs() < 0.05,
        "estimate {} vs loss {}",
        after.df_hat_n[0],
        after.df_true_n[0]
    );
    for m in 1..4 {
        assert!(
            after.df_hat_n[m].abs() < 0.05,
            "motor {} {}",
            m + 1,
            after.df_hat_n[m]
        );
    }

    let report = compute_report(&sc, &runs).expect("report");
    let mission = |law: Law| {
        report
            .run(law)
            .and_then(|r| r.position.clone())
            .and_then(|p| p.mission)
            .expect("mission metrics")
    };
    let (d, b) = (mission(Law::Dobc), mission(Law::Backstepping));
    // Felt on the track: backstepping is pushed 0.39 m off its leg after the loss (measured).
    assert!(
        b.post_fault_cross_track_m.max_abs > 0.1,
        "{:?}",
        b.post_fault_cross_track_m
    );
    // Handled: complete, every waypoint inside its radius, cross-track ≤ 10 cm RMS (measured
    // 0.75 mm RMS, 4.3 mm at most).
    assert_eq!(d.complete, 1);
    assert_eq!((d.waypoints_reached, d.waypoints_total), (4, 4));
    for (i, w) in d.waypoints.iter().enumerate() {
        let dist = w.distance_at_reach_m.expect("reached");
        assert!(dist <= w.acceptance_radius_m, "waypoint {i}: {dist} m");
    }
    assert!(d.cross_track_m.rms <= 0.1, "{:?}", d.cross_track_m);
    assert!(
        report.passed(),
        "{:?}",
        report.failures().collect::<Vec<_>>()
    );
}
